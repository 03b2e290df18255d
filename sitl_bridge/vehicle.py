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

Rotor geometry and the mixer: :mod:`sitl_bridge.mixer` (:class:`Mixer`, PX4 motor order).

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

Modules: this one (:func:`derivative`, :class:`RigidBodyStepper`, :func:`step`) and, re-exported
from here, :mod:`sitl_bridge.vehicle_state` (layout, error type, start states),
:mod:`sitl_bridge.mixer` (:class:`Mixer`), :mod:`sitl_bridge.vehicle_tables` (the coefficient
tables) and :mod:`sitl_bridge.vehicle_scalar` (the generated one-vehicle step).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.frames import quat_derivative, rotation_frd_to_ned
from companion.params import VehicleParams
from sitl_bridge.mixer import Mixer
from sitl_bridge.vehicle_scalar import scalar_stepper
from sitl_bridge.vehicle_state import (
    OMEGA,
    POS,
    QUAT,
    ROTOR,
    STATE_SIZE,
    VEL,
    VehicleModelError,
    hover_state,
    rest_state,
)
from sitl_bridge.vehicle_tables import _tables, quadratic_form_table, quat_rate_table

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

Array = NDArray[np.float64]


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
