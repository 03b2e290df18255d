"""The landing controller: one typed contract ``update(t, measurement, reference) -> command``.

It composes the invariant-ellipsoid altitude law and its decoupling transform
(:mod:`~companion.control.altitude`), the lateral backstepping law
(:mod:`~companion.control.lateral`), the per-autopilot thrust mapping
(:mod:`~companion.control.thrust`) and the ellipsoid monitor (:mod:`~companion.control.monitor`).

Batch: every field of :class:`Measurement` and :class:`Reference` may carry leading batch
dimensions (vectors ``(..., 3)``, quaternions ``(..., 4)``, scalars ``(...)``) and the
controller's state (the wind estimate) has that batch shape, so the Monte Carlo campaign runs
500 landings through exactly this code with one call per tick and no Python loop over the
batch. The daemon runs it with batch shape ``()``.

Units and frames: local NED (m, m/s), attitude ``q_ned_to_frd``, heights up (``h = -z``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import frames
from companion.constants import GRAVITY_M_S2
from companion.control import altitude, lateral, single
from companion.control._num import arr
from companion.control.contract import (
    Command,
    ControllerCounters,
    ControllerState,
    Measurement,
    Reference,
)
from companion.control.estimator import EstimatorParams, RelativeEstimator
from companion.control.monitor import EllipsoidMonitor
from companion.control.thrust import ThrustMapping

if TYPE_CHECKING:
    from companion.gainfile import GainSet
    from companion.params import VehicleParams
    from companion.profile import LandingProfile

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = ["Command", "ControllerCounters", "ControllerState", "LandingController", "Measurement",
           "Reference"]


class LandingController:
    """Altitude (paper Section II.C/III) + lateral (Remark 1) + thrust mapping + monitor.

    ``gains``: a :class:`companion.gainfile.GainSet` (uses ``k``, ``p_nominal``, ``p_noise``,
    ``alpha``/``tau``); ``vehicle``: :class:`companion.params.VehicleParams`; ``profile``:
    :class:`companion.profile.LandingProfile`; ``thrust_map``: the autopilot's
    :class:`~companion.control.thrust.ThrustMapping`. No I/O.
    """

    def __init__(self, gains: GainSet, vehicle: VehicleParams, profile: LandingProfile, thrust_map: ThrustMapping,
                 batch_shape: tuple[int, ...] = ()) -> None:
        self.k = np.array(gains.k, dtype=float)
        self.mass_kg = float(vehicle.mass_kg)
        self.pad_above_deck_m = float(profile.pad_above_deck_m)
        self.max_dt_s = float(profile.max_tick_dt_s)
        self.force_filter_s = float(profile.lateral_force_filter_s)
        self.lateral_gains = lateral.LateralGains.from_profile(profile)
        self.min_tilt_cos = math.cos(profile.max_tilt_rad)
        self.thrust_map = thrust_map
        self.thrust_min_n = 4.0 * vehicle.lift_factor_n_s2 * vehicle.rotor_speed_min_rad_s**2
        # the command 1.0 in the thrust map's units (m g / hover): the actuator's limit as the companion
        # models it (not also the vehicle file's T/W m g: a hover parameter below the true hover thrust
        # would clip the command at hover T/W < 1 and cost range the integrator needs; docs/control.md 7)
        self.thrust_max_n = self.mass_kg * GRAVITY_M_S2 / thrust_map.hover_thrust
        self.monitor = EllipsoidMonitor.from_gains(gains, sigma=profile.attraction_sigma)
        self.batch_shape = tuple(batch_shape)
        # for the batch-shape-() path in floats (companion.control.single)
        self._max_tilt_tan = float(self.lateral_gains.max_tilt_tan)
        self._wind_limit = float(GRAVITY_M_S2 * np.tan(self.lateral_gains.max_tilt_rad))
        self.state = ControllerState(np.zeros(self.batch_shape + (2,)), np.full(self.batch_shape, GRAVITY_M_S2)[()])
        # integral action (a schema-2 gain file; None: the paper's law), altitude.IntegralAction
        self.integral = altitude.IntegralAction.from_gains(float(getattr(gains, "k_integral", 0.0)), self.mass_kg,
                                                           self.thrust_min_n, self.thrust_max_n)
        # relative-state estimation (profile relative_estimator: on); None: the raw measurement, the paper's
        self.estimator: RelativeEstimator | None = None
        if getattr(profile, "relative_estimator", False) is True:
            self.estimator = RelativeEstimator(EstimatorParams.from_profile(profile), profile.control_period_s,
                                               self.batch_shape)

    # -- state --------------------------------------------------------------------------------

    def reset(self, q_ned_to_frd: ArrayLike | None = None, wind_estimate_ned_m_s2: ArrayLike | None = None) -> None:
        """Start (again) without a bump: the wind estimate from a given value, or from the
        attitude of a vehicle holding still (:func:`lateral.hold_wind_estimate`), else zero."""
        if wind_estimate_ned_m_s2 is not None:
            d = np.broadcast_to(arr(wind_estimate_ned_m_s2), self.batch_shape + (2,)).copy()
        elif q_ned_to_frd is not None:
            d = np.broadcast_to(lateral.hold_wind_estimate(q_ned_to_frd), self.batch_shape + (2,)).copy()
            d = lateral.step_wind_estimate(d, np.zeros_like(d), np.zeros(self.batch_shape), self.lateral_gains.max_tilt_rad)
        else:
            d = np.zeros(self.batch_shape + (2,))
        counters = self.state.counters
        self.state = ControllerState(d, np.full(self.batch_shape, GRAVITY_M_S2)[()], None, counters)
        if self.estimator is not None:
            self.estimator.reset()

    @property
    def counters(self) -> ControllerCounters:
        return self.state.counters

    def deck_height_m(self, pad_pos_ned_m: ArrayLike) -> Array:
        """``d_s = h_pad - pad_above_deck_m`` (m)."""
        return -arr(pad_pos_ned_m)[..., 2] - self.pad_above_deck_m

    # -- the tick ------------------------------------------------------------------------------

    single_path = True
    """Batch shape ``()`` through :func:`companion.control.single.update_one` (plain floats, the
    same operations; False: this numpy code, the reference, which the tests compare it with)."""

    def update(self, t_s: ArrayLike, meas: Measurement, ref: Reference) -> Command:
        """One control tick at telemetry time ``t_s`` (s). Advances the wind estimate."""
        if (self.single_path and not self.batch_shape and np.ndim(meas.pos_ned_m) == 1 and np.ndim(self.k) == 1
                and np.ndim(ref.height_m) == 0):
            cmd = single.update_one(self, t_s, meas, ref)
            if cmd is not None:
                return cmd
        st = self.state
        t = arr(t_s)
        if st.t_prev_s is None:
            dt = np.zeros(np.shape(t))[()]
        else:
            dt = np.minimum(np.maximum(t - st.t_prev_s, 0.0), self.max_dt_s)
        est = self.estimator
        if est is not None:  # the laws fly on the estimates (companion.control.estimator)
            meas = est.filter(dt, meas)

        pos = arr(meas.pos_ned_m)
        vel = arr(meas.vel_ned_m_s)
        q = arr(meas.q_ned_to_frd)
        pad = arr(meas.pad_pos_ned_m)
        pad_v = arr(meas.pad_vel_ned_m_s)

        # --- altitude (eqs. 8-11) and decoupling (Section II.C)
        # [()]: numpy scalars rather than 0-d arrays when the batch shape is ()
        deck = -pad[..., 2][()] - self.pad_above_deck_m
        e1, e2 = altitude.heave_error(-pos[..., 2][()], -vel[..., 2][()], deck, -pad_v[..., 2][()],
                                      ref.height_m, ref.height_rate_m_s)
        u = altitude.virtual_control(self.k, e1, e2, ref.height_accel_m_s2)
        if self.integral is not None:
            u = u + st.heave_integral_m_s2
        tau_meas, b3z, yaw_meas = lateral.tilt_vector(q)
        thr = altitude.decoupled_thrust(self.mass_kg, u, b3z, min_tilt_cos=self.min_tilt_cos,
                                        thrust_min_n=self.thrust_min_n, thrust_max_n=self.thrust_max_n)
        thrust, clipped = self.thrust_map.command(thr.thrust_n, thr.tilt_cos_used)
        if est is not None:  # what this command asks for: the estimator's input of the next step
            est.set_input(thr.thrust_n, b3z, tau_meas, self.mass_kg)

        # --- lateral (Remark 1)
        off = arr(ref.lateral_offset_ned_m)
        x1 = pos[..., :2] - pad[..., :2] - off
        x2 = vel[..., :2] - pad_v[..., :2] - arr(ref.lateral_offset_rate_m_s)
        a_r = arr(ref.lateral_offset_accel_m_s2)
        if np.ndim(a_r) == 0:
            a_r = np.broadcast_to(a_r, x1.shape)
        if meas.pad_accel_ned_m_s2 is not None:  # the pad's acceleration fed forward (issue 13)
            a_r = a_r + arr(meas.pad_accel_ned_m_s2)[..., :2]
        lat = lateral.lateral_law(self.lateral_gains, x1, x2, a_r, st.wind_estimate_ned_m_s2,
                                  tau_meas, yaw_meas, ref.yaw_rad, st.specific_force_m_s2)

        # --- monitor (eq. 13, on the measured error)
        mon = self.monitor.evaluate(e1, e2)

        q_sp = lat.q_ned_to_frd
        rates = lat.body_rates_frd_rad_s
        idle = np.asarray(ref.idle, dtype=bool)
        any_idle = bool(idle.any())
        if any_idle:
            level = frames.quat_from_euler(np.zeros_like(e1), np.zeros_like(e1), ref.yaw_rad)
            q_sp = np.where(idle[..., None], level, q_sp)
            rates = np.where(idle[..., None], 0.0, rates)
            thrust = np.where(idle, 0.0, thrust)

        # --- never send a non-finite value: the safe command is level at the held heading, hover thrust
        finite = np.isfinite(q_sp.sum(axis=-1) + rates.sum(axis=-1) + thrust)
        all_finite = bool(finite.all())
        if not all_finite:
            level = frames.quat_from_euler(np.zeros(np.shape(finite)), np.zeros(np.shape(finite)),
                                           np.nan_to_num(arr(ref.yaw_rad)))
            q_sp = np.where(finite[..., None], q_sp, level)
            rates = np.where(finite[..., None], rates, 0.0)
            thrust = np.where(finite, thrust, self.thrust_map.hover_command)

        # --- state update (the wind estimate) only where the tick was finite and not idle
        d_rate = lat.d_hat_rate_m_s3
        if not all_finite or any_idle:
            d_rate = np.where((finite & ~idle & np.isfinite(d_rate).all(axis=-1))[..., None], d_rate, 0.0)
        d_new = lateral.step_wind_estimate(st.wind_estimate_ned_m_s2, d_rate, dt, self.lateral_gains.max_tilt_rad)
        st.wind_estimate_ned_m_s2 = d_new
        if self.integral is not None:  # anti-windup: frozen while saturated, held when idle or not finite
            st.heave_integral_m_s2 = self.integral.step(
                st.heave_integral_m_s2, e1, dt, thr.thrust_saturated | clipped | thr.tilt_limited | idle | ~finite)
        # low-pass of u + g (the thrust's vertical specific force), bounded to [0.3 g, 2 g]
        f_target = np.minimum(np.maximum(u + GRAVITY_M_S2, 0.3 * GRAVITY_M_S2), 2.0 * GRAVITY_M_S2)
        if not all_finite:
            f_target = np.where(np.isfinite(f_target), f_target, GRAVITY_M_S2)
        if self.force_filter_s > 0.0:
            k_f = np.minimum(dt / self.force_filter_s, 1.0)
            st.specific_force_m_s2 = st.specific_force_m_s2 + k_f * (f_target - st.specific_force_m_s2)
        st.t_prev_s = t
        c = st.counters
        c.ticks += int(np.size(e1))
        if any_idle:  # an idle tick's law output is not flown: its saturations are not counted
            flown = ~idle
            c.tilt_limited += int(np.count_nonzero(thr.tilt_limited & flown))
            c.thrust_saturated += int(np.count_nonzero(thr.thrust_saturated & flown))
            c.thrust_clipped += int(np.count_nonzero(clipped & flown))
            c.lateral_tilt_limited += int(np.count_nonzero(lat.tilt_limited & flown))
        else:
            c.tilt_limited += int(np.count_nonzero(thr.tilt_limited))
            c.thrust_saturated += int(np.count_nonzero(thr.thrust_saturated))
            c.thrust_clipped += int(np.count_nonzero(clipped))
            c.lateral_tilt_limited += int(np.count_nonzero(lat.tilt_limited))
        if not all_finite:
            c.non_finite += int(np.size(finite) - np.count_nonzero(finite))

        return Command(
            q_ned_to_frd=q_sp,
            body_rates_frd_rad_s=rates,
            thrust=thrust,
            thrust_n=thr.thrust_n,
            u_m_s2=u,
            e1_m=e1,
            e2_m_s=e2,
            v_nominal=mon.v_nominal,
            v_noise=mon.v_noise,
            deck_m=deck,
            tilt_cos=b3z,
            roll_sp_rad=lat.roll_rad,
            pitch_sp_rad=lat.pitch_rad,
            wind_estimate_ned_m_s2=d_new,
            lateral_error_ned_m=x1,
            tilt_limited=thr.tilt_limited,
            thrust_saturated=thr.thrust_saturated,
            thrust_clipped=clipped,
            lateral_tilt_limited=lat.tilt_limited,
            finite=finite,
        )
