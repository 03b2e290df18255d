"""The simulated world: quadrotor + autopilot inner loops + heaving deck + wind + noise + contact.

:class:`World` composes :mod:`sitl_bridge.vehicle` (the 6-DOF body, eqs. 1-4 and 34),
:mod:`sitl_bridge.flight_control` (the attitude / rate loop, run at every physics step),
:mod:`sitl_bridge.deck` (:class:`~sitl_bridge.deck.DeckHeave`, eq. 32, or
:class:`~sitl_bridge.deck.StochasticDeck`), :mod:`sitl_bridge.wind` (eqs. 34-35),
:mod:`sitl_bridge.noise` (the measurement noise n = E w_n) and :mod:`sitl_bridge.contact` (pad,
gear, events) for a batch of B independent landings (B = 1 for the server).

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
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ConfigError
from companion.params import VehicleParams, load_vehicle
from sitl_bridge.contact import ContactEvent, ContactParams, PadContact
from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.flight_control import (
    AttitudeController,
    AttitudeGains,
    InnerSetpoint,
    ScalarAttitudeController,
)
from sitl_bridge.noise import PAPER_NOISE_BOUND, SensorNoise
from sitl_bridge.sea import SeaState, paper_sea
from sitl_bridge.vehicle import (
    STATE_SIZE,
    Mixer,
    RigidBodyStepper,
    hover_state,
    scalar_stepper,
)
from sitl_bridge.wind import Wind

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

LANDED_STATE_UNDEFINED = 0
"""MAV_LANDED_STATE_UNDEFINED (reported after a fall into the sea)."""
LANDED_STATE_ON_GROUND = 1
"""MAV_LANDED_STATE_ON_GROUND."""
LANDED_STATE_IN_AIR = 2
"""MAV_LANDED_STATE_IN_AIR (3 taking off and 4 landing are the persona's, from its mode)."""

Array = NDArray[np.float64]

DECK_KNOT_S = 0.1
"""Spacing of the exact deck evaluations between which the heave is interpolated (s)."""
MAX_CHUNK_STEPS = 1000
"""Physics steps per internal chunk of :meth:`World.step` (deck, wind and contact blocks)."""
WIND_KNOT_S = 0.05
"""Spacing of the exact wind evaluations between which the force is interpolated (s)."""


def _hermite5_basis(s: Array, big_t: float) -> tuple[Array, Array, Array]:
    """Quintic Hermite basis on [0, T] at s = t / T: value, first and second derivative (in t)
    rows for the coefficients (y0, y0', y0'', y1, y1', y1'')."""
    s2, s3, s4, s5 = s * s, s**3, s**4, s**5
    h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h10 = s - 6 * s3 + 8 * s4 - 3 * s5
    h20 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5
    h01 = 10 * s3 - 15 * s4 + 6 * s5
    h11 = -4 * s3 + 7 * s4 - 3 * s5
    h21 = 0.5 * s3 - s4 + 0.5 * s5
    d00 = -30 * s2 + 60 * s3 - 30 * s4
    d10 = 1 - 18 * s2 + 32 * s3 - 15 * s4
    d20 = s - 4.5 * s2 + 6 * s3 - 2.5 * s4
    d01 = 30 * s2 - 60 * s3 + 30 * s4
    d11 = -12 * s2 + 28 * s3 - 15 * s4
    d21 = 1.5 * s2 - 4 * s3 + 2.5 * s4
    e00 = -60 * s + 180 * s2 - 120 * s3
    e10 = -36 * s + 96 * s2 - 60 * s3
    e20 = 1 - 9 * s + 18 * s2 - 10 * s3
    e01 = 60 * s - 180 * s2 + 120 * s3
    e11 = -24 * s + 84 * s2 - 60 * s3
    e21 = 3 * s - 12 * s2 + 10 * s3
    t, t2 = big_t, big_t * big_t
    val = np.stack([h00, t * h10, t2 * h20, h01, t * h11, t2 * h21], axis=1)
    der = np.stack([d00 / t, d10, t * d20, d01 / t, d11, t * d21], axis=1)
    acc = np.stack([e00 / t2, e10 / t, e20, e01 / t2, e11 / t, e21], axis=1)
    return val, der, acc


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a world (validated on creation; one-line :class:`ConfigError`).

    Attributes:
        vehicle: the quadrotor (default: the paper's Table I vehicle).
        physics_rate_hz: physics (and attitude loop) rate, Hz (default 1000).
        sea: the sea state (default: the paper's SS6 at 30 kt).
        deck_mode: ``"sines"`` (eq. 32, :class:`DeckHeave`) or ``"stochastic"``.
        n_waves: N of eq. 32 (paper 500).
        deck_accel_bound_m_s2: the stochastic deck's bound (None: 3 sigma of the sea's band).
        wind_mean_m_s: V_const of eq. 35 (paper 15.4 m/s).
        wind_direction_from_rad: where the wind comes from, clockwise from north.
        wind_random_bound_m_s: bound of V_rand (paper 0.5 m/s).
        noise_bound: E's diagonal (relative height m, vertical speed m/s), paper (0.141, 0.141).
        planar_noise_sigma_m, planar_vel_noise_sigma_m_s: planar measurement noise (sigma).
        initial_pos_ned_m, initial_vel_ned_m_s, initial_yaw_rad: the start (paper (1, 1, -10)).
        start: ``"hover"`` (airborne, armed, rotors at the hover speed) or ``"landed"``
            (resting on the pad, disarmed, rotors stopped).
        pad_center_ne_m: the pad's centre (north, east), m.
        pad_above_deck_m: pad surface above the deck's heave surface (paper 1 m).
        pad_radius_m: the pad's radius (m); overrides ``contact.pad_radius_m``.
        contact: the gear's contact law and the event thresholds.
        attitude_gains: the simulated autopilot's attitude / rate gains.
        backend: ``"auto"``, ``"numpy"`` or ``"scalar"`` (B = 1 only).
        seed: seeds the deck, the wind and the noise (children of ``default_rng(seed)``).
    """

    vehicle: VehicleParams = field(default_factory=load_vehicle)
    physics_rate_hz: float = 1000.0
    sea: SeaState = field(default_factory=paper_sea)
    deck_mode: str = "sines"
    n_waves: int = 500
    deck_accel_bound_m_s2: float | None = None
    wind_mean_m_s: float = 15.4
    wind_direction_from_rad: float = 0.0
    wind_random_bound_m_s: float = 0.5
    noise_bound: tuple[float, float] = PAPER_NOISE_BOUND
    planar_noise_sigma_m: float = 0.141 / 3.0
    planar_vel_noise_sigma_m_s: float = 0.141 / 3.0
    initial_pos_ned_m: tuple[float, float, float] = (1.0, 1.0, -10.0)
    initial_vel_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_yaw_rad: float = 0.0
    start: str = "hover"
    pad_center_ne_m: tuple[float, float] = (0.0, 0.0)
    pad_above_deck_m: float = 1.0
    pad_radius_m: float = 2.5
    contact: ContactParams = field(default_factory=ContactParams)
    attitude_gains: AttitudeGains = field(default_factory=AttitudeGains)
    backend: str = "auto"
    seed: int = 0

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> ConfigError:
            return ConfigError(f"WorldConfig.{name}={getattr(self, name)!r}: expected {expected}")

        def finite(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise bad(name, "a finite number")
            return float(v)

        if not isinstance(self.vehicle, VehicleParams):
            raise bad("vehicle", "a companion.params.VehicleParams")
        if not isinstance(self.sea, SeaState):
            raise bad("sea", "a sitl_bridge.sea.SeaState")
        rate = finite("physics_rate_hz")
        if not 100.0 <= rate <= 10000.0:
            raise bad("physics_rate_hz", "a rate in 100..10000 Hz")
        if self.deck_mode not in ("sines", "stochastic"):
            raise bad("deck_mode", "'sines' or 'stochastic'")
        if isinstance(self.n_waves, bool) or not isinstance(self.n_waves, int) or self.n_waves < 1:
            raise bad("n_waves", "an integer >= 1")
        if self.deck_accel_bound_m_s2 is not None and not (finite("deck_accel_bound_m_s2") > 0.0):
            raise bad("deck_accel_bound_m_s2", "None or a bound > 0 (m/s^2)")
        if finite("wind_mean_m_s") < 0.0:
            raise bad("wind_mean_m_s", "a speed >= 0 (m/s)")
        finite("wind_direction_from_rad")
        if not finite("wind_random_bound_m_s") > 0.0:
            raise bad("wind_random_bound_m_s", "a bound > 0 (m/s)")
        for name in ("planar_noise_sigma_m", "planar_vel_noise_sigma_m_s", "pad_radius_m"):
            if not finite(name) > 0.0:
                raise bad(name, "a value > 0")
        if finite("pad_above_deck_m") < 0.0:
            raise bad("pad_above_deck_m", "a height >= 0 (m)")
        finite("initial_yaw_rad")
        for name, n in (("initial_pos_ned_m", 3), ("initial_vel_ned_m_s", 3), ("pad_center_ne_m", 2),
                        ("noise_bound", 2)):
            v = getattr(self, name)
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise bad(name, f"{n} finite numbers") from None
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise bad(name, f"{n} finite numbers")
        if np.any(np.asarray(self.noise_bound, float) <= 0.0):
            raise bad("noise_bound", "two bounds > 0 (m, m/s)")
        if self.start not in ("hover", "landed"):
            raise bad("start", "'hover' or 'landed'")
        if self.backend not in ("auto", "numpy", "scalar"):
            raise bad("backend", "'auto', 'numpy' or 'scalar'")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise bad("seed", "an integer >= 0")

    @property
    def dt_s(self) -> float:
        """Physics step (s)."""
        return 1.0 / self.physics_rate_hz

    @property
    def contact_params(self) -> ContactParams:
        """:attr:`contact` with the pad radius of :attr:`pad_radius_m`."""
        return dataclasses.replace(self.contact, pad_radius_m=self.pad_radius_m)

    def to_metadata(self) -> dict[str, Any]:
        """A JSON-able description (for records)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                v = {k: (list(x) if isinstance(x, tuple) else x) for k, x in dataclasses.asdict(v).items()}
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


@dataclass(frozen=True)
class VehicleTruth:
    """The vehicle's true state, arrays with a leading batch axis (B, ...).

    ``accel_ned_m_s2`` is the mean acceleration over the last physics step; ``thrust_n`` the
    rotors' total thrust k_l sum w^2; ``tilt_cos`` = cos(phi) cos(theta)."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    accel_ned_m_s2: Array
    q_ned_to_frd: Array
    omega_frd_rad_s: Array
    rotor_speed_rad_s: Array
    thrust_n: Array
    tilt_cos: Array


@dataclass(frozen=True)
class DeckTruth:
    """The pad's true state: position and velocity (B, 3) NED; heave d (up), d', d'' (B,)."""

    pad_pos_ned_m: Array
    pad_vel_ned_m_s: Array
    heave_m: Array
    heave_rate_m_s: Array
    heave_accel_m_s2: Array


@dataclass(frozen=True)
class VehicleMeasurement:
    """What the vehicle's own sensors report: planar position and velocity with noise, the
    vertical channel and the attitude exact (the relative-height noise is on the deck side)."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    q_ned_to_frd: Array
    omega_frd_rad_s: Array


@dataclass(frozen=True)
class DeckMeasurement:
    """What the ship's deck reference unit reports: the pad with the noise of the relative
    measurement (n = E w_n on the pad's height and vertical speed, |n_i| <= E_ii)."""

    pad_pos_ned_m: Array
    pad_vel_ned_m_s: Array


class World:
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
        if cfg.deck_mode == "sines":
            self.deck: Any = DeckHeave.from_sea(cfg.sea, rng_deck, n_waves=cfg.n_waves, batch=b,
                                                deck_offset_m=cfg.pad_above_deck_m)
        else:
            self.deck = StochasticDeck.from_sea(cfg.sea, rng_deck, accel_bound_m_s2=cfg.deck_accel_bound_m_s2,
                                                batch=b, deck_offset_m=cfg.pad_above_deck_m)
        self.wind = Wind(cfg.wind_mean_m_s, cfg.wind_direction_from_rad, cfg.wind_random_bound_m_s,
                         rng_wind, batch=b)
        self.noise = SensorNoise(rng_noise, bound=cfg.noise_bound, planar_sigma_m=cfg.planar_noise_sigma_m,
                                 planar_vel_sigma_m_s=cfg.planar_vel_noise_sigma_m_s, batch=b)
        self.contact = PadContact(v, cfg.contact_params, b, cfg.pad_center_ne_m)
        self.mixer = Mixer(v)
        self._stepper = RigidBodyStepper(v, b, self.dt_s)
        self._ctrl = AttitudeController(v, b, self.dt_s, cfg.attitude_gains)
        self._sstep = scalar_stepper(v, self.dt_s) if self.scalar else None
        self._sctrl = ScalarAttitudeController(v, self.dt_s, cfg.attitude_gains) if self.scalar else None
        self._k = 0  # physics steps done
        self._deck_cache: dict[int, Any] = {}
        self._wind_cache: dict[int, Any] = {}
        self._deck_knot_steps = max(1, int(round(DECK_KNOT_S * cfg.physics_rate_hz)))
        self._wind_knot_steps = max(1, int(round(WIND_KNOT_S * cfg.physics_rate_hz)))
        self._hermite = _hermite5_basis(np.arange(self._deck_knot_steps + 1) / self._deck_knot_steps,
                                        self._deck_knot_steps * self.dt_s)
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
            st[:, 5] = self._deck_now[1][:, 2]
            st[:, 13:17] = 0.0
            x[:] = st.T
            self._armed[:] = False
            self.contact.start_landed(np.ones(b, dtype=bool), 0.0)
        self._setpoint_thrust_hover = v.weight_n

    # ------------------------------------------------------------------ deck helpers
    def _pad_from_heave(self, h: Array, r: Array) -> tuple[Array, Array]:
        """(pad z (..., B), pad velocity (..., B, 3)) from heave and heave rate (..., B)."""
        pad_z = -(self.config.pad_above_deck_m + h)
        vel = np.zeros(h.shape + (3,))
        vel[..., 2] = -r
        return pad_z, vel

    def _deck_at_start(self) -> tuple[Array, Array, Array, Array, Array]:
        h, r, a = self._deck_series(0.0, 0)
        h, r, a = h[0], r[0], a[0]
        pz, pv = self._pad_from_heave(h, r)
        return pz, pv, h, r, a

    def _knots(self, cache: dict[int, Any], spacing: int, k0: int, n: int,
               evaluate: Any) -> list[int]:
        """Grid knots (in physics steps, multiples of ``spacing``) covering [k0, k0 + n], with
        their values in ``cache`` (evaluated once each, older knots dropped)."""
        j0 = k0 // spacing
        j1 = max(-(-(k0 + n) // spacing), j0 + 1)
        kn = [j * spacing for j in range(j0, j1 + 1)]
        missing = [k for k in kn if k not in cache]
        if missing:
            vals = evaluate(self.dt_s * np.asarray(missing, dtype=float))
            for i, k in enumerate(missing):
                cache[k] = tuple(v[i] for v in vals)
        for k in [k for k in cache if k < kn[0]]:
            del cache[k]
        return kn

    def _deck_series(self, t0: float, n: int) -> tuple[Array, Array, Array]:
        """Heave, rate, acceleration (n + 1, B) at t0 + k dt, k = 0..n.

        :class:`StochasticDeck`: its exact block (:meth:`~sitl_bridge.deck.StochasticDeck.evaluate_block`).
        :class:`DeckHeave`: evaluated exactly on a grid of knots :data:`DECK_KNOT_S` apart (each
        knot once) and interpolated between them by the quintic Hermite polynomial of the exact
        heave, rate and acceleration at both knots: the error is ~ (w T)^6 / 46080 of the wave
        amplitude, below 1e-8 m for the paper's band (fastest wave 2.8 rad/s). Evaluating 500
        waves for 500 members at every 1 kHz step would cost ~2 ms a step."""
        dt = self.dt_s
        if not isinstance(self.deck, DeckHeave):
            return self.deck.evaluate_block(t0, dt, n + 1)
        k0 = self._k
        sp = self._deck_knot_steps
        kn = self._knots(self._deck_cache, sp, k0, n, self.deck.evaluate)
        b = self.batch
        out_h, out_r, out_a = np.empty((n + 1, b)), np.empty((n + 1, b)), np.empty((n + 1, b))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n)
            if hi < lo:
                continue
            bh, br, ba = (m_[lo - ka:hi - ka + 1] for m_ in self._hermite)  # (L + 1, 6) each
            ya, yb = self._deck_cache[ka], self._deck_cache[kb]
            coef = np.stack([ya[0], ya[1], ya[2], yb[0], yb[1], yb[2]])  # (6, B)
            sl = slice(lo - k0, hi - k0 + 1)
            out_h[sl] = bh @ coef
            out_r[sl] = br @ coef
            out_a[sl] = ba @ coef
        return out_h, out_r, out_a

    def _wind_series(self, t0: float, n: int) -> Array:
        """Wind force (n, 3, B) N at t0 + k dt, k = 0..n-1: exact on a grid of knots
        :data:`WIND_KNOT_S` apart, linear between them (the random part's band ends at 0.5 Hz:
        the interpolation error is below 1e-3 m/s of wind, 2e-4 N)."""
        k0 = self._k
        sp = self._wind_knot_steps
        kw = self.vehicle.k_w_n_s_m

        def ev(t: Array) -> tuple[Array]:
            return (np.ascontiguousarray(self.wind.force_ned_n(t, kw).transpose(0, 2, 1)),)  # (K, 3, B)

        kn = self._knots(self._wind_cache, sp, k0, n, ev)
        out = np.empty((n, 3, self.batch))
        for ka, kb in zip(kn[:-1], kn[1:], strict=True):
            lo, hi = max(ka, k0), min(kb, k0 + n - 1)
            if hi < lo:
                continue
            s = ((np.arange(lo, hi + 1) - ka) / sp)[:, None, None]
            fa, fb = self._wind_cache[ka][0], self._wind_cache[kb][0]
            out[lo - k0:hi - k0 + 1] = fa[None] + s * (fb - fa)[None]
        return out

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
        return np.ascontiguousarray(self._stepper.x.T)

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
        setpoint.validate(self.batch)
        self._setpoint = setpoint
        left = int(n_steps)
        while left > 0:
            n = min(left, MAX_CHUNK_STEPS)
            self._step_chunk(setpoint, n)
            left -= n

    def _step_chunk(self, setpoint: InnerSetpoint, n: int) -> None:
        m = self.vehicle.mass_kg
        t0 = self.time_s
        heave, rate, acc = self._deck_series(t0, n)  # (n + 1, B)
        pad_z, pad_v = self._pad_from_heave(heave, rate)
        wind_acc = self._wind_series(t0, n) / m  # (n, 3, B)
        x = self._stepper.x
        active = self.contact.may_touch(x[0:3].T, x[3:6].T, pad_z.min(axis=0), n * self.dt_s)
        if self.scalar:
            self._run_scalar(setpoint, n, t0, wind_acc, pad_z, pad_v, active)
        else:
            self._run_numpy(setpoint, n, t0, wind_acc, pad_z, pad_v, active)
        self._k += n
        self._deck_now = (pad_z[n], pad_v[n], heave[n], rate[n], acc[n])
        self._after_step()

    def _run_numpy(self, sp: InnerSetpoint, n: int, t0: float, wind_acc: Array, pad_z: Array,
                   pad_v: Array, active: bool) -> None:
        st, ctrl, contact = self._stepper, self._ctrl, self.contact
        ctrl.prepare(sp)
        x = st.x
        q, om = x[6:10], x[10:13]
        u, w2, mx, cmd = self._u, self._w2, self._mx, st.rotor_cmd
        ainv, top, lo = self._ainv, self._w2_top, self._w2_lo
        all_armed = bool(self._armed.all())
        armed_f = self._armed.astype(float)
        acc_blk = wind_acc
        ext = self._ext
        m = self.vehicle.mass_kg
        v_before = x[3:6].copy()
        fbuf, mbuf = self._fbuf, self._mbuf
        inv_m = 1.0 / m
        inv_j = self._inv_j_col
        padv_cm = np.ascontiguousarray(pad_v.transpose(0, 2, 1))
        t0k = t0
        for k in range(n):
            freeze = None
            if active:
                pv = padv_cm[k]
                touching, pen = contact.forces_cm(x, pad_z[k], pv, fbuf, mbuf)
                contact.update_events(t0k + k * self.dt_s, x[5] - pv[2], touching, pen)
                np.multiply(fbuf, inv_m, out=ext)
                np.add(ext, acc_blk[k], out=ext)
                np.multiply(mbuf, inv_j, out=st.ext_ang_accel)
                freeze = touching
            ctrl.thrust_cm(q, u)
            ctrl.moments_cm(q, om, u, freeze)
            np.matmul(ainv, u, out=w2)
            np.maximum.reduce(w2, axis=0, out=mx)
            np.subtract(mx, top, out=mx)
            np.maximum(mx, 0.0, out=mx)
            np.subtract(w2, mx, out=w2)
            np.minimum(w2, top, out=w2)
            np.maximum(w2, lo, out=w2)
            np.sqrt(w2, out=cmd)
            if not all_armed:
                np.multiply(cmd, armed_f, out=cmd)
            if k == n - 1:
                v_before = x[3:6].copy()
            if active:
                st.advance(True, ext)
            else:
                st.advance(False, acc_blk[k])
        self._accel = ((x[3:6] - v_before) / self.dt_s).T

    def _run_scalar(self, sp: InnerSetpoint, n: int, t0: float, wind_acc: Array, pad_z: Array,
                    pad_v: Array, active: bool) -> None:
        ctrl, f, contact = self._sctrl, self._sstep, self.contact
        assert ctrl is not None and f is not None
        ctrl.prepare(sp, 0)
        x = self._stepper.x
        xs = x[:, 0].tolist()
        acc = wind_acc[:, :, 0].tolist()
        (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = self._ainv_t
        top, lo = self._w2_top, self._w2_lo
        armed = bool(self._armed[0])
        m = self.vehicle.mass_kg
        ij = self._inv_j
        zero3 = (0.0, 0.0, 0.0)
        thrust, moments = ctrl.thrust, ctrl.moments
        v_before = xs[3:6]
        forces, events = contact.forces_scalar, contact.update_events_scalar
        inv_m, dt = 1.0 / m, self.dt_s
        ij0, ij1, ij2 = (float(v) for v in ij)
        if active:
            pz_l = pad_z[:, 0].tolist()
            pv_l = [tuple(r) for r in pad_v[:, 0, :].tolist()]
        for k in range(n):
            freeze = False
            ang = zero3
            ak = acc[k]
            if active:
                pzk, pvk = pz_l[k], pv_l[k]
                fx, fy, fz, bx, by, bz, touching, pen = forces(xs, pzk, pvk)
                events(t0 + k * dt, xs[5] - pvk[2], touching, pen)
                ak = (ak[0] + fx * inv_m, ak[1] + fy * inv_m, ak[2] + fz * inv_m)
                ang = (bx * ij0, by * ij1, bz * ij2)
                freeze = touching
            q0, q1, q2, q3, w0, w1, w2 = xs[6:13]
            t = thrust(q1, q2)
            mx_, my_, mz_ = moments(q0, q1, q2, q3, w0, w1, w2, freeze)
            if armed:
                s0 = ((a00 * t + a01 * mx_) + a02 * my_) + a03 * mz_
                s1 = ((a10 * t + a11 * mx_) + a12 * my_) + a13 * mz_
                s2 = ((a20 * t + a21 * mx_) + a22 * my_) + a23 * mz_
                s3 = ((a30 * t + a31 * mx_) + a32 * my_) + a33 * mz_
                mx = max(s0, s1, s2, s3) - top
                if mx > 0.0:
                    s0 -= mx
                    s1 -= mx
                    s2 -= mx
                    s3 -= mx
                c0 = math.sqrt(lo if s0 < lo else (top if s0 > top else s0))
                c1 = math.sqrt(lo if s1 < lo else (top if s1 > top else s1))
                c2 = math.sqrt(lo if s2 < lo else (top if s2 > top else s2))
                c3 = math.sqrt(lo if s3 < lo else (top if s3 > top else s3))
                cmd = (c0, c1, c2, c3)
            else:
                cmd = (0.0, 0.0, 0.0, 0.0)
            if k == n - 1:
                v_before = xs[3:6]
            xs = f(xs, cmd, ak, ang)
        x[:, 0] = xs
        self._accel = ((np.asarray(xs[3:6]) - np.asarray(v_before)) / self.dt_s)[None, :]

    def _after_step(self) -> None:
        heave = self._deck_now[2]
        x = self._stepper.x
        xt = x.T
        new = self.contact.check_sea(self.time_s, xt[:, 0:3], xt[:, 3:6], -heave)
        if new.any():
            self._frozen |= new
            self._frozen_pos[new] = xt[new, 0:3]
            self._armed[new] = False
            log.info("members %s fell into the sea at t=%.3f s", np.flatnonzero(new).tolist(), self.time_s)
        if self._frozen.any():
            fz = self._frozen
            x[0:3, fz] = self._frozen_pos[fz].T
            x[3:6, fz] = 0.0
            x[10:17, fz] = 0.0
            self._accel[fz] = 0.0
        self._events.extend(self.contact.events())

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
        pz, pv, h, r, a = self._deck_now
        pos = np.zeros((self.batch, 3))
        pos[:, 0:2] = self.contact.pad_center_ne_m
        pos[:, 2] = pz
        return DeckTruth(pos, np.array(pv), np.array(h), np.array(r), np.array(a))

    def _draw_noise(self) -> None:
        if self._noise_k != self._k:
            self._noise_planar = self.noise.sample_planar()
            self._noise_vertical = self.noise.sample_vertical()
            self._noise_k = self._k

    def measured_vehicle(self) -> VehicleMeasurement:
        """Planar position and velocity with noise (one draw per time step), the rest exact."""
        self._draw_noise()
        s = self.state
        pos, vel = s[:, 0:3].copy(), s[:, 3:6].copy()
        pos[:, 0:2] += self._noise_planar[:, 0:2]
        vel[:, 0:2] += self._noise_planar[:, 2:4]
        return VehicleMeasurement(pos, vel, s[:, 6:10].copy(), s[:, 10:13].copy())

    def measured_deck(self) -> DeckMeasurement:
        """The pad with the relative-measurement noise on its height and vertical speed (bound E)."""
        self._draw_noise()
        d = self.deck_truth()
        pos, vel = d.pad_pos_ned_m.copy(), d.pad_vel_ned_m_s.copy()
        # n on the relative height h - h_pad and its rate: the pad's z and v_z carry -n
        pos[:, 2] -= self._noise_vertical[:, 0]
        vel[:, 2] -= self._noise_vertical[:, 1]
        return DeckMeasurement(pos, vel)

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
