"""The simulated world: quadrotor + autopilot inner loops + heaving deck + wind + noise + contact.

:class:`World` composes :mod:`sitl_bridge.vehicle` (the 6-DOF body, eqs. 1-4 and 34),
:mod:`sitl_bridge.flight_control` (the attitude / rate loop, run at every physics step),
:mod:`sitl_bridge.deck` (:class:`~sitl_bridge.deck.DeckHeave`, eq. 32, or
:class:`~sitl_bridge.deck.StochasticDeck`), :mod:`sitl_bridge.wind` (eqs. 34-35),
:mod:`sitl_bridge.noise` (the measurement noise n = E w_n), optionally
:mod:`sitl_bridge.estimator_error` (the autopilot's EKF-like estimator error on what it reports,
``WorldConfig.estimator_error``, off by default) and :mod:`sitl_bridge.contact` (pad, gear,
events) for a batch of B independent landings (B = 1 for the server).

Frames and geometry: local NED with its origin at mean sea level; the pad's centre at
``pad_center_ne_m`` (default (0, 0)), its surface ``pad_above_deck_m`` (paper: 1 m) above the
deck's heave surface, which follows the wave: ``z_pad = -(pad_above_deck_m + d(t))``, pad velocity
``(0, 0, -d')``; the sea surface is ``z = -d(t)``. The vehicle starts at ``initial_pos_ned_m``
(paper: (1, 1, -10)) hovering and armed, or resting on the pad disarmed.

Time: :attr:`World.time_s` counts physics steps (``k / physics_rate_hz``, exact). Within a
:meth:`World.step` call the inner setpoint is held; the deck and the wind are evaluated in blocks
for the whole call (``evaluate_block``), the attitude and rate loop and the mixer run at every
physics step, and the contact forces are evaluated only while some member may touch its pad.

Backends: ``numpy`` (component-major batch kernels) or ``scalar`` (Python floats, the same
arithmetic, about 4x faster for one vehicle); ``auto`` picks ``scalar`` for B = 1.

Modules: this one (:class:`World`: construction, state, stepping, outputs) and, importable from
here, :mod:`sitl_bridge.world_config` (:class:`WorldConfig`), :mod:`sitl_bridge.world_outputs`
(the truth and measurement records, landed-state codes), :mod:`sitl_bridge.world_forcing` (deck
and wind over a chunk, knots and interpolation) and :mod:`sitl_bridge.world_kernels` (the
physics-step loops).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ConfigError
from companion.frames import quat_from_euler, quat_multiply, rotation_frd_to_ned
from sitl_bridge.contact import ContactEvent, PadContact
from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.estimator_error import EstimatorError, EstimatorErrorState, apply_attitude_error
from sitl_bridge.flight_control import (
    AttitudeController,
    InnerSetpoint,
    ScalarAttitudeController,
)
from sitl_bridge.noise import SensorNoise
from sitl_bridge.vehicle import (
    STATE_SIZE,
    Mixer,
    RigidBodyStepper,
    hover_state,
    scalar_stepper,
)
from sitl_bridge.wind import Wind
from sitl_bridge.world_config import WorldConfig
from sitl_bridge.world_forcing import DECK_KNOT_S, WIND_KNOT_S, ForcingSeries  # noqa: F401 - importable here
from sitl_bridge.world_kernels import StepKernels
from sitl_bridge.world_outputs import (
    LANDED_STATE_IN_AIR,
    LANDED_STATE_ON_GROUND,
    LANDED_STATE_UNDEFINED,
    DeckMeasurement,
    DeckTruth,
    VehicleMeasurement,
    VehicleTruth,
)
from sitl_bridge.world_ship import ShipChunk, WorldShip

__all__ = [
    "WorldConfig",
    "World",
    "VehicleTruth",
    "DeckTruth",
    "VehicleMeasurement",
    "DeckMeasurement",
    "LANDED_STATE_UNDEFINED",
    "LANDED_STATE_ON_GROUND",
    "LANDED_STATE_IN_AIR",
]

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

MAX_CHUNK_STEPS = 1000
"""Physics steps per internal chunk of :meth:`World.step` (deck, wind and contact blocks)."""
SHIP_CHUNK_STEPS = 100
"""The same with a ship underway: the pad's top-z bound over a chunk (which decides whether the
contact is evaluated at each step) stays within a few decimetres."""


class World(StepKernels):
    """A batch of B simulated landings (module docstring). No I/O; the constructor only builds."""

    def __init__(self, config: WorldConfig | None = None, batch: int = 1) -> None:
        cfg = config or WorldConfig()
        if not isinstance(cfg, WorldConfig):
            raise ConfigError(f"config={cfg!r}: expected a sitl_bridge.world.WorldConfig")
        if isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or batch < 1:
            raise ConfigError(f"batch={batch!r}: expected an integer >= 1")
        b = int(batch)
        if cfg.backend == "scalar" and b != 1:
            raise ConfigError(f"backend 'scalar' with batch={b}: expected batch 1 (use 'numpy' or 'auto')")
        self.config = cfg
        self.batch = b
        self.vehicle = v = cfg.vehicle
        self.dt_s = cfg.dt_s
        self.scalar = cfg.backend == "scalar" or (cfg.backend == "auto" and b == 1)
        root = np.random.default_rng(cfg.seed)
        rng_deck, rng_wind, rng_noise = root.spawn(3)
        self.deck: DeckHeave | StochasticDeck
        if cfg.deck_mode == "sines":
            self.deck = DeckHeave.from_sea(cfg.sea, rng_deck, n_waves=cfg.n_waves, batch=b,
                                                deck_offset_m=cfg.pad_above_deck_m)
        else:
            self.deck = StochasticDeck.from_sea(cfg.sea, rng_deck, accel_bound_m_s2=cfg.deck_accel_bound_m_s2,
                                                batch=b, deck_offset_m=cfg.pad_above_deck_m)
        self.wind = Wind(cfg.wind_mean_m_s, cfg.wind_direction_from_rad, cfg.wind_random_bound_m_s,
                         rng_wind, batch=b)
        self.noise = SensorNoise(rng_noise, bound=cfg.noise_bound, planar_sigma_m=cfg.planar_noise_sigma_m,
                                 planar_vel_sigma_m_s=cfg.planar_vel_noise_sigma_m_s, batch=b)
        # the estimator error's generator: a fourth child, spawned only when the model is on (the
        # deck's, the wind's and the noise's streams do not depend on it)
        self.estimator: EstimatorError | None = None
        if cfg.estimator_error is not None:
            self.estimator = EstimatorError(cfg.estimator_error, root.spawn(1)[0], b)
        self.contact = PadContact(v, cfg.contact_params, b, cfg.pad_center_ne_m)
        self.mixer = Mixer(v)
        self._stepper = RigidBodyStepper(v, b, self.dt_s)
        self._ctrl = AttitudeController(v, b, self.dt_s, cfg.attitude_gains)
        self._sstep = scalar_stepper(v, self.dt_s) if self.scalar else None
        self._sctrl = ScalarAttitudeController(v, self.dt_s, cfg.attitude_gains) if self.scalar else None
        self._k = 0  # physics steps done
        self._forcing = ForcingSeries(self.deck, self.wind, b, self.dt_s, cfg.physics_rate_hz,
                                      v.k_w_n_s_m)
        # the ship underway (a preset with a hull): its own pad kinematics and contact
        self.ship: WorldShip | None = None
        if cfg.ship != "paper":
            assert isinstance(self.deck, DeckHeave)
            self.ship = WorldShip(cfg, self.deck, self.wind, b, cfg.contact_params)
            self._ship_contact = self.ship.contact
        self._ship_now: ShipChunk | None = None
        self._sea_z_now = np.zeros(b)
        self._armed = np.ones(b, dtype=bool)
        self._u = np.zeros((4, b))
        self._w2 = np.zeros((4, b))
        self._mx = np.zeros(b)
        self._ext = np.zeros((3, b))
        self._ainv = np.ascontiguousarray(self.mixer.allocation_inv)
        self._ainv_t = tuple(tuple(float(a) for a in row) for row in self._ainv)
        self._w2_top = self.mixer.rotor_speed_max_rad_s**2
        self._w2_lo = self.mixer.rotor_speed_min_rad_s**2
        self._inv_j = 1.0 / np.array(v.inertia_kg_m2)
        self._inv_j_col = self._inv_j[:, None].copy()
        self._fbuf = np.zeros((3, b))
        self._mbuf = np.zeros((3, b))
        self._accel = np.zeros((b, 3))
        self._frozen = np.zeros(b, dtype=bool)
        self._frozen_pos = np.zeros((b, 3))
        self._events: list[ContactEvent] = []
        self._setpoint = InnerSetpoint.level(b, thrust_n=0.0, yaw_rad=cfg.initial_yaw_rad)
        self._noise_k = -1
        self._noise_planar = np.zeros((b, 4))
        self._noise_vertical = np.zeros((b, 2))
        self._deck_now = self._deck_at_start()
        x = self._stepper.x
        if cfg.start == "hover":
            x[:] = hover_state(v, cfg.initial_pos_ned_m, b, cfg.initial_vel_ned_m_s, cfg.initial_yaw_rad).T
        else:
            pad_z = self._deck_now[0]
            rest_z = pad_z - v.landing_gear_height_m + cfg.contact.static_deflection_m
            st = hover_state(v, (0.0, 0.0, 0.0), b, (0.0, 0.0, 0.0), cfg.initial_yaw_rad)
            st[:, 0:2] = np.asarray(cfg.pad_center_ne_m, float)
            st[:, 2] = rest_z
            st[:, 3:6] = self._deck_now[1]
            st[:, 13:17] = 0.0
            if self.ship is not None:
                self._rest_on_ship_pad(st, rest_z - pad_z)
            x[:] = st.T
            self._armed[:] = False
            self.contact.start_landed(np.ones(b, dtype=bool), 0.0)
        self._setpoint_thrust_hover = v.weight_n

    def _rest_on_ship_pad(self, st: Array, height_m: Array) -> None:
        """A start at rest on a ship's tilted pad: the vehicle's attitude is the deck's (with its
        own heading relative to the deck's: ``initial_yaw_rad`` minus the ship's heading), its
        centre of mass ``-height_m`` along the pad's normal above the pad's centre, moving with
        the deck point there; its body rates are the deck's."""
        assert self._ship_now is not None
        pose = self._ship_now.pose
        q_deck = pose.q_ned_to_deck[0].T  # (B, 4)
        rel_yaw = self.config.initial_yaw_rad - pose.euler_rad[0, 2]  # (B,)
        q_rel = quat_from_euler(np.zeros_like(rel_yaw), np.zeros_like(rel_yaw), rel_yaw)
        st[:, 6:10] = quat_multiply(q_deck, q_rel)
        rot = pose.rot_deck_to_ned[0]  # (3, 3, B)
        off = rot[:, 2, :].T * height_m[:, None]  # (B, 3): the pad normal (deck z) times the height
        st[:, 0:3] = pose.pos_ned_m[0].T + off
        st[:, 3:6] = pose.vel_ned_m_s[0].T + np.cross(pose.omega_ned_rad_s[0].T, off)
        # the deck's rates in the vehicle's body axes (rotated by the relative heading)
        st[:, 10:13] = np.einsum("bji,bj->bi", rotation_frd_to_ned(q_rel), pose.omega_frd_rad_s[0].T)

    # ------------------------------------------------------------------ deck helpers
    def _pad_from_heave(self, h: Array, r: Array) -> tuple[Array, Array]:
        """(pad z (..., B), pad velocity (..., B, 3)) from heave and heave rate (..., B)."""
        pad_z = -(self.config.pad_above_deck_m + h)
        vel = np.zeros(h.shape + (3,))
        vel[..., 2] = -r
        return pad_z, vel

    def _deck_at_start(self) -> tuple[Array, Array, Array, Array, Array]:
        if self.ship is not None:
            ch = self._ship_now = self.ship.chunk(self._k, 0.0, 0)
            self._sea_z_now = ch.sea_z
            self.contact.pad_center_ne_m[:] = ch.pose.pos_ned_m[0, 0:2].T
            return ch.pad_z, ch.pad_v, ch.heave, ch.rate, ch.accel
        h, r, a = self._forcing.deck_series(self._k, 0.0, 0)
        h, r, a = h[0], r[0], a[0]
        pz, pv = self._pad_from_heave(h, r)
        return pz, pv, h, r, a

    # ------------------------------------------------------------------ state access
    @property
    def time_s(self) -> float:
        """Simulation time (s) = physics steps / rate."""
        return self._k * self.dt_s

    @property
    def steps(self) -> int:
        """Physics steps done."""
        return self._k

    @property
    def state(self) -> Array:
        """A copy of the (B, 17) state (layout of :mod:`sitl_bridge.vehicle`)."""
        # np.array, not np.ascontiguousarray: for B = 1 the transpose is already contiguous and
        # ascontiguousarray would return a live view
        return np.array(self._stepper.x.T, order="C")

    def set_state(self, state: ArrayLike) -> None:
        """Replace the vehicle state ((17,) broadcast or (B, 17)); quaternions are normalised."""
        s = np.asarray(state, dtype=float)
        try:
            s = np.broadcast_to(s, (self.batch, STATE_SIZE))
        except ValueError:
            raise ConfigError(f"state has shape {np.shape(state)}: expected (17,) or ({self.batch}, 17)") from None
        if not np.all(np.isfinite(s)):
            raise ConfigError("state has non-finite values: expected finite numbers")
        x = self._stepper.x
        x[:] = s.T
        x[6:10] /= np.linalg.norm(x[6:10], axis=0)

    @property
    def armed(self) -> NDArray[np.bool_]:
        """(B,) armed flags (a copy)."""
        return self._armed.copy()

    def set_armed(self, mask: ArrayLike) -> None:
        """Arm (True) or disarm (False) members: a disarmed member's rotors spin down to 0 and
        its attitude-loop integral is reset. Members in the sea stay disarmed."""
        m = np.array(np.broadcast_to(np.asarray(mask, dtype=bool), (self.batch,)))
        m &= ~self._frozen
        self._ctrl.reset(~m)
        if self._sctrl is not None and not m[0]:
            self._sctrl.reset()
        self._armed[:] = m

    def set_hover_phase(self, mask: ArrayLike) -> None:
        """Members meant to hover or track the deck: a contact then is a ``deck_strike``."""
        self.contact.set_hover_phase(mask)

    @property
    def setpoint(self) -> InnerSetpoint:
        """The inner setpoint held by the last :meth:`step`."""
        return self._setpoint

    # ------------------------------------------------------------------ stepping
    def step(self, setpoint: InnerSetpoint, n_steps: int = 1) -> None:
        """Advance ``n_steps`` physics steps holding ``setpoint`` (validated, (B, ...) shapes).

        Long holds are done in chunks of at most :data:`MAX_CHUNK_STEPS` steps (bounded memory)."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
            raise ConfigError(f"n_steps={n_steps!r}: expected an integer >= 1")
        self._validate_setpoint(setpoint)  # skipped for the values last validated
        self._setpoint = setpoint
        left = int(n_steps)
        most = MAX_CHUNK_STEPS if self.ship is None else SHIP_CHUNK_STEPS
        while left > 0:
            n = min(left, most)
            self._step_chunk(setpoint, n)
            left -= n

    def _step_chunk(self, setpoint: InnerSetpoint, n: int) -> None:
        m = self.vehicle.mass_kg
        t0 = self.time_s
        pad_z: Array | None
        pad_v: Array | None
        if self.ship is None:
            heave, rate, acc = self._forcing.deck_series(self._k, t0, n)  # (n + 1, B)
            pad_z, pad_v = self._pad_from_heave(heave, rate)
            top_z = pad_z
        else:
            ch = self.ship.chunk(self._k, t0, n)
            pad_z = pad_v = None  # the contact takes the pad's pose at each step from the ship
            top_z = ch.top_z_min
        wind_acc = self._forcing.wind_series(self._k, t0, n) / m  # (n, 3, B)
        x = self._stepper.x
        if self.scalar:  # plain floats for one vehicle (the same arithmetic as may_touch)
            active = self.contact.may_touch_scalar(float(x[2, 0]), float(x[5, 0]), float(top_z.min()),
                                                   n * self.dt_s)
        else:
            active = self.contact.may_touch(x[0:3].T, x[3:6].T, top_z.min(axis=0), n * self.dt_s)
        if active and self.ship is not None:
            self.ship.activate()
        if self.scalar:
            self._run_scalar(setpoint, n, t0, wind_acc, pad_z, pad_v, active)
        else:
            self._run_numpy(setpoint, n, t0, wind_acc, pad_z, pad_v, active)
        self._k += n
        if self.ship is None:
            assert pad_z is not None and pad_v is not None
            self._deck_now = (pad_z[n], pad_v[n], heave[n], rate[n], acc[n])
        else:
            self._ship_after_chunk(ch)
        if self.estimator is not None:
            self.estimator.advance(n * self.dt_s)
        self._after_step()

    def _ship_after_chunk(self, ch: ShipChunk) -> None:
        """The pad now (the chunk's last step: its pose is evaluated when asked) and the sea
        check's surface, and its pad centre when a member is below the surface."""
        self._ship_now = ch
        self._sea_z_now = ch.sea_z
        x = self._stepper.x
        if (float(x[2, 0]) > float(ch.sea_z[0])) if self.batch == 1 else np.any(x[2] > ch.sea_z):
            self.contact.pad_center_ne_m[:] = ch.pose.pos_ned_m[0, 0:2].T

    def _after_step(self) -> None:
        heave = self._deck_now[2] if self.ship is None else -self._sea_z_now
        x = self._stepper.x
        if self.scalar:  # plain floats for one vehicle (the same arithmetic as check_sea)
            if self._frozen[0]:
                self._after_step_frozen()
            elif self.contact.check_sea_scalar(self.time_s, (float(x[0, 0]), float(x[1, 0]), float(x[2, 0])),
                                               float(x[5, 0]), -float(heave[0])):
                self._freeze(np.ones(1, dtype=bool))
            self._events.extend(self.contact.events())
            return
        xt = x.T
        new = self.contact.check_sea(self.time_s, xt[:, 0:3], xt[:, 3:6], -heave)
        self._freeze(new)
        self._events.extend(self.contact.events())

    def _freeze(self, new: NDArray[np.bool_]) -> None:
        """Members ``new`` fell into the sea: freeze them there, disarmed."""
        xt = self._stepper.x.T
        if new.any():
            self._frozen |= new
            self._frozen_pos[new] = xt[new, 0:3]
            self._armed[new] = False
            log.info("members %s fell into the sea at t=%.3f s", np.flatnonzero(new).tolist(), self.time_s)
        if self._frozen.any():
            self._after_step_frozen()

    def _after_step_frozen(self) -> None:
        x, fz = self._stepper.x, self._frozen
        x[0:3, fz] = self._frozen_pos[fz].T
        x[3:6, fz] = 0.0
        x[10:17, fz] = 0.0
        self._accel[fz] = 0.0

    # ------------------------------------------------------------------ outputs
    def truth(self) -> VehicleTruth:
        """The true vehicle state (copies, (B, ...))."""
        s = self.state
        q = s[:, 6:10]
        w = s[:, 13:17]
        return VehicleTruth(
            pos_ned_m=s[:, 0:3].copy(), vel_ned_m_s=s[:, 3:6].copy(), accel_ned_m_s2=self._accel.copy(),
            q_ned_to_frd=q.copy(), omega_frd_rad_s=s[:, 10:13].copy(), rotor_speed_rad_s=w.copy(),
            thrust_n=self.vehicle.lift_factor_n_s2 * (w * w).sum(axis=1),
            tilt_cos=1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2),
        )

    def deck_truth(self) -> DeckTruth:
        """The pad's true position, velocity and the deck heave, rate, acceleration now."""
        ch = self._ship_now
        if ch is not None:
            p = ch.pose
            return DeckTruth(p.pos_ned_m[0].T.copy(), ch.pad_v, np.array(ch.heave), np.array(ch.rate),
                             np.array(ch.accel), p.accel_ned_m_s2[0].T.copy(), p.q_ned_to_deck[0].T.copy(),
                             p.omega_frd_rad_s[0].T.copy(), p.ship_pos_ned_m[0].T.copy(),
                             p.ship_vel_ned_m_s[0].T.copy(), p.euler_rad[0, 2].copy())
        pz, pv, h, r, a = self._deck_now
        pos = np.zeros((self.batch, 3))
        pos[:, 0:2] = self.contact.pad_center_ne_m
        pos[:, 2] = pz
        # the paper's deck: level, heaving, at rest
        acc = np.zeros((self.batch, 3))
        acc[:, 2] = -np.asarray(a)
        q = np.zeros((self.batch, 4))
        q[:, 0] = 1.0  # (np.tile costs ~10 us more per call)
        return DeckTruth(pos, np.array(pv), np.array(h), np.array(r), np.array(a), acc, q,
                         np.zeros((self.batch, 3)), pos.copy(), np.array(pv), np.zeros(self.batch))

    def _draw_noise(self) -> None:
        if self._noise_k != self._k:
            # = sample_planar() then sample_vertical(), drawn ahead in blocks (read-only views)
            self._noise_planar, self._noise_vertical = self.noise.sample_pair()
            self._noise_k = self._k

    @property
    def estimator_error(self) -> EstimatorErrorState | None:
        """The autopilot's estimator error now (reported - true), None when the model is off."""
        return None if self.estimator is None else self.estimator.state

    def estimated_vehicle(self) -> VehicleMeasurement:
        """The autopilot's estimate without the white sensor noise: the truth plus the estimator
        error (position, velocity, attitude; the body rates exact); the truth when the model is off.
        Draws nothing (the ground-truth record calls it)."""
        s = self.state
        pos, vel, q = s[:, 0:3].copy(), s[:, 3:6].copy(), s[:, 6:10].copy()
        if self.estimator is not None:
            e = self.estimator.state
            pos += e.pos_ned_m
            vel += e.vel_ned_m_s
            q = apply_attitude_error(q, e.att_rad)
        return VehicleMeasurement(pos, vel, q, s[:, 10:13].copy())

    def measured_vehicle(self) -> VehicleMeasurement:
        """What the autopilot reports: :meth:`estimated_vehicle` with the planar white noise on
        its position and velocity (one draw per time step); with the model off, the truth with
        that noise, the vertical channel and the attitude exact."""
        self._draw_noise()
        if self.estimator is None:
            s = self.state
            pos, vel = s[:, 0:3].copy(), s[:, 3:6].copy()
            pos[:, 0:2] += self._noise_planar[:, 0:2]
            vel[:, 0:2] += self._noise_planar[:, 2:4]
            return VehicleMeasurement(pos, vel, s[:, 6:10].copy(), s[:, 10:13].copy())
        m = self.estimated_vehicle()
        m.pos_ned_m[:, 0:2] += self._noise_planar[:, 0:2]
        m.vel_ned_m_s[:, 0:2] += self._noise_planar[:, 2:4]
        return m

    def measured_deck(self) -> DeckMeasurement:
        """The pad with the relative-measurement noise on its height and vertical speed (bound E)."""
        self._draw_noise()
        d = self.deck_truth()
        pos, vel = d.pad_pos_ned_m.copy(), d.pad_vel_ned_m_s.copy()
        # n on the relative height h - h_pad and its rate: the pad's z and v_z carry -n
        pos[:, 2] -= self._noise_vertical[:, 0]
        vel[:, 2] -= self._noise_vertical[:, 1]
        return DeckMeasurement(pos, vel, d.q_ned_to_deck, d.deck_omega_frd_rad_s, d.pad_accel_ned_m_s2)

    def contact_events(self, since: int = 0) -> list[ContactEvent]:
        """Contact events so far (from index ``since``), in order of emission."""
        return list(self._events[since:])

    def finish(self) -> list[ContactEvent]:
        """Close open impacts (end of a run) and return all events."""
        self.contact.flush(self.time_s)
        self._events.extend(self.contact.events())
        return list(self._events)

    @property
    def landed(self) -> NDArray[np.bool_]:
        """(B,) in contact with the pad continuously for ``landed_time_s``."""
        return self.contact.landed.copy()

    @property
    def in_sea(self) -> NDArray[np.bool_]:
        """(B,) fell into the sea."""
        return self.contact.in_sea.copy()

    @property
    def landed_state(self) -> NDArray[np.int64]:
        """(B,) MAVLink EXTENDED_SYS_STATE.landed_state: 1 on ground, 2 in air, 0 after the sea."""
        out = np.where(self.contact.landed, LANDED_STATE_ON_GROUND, LANDED_STATE_IN_AIR).astype(np.int64)
        out[self.contact.in_sea] = LANDED_STATE_UNDEFINED
        return out

    @property
    def hover_thrust_n(self) -> float:
        """m g (N)."""
        return self.vehicle.mass_kg * GRAVITY_M_S2
