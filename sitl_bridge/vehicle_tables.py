"""Coefficient tables of the rigid-body step, derived from :mod:`companion.frames`.

No quaternion formula is written here: the quaternion rate ``q' = 1/2 q (x) (0, omega)`` and
the rotation ``R(q)`` are obtained by evaluating :mod:`companion.frames` on basis vectors, and
every bilinear term of the step (``q (x) omega``, ``omega x J omega``, the body z axis ``R e3``)
becomes a gather table: one gather, one product and one sum for a whole batch. Used by
:class:`sitl_bridge.vehicle.RigidBodyStepper`, :func:`sitl_bridge.vehicle_scalar.scalar_stepper`
and the contact law (:mod:`sitl_bridge.gear`).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.frames import quat_derivative, rotation_frd_to_ned
from companion.params import VehicleParams
from sitl_bridge.mixer import Mixer
from sitl_bridge.vehicle_state import VehicleModelError

__all__ = ["quat_rate_table", "quadratic_form_table"]

Array = NDArray[np.float64]


def quat_rate_table() -> Array:
    """Tensor ``A (4, 4, 3)`` with ``q'_i = sum_jk A[i, j, k] q_j omega_k`` (frames.quat_derivative)."""
    eye4, eye3 = np.eye(4), np.eye(3)
    a = np.zeros((4, 4, 3))
    for j in range(4):
        for k in range(3):
            a[:, j, k] = quat_derivative(eye4[j], eye3[k])
    return a


def quadratic_form_table() -> Array:
    """Tensor ``C (3, 3, 4, 4)`` symmetric in the last two axes with ``R(q)_ab = q^T C_ab q`` for
    unit q, ``R = frames.rotation_frd_to_ned`` (polarisation on unit quaternions).

    The homogeneous form equals R on unit quaternions; on the slightly non-unit RK4 stage
    quaternions it is the natural smooth extension."""
    eye4 = np.eye(4)
    c = np.zeros((3, 3, 4, 4))
    diag = [rotation_frd_to_ned(eye4[j]) for j in range(4)]
    for j in range(4):
        c[:, :, j, j] = diag[j]
        for k in range(j + 1, 4):
            r = rotation_frd_to_ned((eye4[j] + eye4[k]) / math.sqrt(2.0))
            # q = (e_j + e_k)/sqrt2: q^T C q = (C_jj + C_kk)/2 + C_jk
            c[:, :, j, k] = c[:, :, k, j] = r - 0.5 * (diag[j] + diag[k])
    return c


def _sparse_bilinear(terms: list[list[tuple[int, int, float]]]) -> tuple[np.ndarray, np.ndarray, int]:
    """Pack per-output lists of (a, b, coef) into gather tables for ``sum_t coef z_a z_b``.

    Returns (index (2 * T * n,), coef (T * n, 1), T): rows t * n + i of the two gathered halves
    are the factors of term t of output i (padding terms have coefficient 0)."""
    n = len(terms)
    t_max = max(1, max(len(t) for t in terms))
    ia = np.zeros((t_max, n), dtype=np.intp)
    ib = np.zeros((t_max, n), dtype=np.intp)
    cf = np.zeros((t_max, n))
    for i, lst in enumerate(terms):
        for t, (a, b, c) in enumerate(lst):
            ia[t, i], ib[t, i], cf[t, i] = a, b, c
    idx = np.concatenate([ia.ravel(), ib.ravel()])
    return idx, cf.reshape(-1, 1), t_max


def _collect(tensor: np.ndarray, tol: float = 1e-14) -> list[tuple[int, int, float]]:
    """Nonzero terms of a bilinear/quadratic form given as a (n, n) coefficient matrix."""
    out = []
    n = tensor.shape[0]
    for a in range(n):
        for b in range(a, n):
            c = tensor[a, b] + (tensor[b, a] if b != a else 0.0)
            if abs(c) > tol:
                out.append((a, b, float(c)))
    return out


@functools.lru_cache(maxsize=32)
def _tables(params: VehicleParams) -> dict[str, Any]:
    """Constant tables of the fast step for one vehicle (cached; params are frozen)."""
    jx, jy, jz = params.inertia_kg_m2
    j = np.array([jx, jy, jz])
    # rotational derivative of z = (q0..q3, wx, wy, wz), bilinear in z: the quaternion rate
    # (4 outputs, 3 terms each) and the gyroscopic term of eq. 4, -J^-1 (omega x J omega)
    # = -J^-1 sum_jk omega_j omega_k (e_j x J e_k) (3 outputs, one term each)
    a = quat_rate_table()
    q_terms: list[list[tuple[int, int, float]]] = []
    for i in range(4):
        m = np.zeros((7, 7))
        m[0:4, 4:7] = a[i]
        q_terms.append(_collect(m))
    eye3 = np.eye(3)
    g_terms: list[list[tuple[int, int, float]]] = []
    for i in range(3):
        m = np.zeros((7, 7))
        for p_ in range(3):
            for q_ in range(3):
                m[4 + p_, 4 + q_] = -np.cross(eye3[p_], j * eye3[q_])[i] / j[i]
        lst = _collect(m)
        g_terms.append(lst if lst else [(4, 4, 0.0)])
    q_idx, q_coef, q_t = _sparse_bilinear(q_terms)
    g_idx, g_coef, g_t = _sparse_bilinear(g_terms)
    if g_t != 1:
        raise VehicleModelError("inertia: expected a diagonal inertia (one gyroscopic term per axis)")
    nq, ng = q_coef.shape[0], g_coef.shape[0]
    rot_idx = np.concatenate([q_idx[:nq], g_idx[:ng], q_idx[nq:], g_idx[ng:]])
    rot_coef = np.vstack([q_coef, g_coef])
    rot_t = q_t
    # body z axis in NED (third column of R), quadratic in q
    c = quadratic_form_table()
    # on the unit sphere q0^2 = 1 - q1^2 - q2^2 - q3^2: fold the q0^2 terms into a constant, so
    # that each component has at most two terms (e.g. 1 - 2 (q1^2 + q2^2) for the third)
    z_terms: list[list[tuple[int, int, float]]] = []
    z_const = np.zeros(3)
    for i in range(3):
        m = c[i, 2].copy()
        z_const[i] = m[0, 0]
        for k in range(1, 4):
            m[k, k] -= m[0, 0]
        m[0, 0] = 0.0
        z_terms.append(_collect(m))
    z_idx, z_coef, z_t = _sparse_bilinear(z_terms)
    mixer = Mixer(params)
    scale = np.array([params.mass_kg, jx, jy, jz])[:, None]
    return {
        "q_terms_list": q_terms, "g_terms_list": [t if t[0][2] != 0.0 else [] for t in g_terms],
        "z_terms_list": z_terms, "z_const": z_const,
        "rot_idx": rot_idx, "rot_coef": rot_coef, "rot_t": rot_t,
        "z_idx": z_idx, "z_coef": z_coef, "z_t": z_t,
        "alloc_scaled": mixer.allocation / scale,  # (4, 4): [T/m, Mx/Jx, My/Jy, Mz/Jz] = . @ w^2
        "inertia": j,
    }
