"""The quadrotor as a 6-DOF rigid body (paper Section II, eqs. 1-4, with the wind force of eq. 34).

Equations (NED world frame, body FRD, ``q = q_ned_to_frd``, ``R = R_bi`` = body to NED)::

    p' = v                                                                     (1)
    m v' = -R T e3 + m g e3 + F_ext,   F_ext = F_wind (+ contact)              (2), (34)
    q' = 1/2 q (x) (0, omega)                       (quaternion form of eq. 3)
    omega' = J^-1 (M + M_ext - omega x J omega)                                (4)
    w_i' = (w_cmd,i - w_i) / tau                    (first-order motor lag)

with four rotors of thrust ``k_l w_i^2`` (along -z body) and reaction torque ``k_d w_i^2``.
The wind force of eq. 34 comes from :class:`sitl_bridge.wind.Wind` (``+K_w V_air``, see that
module for the sign); this module takes any external force in NED.

State: a flat array ``(B, 17)`` (or ``(17,)`` for one vehicle)::

    [0:3] pos_ned_m  [3:6] vel_ned_m_s  [6:10] q_ned_to_frd (w, x, y, z)
    [10:13] omega_frd_rad_s  [13:17] rotor_speed_rad_s (PX4 motor order)

Rotor geometry and the mixer (:class:`Mixer`)
---------------------------------------------
Motor numbering and spin directions are PX4's (and ArduPilot's, identical for these frames),
seen from above; CCW = counter-clockwise seen from above:

* quad-X (``rotor_configuration: x``): 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
  4 rear-right CW, on the diagonals at ``l`` from the centre (x = +-l/sqrt2, y = +-l/sqrt2).
* plus (``plus``): 1 right CCW, 2 left CCW, 3 front CW, 4 rear CW.

The moments follow from the geometry: a rotor at ``r_i = (x_i, y_i, 0)`` (FRD) pushing
``-T_i e3`` gives ``r_i x (-T_i e3) = (-y_i T_i, x_i T_i, 0)``; a rotor spinning CCW seen from
above is driven by a torque along -z (up), so the body feels ``+k_d w_i^2`` about +z (yaw
right): ``s_i = +1`` for CCW, -1 for CW. Hence the allocation ``[T, Mx, My, Mz] = A w^2``::

    A = [[k_l, ...], [-k_l y_i], [k_l x_i], [k_d s_i]]

which for quad-X reproduces PX4's mixer signs (motor 1: roll -, pitch +, yaw +).

Integrator (:func:`step`)
-------------------------
One fixed step of classical RK4 for (p, v, q, omega) with the rotor command held over the step;
the rotor lag is linear with a constant input, so the rotor speeds at the RK4 stage times
(0, h/2, h) are taken from its exact solution ``w(t) = c + (w0 - c) exp(-t / tau)`` (RK4 would
approximate exactly these values). The external force and moment are held over the step. The
quaternion is renormalised after the step. The translational stages need only the stage
attitudes, so ``v1 = v0 + h/6 (a1 + 2 a2 + 2 a3 + a4)`` and
``p1 = p0 + h v0 + h^2/6 (a1 + a2 + a3)``, which is RK4 exactly.

Speed: the step works on a component-major layout ``(17, B)`` with every bilinear term
(``q (x) omega``, ``omega x J omega``, the body z axis ``R e3`` of the stage attitudes) evaluated
as one gather, one product and one sum for the whole batch. The coefficient tables are derived
at import from :mod:`companion.frames` (the only module that defines the quaternion
conventions) by evaluating its functions on basis vectors, and
``tests/sitl_bridge/test_vehicle.py`` checks the step against plain RK4 of :func:`derivative`.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ShipLandingError
from companion.frames import quat_derivative, rotation_frd_to_ned
from companion.params import VehicleParams

__all__ = [
    "STATE_SIZE",
    "POS",
    "VEL",
    "QUAT",
    "OMEGA",
    "ROTOR",
    "VehicleModelError",
    "Mixer",
    "RigidBodyStepper",
    "derivative",
    "step",
    "hover_state",
    "rest_state",
    "scalar_stepper",
    "quat_rate_table",
    "quadratic_form_table",
]

STATE_SIZE = 17
"""Length of the flat state vector."""
POS = slice(0, 3)
"""pos_ned_m (m) in the state vector."""
VEL = slice(3, 6)
"""vel_ned_m_s (m/s)."""
QUAT = slice(6, 10)
"""q_ned_to_frd (w, x, y, z)."""
OMEGA = slice(10, 13)
"""omega_frd_rad_s (rad/s)."""
ROTOR = slice(13, 17)
"""rotor_speed_rad_s (rad/s), PX4 motor order."""

Array = NDArray[np.float64]


class VehicleModelError(ShipLandingError, ValueError):
    """Bad input to the vehicle model (shape, time step): the message names it and the range."""


# ---------------------------------------------------------------------------------------------
# Coefficient tables derived from companion.frames (no quaternion formula is written here).
# ---------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------
# Mixer
# ---------------------------------------------------------------------------------------------
class Mixer:
    """Control allocation of the quadrotor, derived from its geometry (module docstring).

    Attributes:
        positions_frd_m: (4, 3) rotor positions in body FRD (PX4 motor order).
        spin_ccw: (4,) +1 for a rotor spinning CCW seen from above, -1 for CW.
        allocation: (4, 4) ``[T, Mx, My, Mz] = allocation @ w^2`` (N, N m; w in rad/s).
        allocation_inv: its inverse.
        rotor_speed_min_rad_s, rotor_speed_max_rad_s: armed idle and top rotor speeds.
    """

    def __init__(self, params: VehicleParams) -> None:
        arm = params.arm_length_m
        if params.rotor_configuration == "x":
            ang = np.radians([45.0, -135.0, -45.0, 135.0])  # from forward, positive to the right
        else:  # plus
            ang = np.radians([90.0, -90.0, 0.0, 180.0])
        pos = np.stack([arm * np.cos(ang), arm * np.sin(ang), np.zeros(4)], axis=1)
        pos[np.abs(pos) < 1e-15] = 0.0
        self.positions_frd_m: Array = pos
        self.spin_ccw: Array = np.array([1.0, 1.0, -1.0, -1.0])
        kl, kd = params.lift_factor_n_s2, params.drag_factor_n_m_s2
        self.allocation: Array = np.vstack([
            np.full(4, kl), -kl * pos[:, 1], kl * pos[:, 0], kd * self.spin_ccw])
        self.allocation_inv: Array = np.linalg.inv(self.allocation)
        self.rotor_speed_min_rad_s = float(params.rotor_speed_min_rad_s)
        self.rotor_speed_max_rad_s = float(params.rotor_speed_max_rad_s)
        self.params = params
        for arr in (self.positions_frd_m, self.spin_ccw, self.allocation, self.allocation_inv):
            arr.setflags(write=False)

    def mix(self, thrust_n: ArrayLike, moments_frd_n_m: ArrayLike, *, armed: bool = True,
            desaturate: bool = True) -> Array:
        """Rotor speed commands (..., 4) rad/s for a total thrust (...,) N and moments (..., 3) N m.

        ``w^2 = A^-1 [T, M]``; with ``desaturate`` a command above the top speed lowers all four
        ``w^2`` by the excess (thrust is given up before the moments, as PX4's mixer does at full
        throttle); then clipped to ``[w_min, w_max]`` (armed) or ``[0, w_max]`` and square-rooted.
        """
        t = np.asarray(thrust_n, dtype=float)
        m = np.asarray(moments_frd_n_m, dtype=float)
        u = np.concatenate([t[..., None], m], axis=-1)
        w2 = u @ self.allocation_inv.T
        top = self.rotor_speed_max_rad_s**2
        if desaturate:
            excess = np.maximum(w2.max(axis=-1, keepdims=True) - top, 0.0)
            w2 = w2 - excess
        lo = self.rotor_speed_min_rad_s**2 if armed else 0.0
        return np.sqrt(np.clip(w2, lo, top))

    def unmix(self, rotor_speed_rad_s: ArrayLike) -> tuple[Array, Array]:
        """(thrust_n (...,), moments_frd_n_m (..., 3)) produced by rotor speeds (..., 4) rad/s."""
        w = np.asarray(rotor_speed_rad_s, dtype=float)
        u = (w * w) @ self.allocation.T
        return u[..., 0], u[..., 1:4]


# ---------------------------------------------------------------------------------------------
# Reference derivative (plain, for tests and for anyone who wants eqs. 1-4 as written)
# ---------------------------------------------------------------------------------------------
def _as_batch(state: ArrayLike, n: int, name: str) -> tuple[Array, bool]:
    x = np.asarray(state, dtype=float)
    single = x.ndim == 1
    if single:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != n:
        raise VehicleModelError(f"{name} has shape {np.shape(state)}: expected ({n},) or (B, {n})")
    return x, single


def _vec_batch(v: ArrayLike | None, batch: int, n: int, name: str) -> Array:
    if v is None:
        return np.zeros((batch, n))
    a = np.asarray(v, dtype=float)
    try:
        return np.broadcast_to(a, (batch, n))
    except ValueError:
        raise VehicleModelError(f"{name} has shape {a.shape}: expected ({n},) or ({batch}, {n})") from None


def derivative(state: ArrayLike, rotor_cmd_rad_s: ArrayLike, wind_force_ned_n: ArrayLike | None,
               params: VehicleParams, moment_frd_n_m: ArrayLike | None = None) -> Array:
    """Time derivative of the state (eqs. 1, 2 + 34, quaternion eq. 3, 4, motor lag).

    Args:
        state: (17,) or (B, 17), layout in the module docstring.
        rotor_cmd_rad_s: (4,) or (B, 4) rotor speed commands, clipped to [0, w_max].
        wind_force_ned_n: external force in NED (N), (3,) or (B, 3) (wind, + contact); None = 0.
        params: the vehicle.
        moment_frd_n_m: external moment about the centre of mass in FRD (N m); None = 0.

    Returns:
        The derivative, same shape as ``state``.
    """
    x, single = _as_batch(state, STATE_SIZE, "state")
    b = x.shape[0]
    cmd = np.clip(_vec_batch(rotor_cmd_rad_s, b, 4, "rotor_cmd_rad_s"), 0.0, params.rotor_speed_max_rad_s)
    force = _vec_batch(wind_force_ned_n, b, 3, "wind_force_ned_n")
    mom = _vec_batch(moment_frd_n_m, b, 3, "moment_frd_n_m")
    mixer = Mixer(params)
    q, omega, w = x[:, QUAT], x[:, OMEGA], x[:, ROTOR]
    thrust, moments = mixer.unmix(w)
    r = rotation_frd_to_ned(q)
    e3 = np.array([0.0, 0.0, 1.0])
    acc = -(thrust / params.mass_kg)[:, None] * r[:, :, 2] + GRAVITY_M_S2 * e3 + force / params.mass_kg
    j = np.array(params.inertia_kg_m2)
    omega_dot = (moments + mom - np.cross(omega, omega * j)) / j
    out = np.concatenate([x[:, VEL], acc, quat_derivative(q, omega), omega_dot,
                          (cmd - w) / params.motor_time_constant_s], axis=1)
    return out[0] if single else out


# ---------------------------------------------------------------------------------------------
# Fast fixed-step integrator
# ---------------------------------------------------------------------------------------------
class RigidBodyStepper:
    """Preallocated in-place RK4 step of a batch of B vehicles in the component-major layout.

    The stepper owns :attr:`x` (17, B): the state, one column per vehicle (``x.T`` is the
    (B, 17) state of the module docstring). :meth:`advance` reads the rotor command from
    :attr:`rotor_cmd` (4, B) (already in [0, w_max]) and the external specific force from
    :attr:`ext_accel` (3, B) (external force / m in NED, m/s^2; gravity is added here), plus the
    external angular acceleration :attr:`ext_ang_accel` (3, B) = J^-1 M_ext when ``with_moment``.
    The caller writes into these buffers (never rebinds them); every view is built once here so
    that a step costs a fixed, small number of NumPy calls.
    """

    def __init__(self, params: VehicleParams, batch: int, dt_s: float) -> None:
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise VehicleModelError(f"batch={batch!r} is out of range: expected an integer >= 1")
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 0.01):
            raise VehicleModelError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 0.01 s")
        self.params = params
        self.batch = b = int(batch)
        self.dt_s = h = float(dt_s)
        tab = _tables(params)
        tt, zt = tab["rot_t"], tab["z_t"]
        nq = 4 * tt
        nt, nz = nq + 3, 3 * zt
        self._rot_idx, self._z_idx = tab["rot_idx"], tab["z_idx"]
        self._rot_coef = np.ascontiguousarray(np.broadcast_to(tab["rot_coef"], (nt, b)))
        self._z_coef = np.ascontiguousarray(np.broadcast_to(tab["z_coef"][None], (4, nz, b)))
        self._z_const = np.ascontiguousarray(np.broadcast_to(tab["z_const"][None, :, None], (4, 3, b)))
        if zt != 2:
            raise VehicleModelError("internal: expected two terms per body-axis component")
        self._alloc = np.ascontiguousarray(tab["alloc_scaled"])
        tau = params.motor_time_constant_s
        self._e_half = math.exp(-0.5 * h / tau)
        self._e_full = math.exp(-h / tau)
        # public buffers
        self.x = np.zeros((STATE_SIZE, b))
        self.rotor_cmd = np.zeros((4, b))
        self.ext_accel = np.zeros((3, b))
        self.ext_ang_accel = np.zeros((3, b))
        x = self.x
        # work buffers and their views
        self._d4 = np.empty((4, b))
        self._w3 = np.empty((4, 3, b))  # rotor speeds at t0, t0 + h/2, t0 + h
        self._w3sq = np.empty((4, 3, b))
        self._tmj = np.empty((4, 3, b))  # [T/m, Mx/Jx, My/Jy, Mz/Jz] at the three times
        self._zs = np.empty((4, 7, b))  # stage inputs (q, omega)
        self._k = np.empty((4, 7, b))  # stage derivatives
        self._g = np.empty((2 * nt, b))
        self._p = np.empty((nt, b))
        self._tmp7 = np.empty((7, b))
        self._gz = np.empty((4, 2 * nz, b))
        self._pz = np.empty((4, nz, b))
        self._ts = np.empty((4, 1, b))
        self._pf = np.empty((6, 3, b))  # [T1 z1, T2 z2, T3 z3, T4 z4, v0, g e3 + a_ext]
        self._dpv = np.empty((2, 3 * b))
        self._n4 = np.empty((4, b))
        self._n1 = np.empty((1, b))
        self._stage_t = np.array([0, 1, 1, 2], dtype=np.intp)
        w3 = self._w3
        self._v_rot = x[13:17]
        self._v_w3_t = (w3[:, 0], w3[:, 1], w3[:, 2])
        self._v_w3sq = self._w3sq.reshape(4, 3 * b)
        self._v_tmj = self._tmj.reshape(4, 3 * b)
        self._v_tmj_m = self._tmj[1:4]
        self._v_mj = (self._tmj[1:4, 0], self._tmj[1:4, 1], self._tmj[1:4, 1], self._tmj[1:4, 2])
        self._v_ang = self.ext_ang_accel[:, None, :]
        self._v_zs = tuple(self._zs[s] for s in range(4))
        self._v_k = tuple(self._k[s] for s in range(4))
        self._v_kw = tuple(self._k[s][4:7] for s in range(4))
        self._v_p3 = self._p[:nq].reshape(tt, 4, b)
        self._v_pg = self._p[nq:]
        self._v_kq = tuple(self._k[s][0:4] for s in range(4))
        self._v_ga, self._v_gb = self._g[:nt], self._g[nt:]
        self._v_gza, self._v_gzb = self._gz[:, :nz], self._gz[:, nz:]
        self._v_pz_a, self._v_pz_b = self._pz[:, 0:3], self._pz[:, 3:6]
        self._v_pf4 = self._pf[0:4]
        self._v_pf_v = self._pf[4]
        self._v_pf_g = self._pf[5]
        self._v_pf = self._pf.reshape(6, 3 * b)
        self._v_dpv = self._dpv.reshape(6, b)
        self._v_ts2 = self._ts[:, 0, :]
        self._v_t3 = self._tmj[0]
        self._v_tmp7 = self._tmp7.reshape(1, 7 * b)
        self._v_k4 = self._k.reshape(4, 7 * b)
        self._v_x_pv, self._v_x_v, self._v_x_z, self._v_x_q = x[0:6], x[3:6], x[6:13], x[6:10]
        self._v_n1 = self._n1[0]
        self._wpv = np.array([
            [-h * h / 6.0, -h * h / 6.0, -h * h / 6.0, 0.0, h, 0.5 * h * h],
            [-h / 6.0, -h / 3.0, -h / 3.0, -h / 6.0, 0.0, h],
        ])
        self._wk = np.array([[h / 6.0, h / 3.0, h / 3.0, h / 6.0]])
        self._half = (0.5 * h, 0.5 * h, h)
        self._gvec = np.array([[0.0], [0.0], [GRAVITY_M_S2]])

    def advance(self, with_moment: bool = False, ext_accel: Array | None = None) -> None:
        """One RK4 step of :attr:`x` in place (module docstring).

        ``ext_accel`` (3, B), if given, is used instead of :attr:`ext_accel` (no copy)."""
        mul, add = np.multiply, np.add
        cmd = self.rotor_cmd
        # rotor speeds at t0, t0 + h/2, t0 + h (exact first-order lag), then T/m and M/J there
        d4 = self._d4
        w0, wh, wf = self._v_w3_t
        np.subtract(self._v_rot, cmd, out=d4)
        np.copyto(w0, self._v_rot)
        mul(d4, self._e_half, out=wh)
        add(wh, cmd, out=wh)
        mul(d4, self._e_full, out=wf)
        add(wf, cmd, out=wf)
        mul(self._w3, self._w3, out=self._w3sq)
        np.matmul(self._alloc, self._v_w3sq, out=self._v_tmj)
        if with_moment:
            add(self._v_tmj_m, self._v_ang, out=self._v_tmj_m)
        # rotational RK4 on z = (q, omega)
        zs, ks, kqs, kws, mjs = self._v_zs, self._v_k, self._v_kq, self._v_kw, self._v_mj
        g, p, ga, gb, p3, tmp7 = self._g, self._p, self._v_ga, self._v_gb, self._v_p3, self._tmp7
        pg = self._v_pg
        idx, coef, half = self._rot_idx, self._rot_coef, self._half
        z0 = zs[0]
        np.copyto(z0, self._v_x_z)
        for s in range(4):
            zs[s].take(idx, 0, g, "clip")
            mul(ga, gb, out=p)
            mul(p, coef, out=p)
            add.reduce(p3, axis=0, out=kqs[s])
            add(pg, mjs[s], out=kws[s])
            if s < 3:
                mul(ks[s], half[s], out=tmp7)
                add(z0, tmp7, out=zs[s + 1])
        # translation: thrust-weighted body z axes of the four stage attitudes
        self._zs.take(self._z_idx, 1, self._gz, "clip")
        mul(self._v_gza, self._v_gzb, out=self._pz)
        mul(self._pz, self._z_coef, out=self._pz)
        pf4 = self._v_pf4
        add(self._v_pz_a, self._v_pz_b, out=pf4)
        add(pf4, self._z_const, out=pf4)
        self._v_t3.take(self._stage_t, 0, self._v_ts2, "clip")
        mul(pf4, self._ts, out=pf4)
        np.copyto(self._v_pf_v, self._v_x_v)
        add(self.ext_accel if ext_accel is None else ext_accel, self._gvec, out=self._v_pf_g)
        np.matmul(self._wpv, self._v_pf, out=self._dpv)
        add(self._v_x_pv, self._v_dpv, out=self._v_x_pv)
        # final (q, omega), quaternion renormalisation, rotor speeds
        np.matmul(self._wk, self._v_k4, out=self._v_tmp7)
        add(z0, tmp7, out=self._v_x_z)
        q = self._v_x_q
        mul(q, q, out=self._n4)
        add.reduce(self._n4, axis=0, out=self._v_n1)
        np.sqrt(self._n1, out=self._n1)
        np.divide(q, self._n1, out=q)
        np.copyto(self._v_rot, wf)


# ---------------------------------------------------------------------------------------------
# Scalar step for one vehicle (the simulator's B = 1 path)
# ---------------------------------------------------------------------------------------------
def _factored(pairs: list[tuple[float, str]]) -> str:
    """``sum c_i t_i`` as Python source, with a common |c| factored out when all are equal."""
    pairs = [(c, t) for c, t in pairs if c != 0.0]
    if not pairs:
        return "0.0"
    mag = abs(pairs[0][0])
    if all(abs(abs(c) - mag) <= 1e-12 * mag for c, _ in pairs):
        body = "".join(("+ " if c > 0 else "- ") + t + " " for c, t in pairs).strip()
        body = body[2:] if body.startswith("+ ") else body
        return body if mag == 1.0 else f"{mag!r} * ({body})"
    return " + ".join(f"{c!r} * {t}" for c, t in pairs)


def _bilinear_expr(terms: list[tuple[int, int, float]], names: tuple[str, ...]) -> str:
    return _factored([(c, f"{names[a]} * {names[b]}") for a, b, c in terms])


def _linear_expr(row: np.ndarray, names: tuple[str, ...]) -> str:
    return _factored([(float(c), n) for c, n in zip(row, names, strict=True)])


_BASE7 = ("q0", "q1", "q2", "q3", "w0", "w1", "w2")


@functools.lru_cache(maxsize=32)
def scalar_stepper(params: VehicleParams, dt_s: float) -> Any:
    """A pure-Python RK4 step for ONE vehicle, the same arithmetic as :class:`RigidBodyStepper`.

    Returns ``f(x, cmd, acc, ang) -> list`` with ``x`` the 17 state floats (any sequence),
    ``cmd`` the 4 rotor commands (rad/s, already in [0, w_max]), ``acc`` the external force / m
    (3, NED, m/s^2) and ``ang`` the external J^-1 M (3, FRD, rad/s^2). For one vehicle, Python
    floats beat NumPy's per-call overhead by about 4x (``tools/bench_world.py``). The source is
    generated from the same coefficient tables (hence from :mod:`companion.frames`); the tests
    check it against the batched stepper.
    """
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0.0 < dt_s <= 0.01):
        raise VehicleModelError(f"dt_s={dt_s!r} is out of range: expected 0 < dt_s <= 0.01 s")
    h = float(dt_s)
    tab = _tables(params)
    alloc = tab["alloc_scaled"]
    tau = params.motor_time_constant_s
    e_half, e_full = math.exp(-0.5 * h / tau), math.exp(-h / tau)
    qt = tab["q_terms_list"]
    gt = tab["g_terms_list"]
    zt = tab["z_terms_list"]
    zc = tab["z_const"]
    L: list[str] = []
    L.append("def _step(x, cmd, acc, ang):")
    L.append("    px, py, pz, vx, vy, vz, q0, q1, q2, q3, w0, w1, w2, r0, r1, r2, r3 = x")
    L.append("    c0, c1, c2, c3 = cmd")
    L.append("    ax, ay, az = acc")
    L.append(f"    az += {GRAVITY_M_S2!r}")
    L.append("    bx, by, bz = ang")
    for i in range(4):
        L.append(f"    d{i} = r{i} - c{i}")
        L.append(f"    h{i} = c{i} + d{i} * {e_half!r}")
        L.append(f"    f{i} = c{i} + d{i} * {e_full!r}")
    for tag, src in (("0", "r"), ("1", "h"), ("2", "f")):
        for i in range(4):
            L.append(f"    s{tag}{i} = {src}{i} * {src}{i}")
        names = tuple(f"s{tag}{i}" for i in range(4))
        L.append(f"    T{tag} = {_linear_expr(alloc[0], names)}")
        for r, ext in ((1, "bx"), (2, "by"), (3, "bz")):
            L.append(f"    M{tag}{r} = {_linear_expr(alloc[r], names)} + {ext}")
    stage_time = ("0", "1", "1", "2")
    inc = (0.5 * h, 0.5 * h, h)
    cur = _BASE7
    for s_ in range(4):
        tg = stage_time[s_]
        for i in range(4):
            L.append(f"    k{s_}_{i} = {_bilinear_expr(qt[i], cur)}")
        for i in range(3):
            L.append(f"    k{s_}_{4 + i} = {_bilinear_expr(gt[i], cur)} + M{tg}{i + 1}")
        for i in range(3):
            L.append(f"    Z{s_}_{i} = T{tg} * ({_bilinear_expr(zt[i], cur)} + {float(zc[i])!r})")
        if s_ < 3:
            nxt = tuple(f"y{s_}_{i}" for i in range(7))
            for i in range(7):
                L.append(f"    {nxt[i]} = {_BASE7[i]} + {inc[s_]!r} * k{s_}_{i}")
            cur = nxt
    for i in range(7):
        L.append(f"    n{i} = {_BASE7[i]} + ({h / 6.0!r} * k0_{i} + {h / 3.0!r} * k1_{i} + {h / 3.0!r} * k2_{i} + {h / 6.0!r} * k3_{i})")
    L.append("    nn = 1.0 / (n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3) ** 0.5")
    for i, (pn, vn, an) in enumerate((("px", "vx", "ax"), ("py", "vy", "ay"), ("pz", "vz", "az"))):
        L.append(f"    P{i} = {pn} + ({-h * h / 6.0!r} * Z0_{i} + {-h * h / 6.0!r} * Z1_{i} + {-h * h / 6.0!r} * Z2_{i} + {h!r} * {vn} + {0.5 * h * h!r} * {an})")
        L.append(f"    V{i} = {vn} + ({-h / 6.0!r} * Z0_{i} + {-h / 3.0!r} * Z1_{i} + {-h / 3.0!r} * Z2_{i} + {-h / 6.0!r} * Z3_{i} + {h!r} * {an})")
    L.append("    return [P0, P1, P2, V0, V1, V2, n0 * nn, n1 * nn, n2 * nn, n3 * nn, n4, n5, n6, f0, f1, f2, f3]")
    src = "\n".join(L) + "\n"
    ns: dict[str, Any] = {}
    exec(compile(src, f"<sitl_bridge.vehicle scalar step dt={h}>", "exec"), ns)  # noqa: S102
    fn = ns["_step"]
    fn.__doc__ = "Generated scalar RK4 step (see scalar_stepper).\n\n" + src
    return fn


def step(state: ArrayLike, rotor_cmd_rad_s: ArrayLike, wind_force_ned_n: ArrayLike | None,
         params: VehicleParams, dt: float, moment_frd_n_m: ArrayLike | None = None) -> Array:
    """Pure fixed step: the state after ``dt`` s (RK4, quaternion renormalised; module docstring).

    Args:
        state: (17,) or (B, 17).
        rotor_cmd_rad_s: (4,) or (B, 4) rotor speed commands (rad/s), held over the step and
            clipped to [0, w_max].
        wind_force_ned_n: external force (N, NED) held over the step: the wind force of eq. 34
            (plus a contact force if any); (3,) or (B, 3); None = 0.
        params: the vehicle.
        dt: step (s), 0 < dt <= 0.01.
        moment_frd_n_m: external moment about the centre of mass (N m, FRD); None = 0.

    Returns:
        A new state array of the same shape; the input is not modified.
    """
    x, single = _as_batch(state, STATE_SIZE, "state")
    b = x.shape[0]
    stepper = RigidBodyStepper(params, b, dt)
    stepper.rotor_cmd[:] = np.clip(_vec_batch(rotor_cmd_rad_s, b, 4, "rotor_cmd_rad_s"),
                                   0.0, params.rotor_speed_max_rad_s).T
    stepper.ext_accel[:] = _vec_batch(wind_force_ned_n, b, 3, "wind_force_ned_n").T / params.mass_kg
    with_moment = moment_frd_n_m is not None
    if with_moment:
        j = np.array(params.inertia_kg_m2)
        stepper.ext_ang_accel[:] = (_vec_batch(moment_frd_n_m, b, 3, "moment_frd_n_m") / j).T
    stepper.x[:] = x.T
    stepper.advance(with_moment)
    res = np.ascontiguousarray(stepper.x.T)
    return res[0] if single else res


def hover_state(params: VehicleParams, pos_ned_m: ArrayLike = (0.0, 0.0, -10.0),
                batch: int | None = None, vel_ned_m_s: ArrayLike = (0.0, 0.0, 0.0),
                yaw_rad: float = 0.0) -> Array:
    """A level state at ``pos_ned_m`` with every rotor at the hover speed sqrt(m g / (4 k_l)).

    Shape (17,) for ``batch=None`` or (B, 17) (``pos_ned_m`` may be (B, 3))."""
    b = 1 if batch is None else int(batch)
    x = np.zeros((b, STATE_SIZE))
    x[:, POS] = np.broadcast_to(np.asarray(pos_ned_m, float), (b, 3))
    x[:, VEL] = np.broadcast_to(np.asarray(vel_ned_m_s, float), (b, 3))
    x[:, 6] = math.cos(0.5 * yaw_rad)
    x[:, 9] = math.sin(0.5 * yaw_rad)
    x[:, ROTOR] = params.hover_rotor_speed_rad_s
    return x[0] if batch is None else x


def rest_state(params: VehicleParams, pos_ned_m: ArrayLike, batch: int | None = None,
               yaw_rad: float = 0.0) -> Array:
    """A level state at rest at ``pos_ned_m`` with the rotors stopped (shapes as :func:`hover_state`)."""
    x = hover_state(params, pos_ned_m, batch, yaw_rad=yaw_rad)
    x[..., ROTOR] = 0.0
    return x
