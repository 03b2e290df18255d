"""What defines a simulated world: :class:`WorldConfig` (validated on creation).

The vehicle, the sea and deck model, the wind, the measurement noise, the start, the pad and
its contact law, the autopilot's attitude gains, the backend and the seed of
:class:`sitl_bridge.world.World`. Re-exported by :mod:`sitl_bridge.world`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from companion.errors import ConfigError
from companion.params import VehicleParams, load_vehicle
from sitl_bridge.attitude_control import AttitudeGains
from sitl_bridge.estimator_error import EstimatorErrorParams
from sitl_bridge.gear import ContactParams
from sitl_bridge.noise import PAPER_NOISE_BOUND
from sitl_bridge.sea import SeaState, paper_sea
from sitl_bridge.ship import MAX_SHIP_SPEED_KN, SHIP_PRESETS

__all__ = ["WorldConfig"]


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
        estimator_error: the autopilot's estimator error on what it reports
            (:mod:`sitl_bridge.estimator_error`; a fourth child of the seed), None (default): off,
            the reported state is the truth plus today's white noise.
        ship: the ship preset (:data:`sitl_bridge.ship.SHIP_PRESETS`); ``"paper"`` (default):
            the heave-only deck at speed 0 of the paper, the original code path.
        ship_speed_kn: the ship's speed through the water, 0-15 kn (``paper``: 0).
        ship_course_deg: the ship's heading at t = 0 (compass, deg).
        ship_turn_rate_deg_s: the ship's rate of turn (deg/s, clockwise positive; 0: straight).
        wave_from_deg: where the waves come from (compass, deg; = ``ship_course_deg``: head seas).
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
    estimator_error: EstimatorErrorParams | None = None
    ship: str = "paper"
    ship_speed_kn: float = 0.0
    ship_course_deg: float = 0.0
    ship_turn_rate_deg_s: float = 0.0
    wave_from_deg: float = 0.0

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
        if self.estimator_error is not None and not isinstance(self.estimator_error, EstimatorErrorParams):
            raise bad("estimator_error", "None or a sitl_bridge.estimator_error.EstimatorErrorParams")
        self._check_ship(bad, finite)

    def _check_ship(self, bad: Any, finite: Any) -> None:
        """The ship's fields (one-line errors, as the others)."""
        if not isinstance(self.ship, str) or self.ship not in SHIP_PRESETS:
            raise bad("ship", f"one of {', '.join(SHIP_PRESETS)}")
        speed = finite("ship_speed_kn")
        if not 0.0 <= speed <= MAX_SHIP_SPEED_KN:
            raise bad("ship_speed_kn", f"a speed in 0..{MAX_SHIP_SPEED_KN:g} kn")
        finite("ship_course_deg")
        finite("wave_from_deg")
        if not abs(finite("ship_turn_rate_deg_s")) <= 10.0:
            raise bad("ship_turn_rate_deg_s", "a rate of turn in -10..10 deg/s")
        if self.ship == "paper" and (speed != 0.0 or self.ship_turn_rate_deg_s != 0.0):
            raise bad("ship", "a preset with a hull (frigate, patrol, workboat, barge) to make way: "
                              "'paper' is heave-only at speed 0")
        if self.ship != "paper" and self.deck_mode != "sines":
            raise bad("deck_mode", f"'sines' with the ship preset {self.ship!r} (the stochastic deck "
                                   "is heave-only)")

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
                v = {k: (list(x) if isinstance(x, tuple) else x)
                     for k, x in dataclasses.asdict(cast(Any, v)).items()}
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out
