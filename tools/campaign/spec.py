"""What a campaign flies: the options' ranges, one batch's task and its seed, and
:class:`CampaignSpec`, which validates the options and splits every cell (sea state x persona x
controller x gain file, and with a ship underway x preset x speed x relative wave heading) into
batches.

Seeds: batch ``j`` of a campaign with seed ``s`` on sea ``n`` flies the world seeded with
``SeedSequence([s, n, j])`` (:attr:`BatchTask.world_seed`); the persona and the controller are not
part of the seed, so PX4 and ArduPilot, the invariant-ellipsoid law and the PID baseline meet the
same seas, winds and noise. A landing is identified by (seed, sea, batch, member) and depends on
the batch size. The ship (preset, speed, wave heading) is not part of the seed either: every
ship cell of a sea state meets the same wave components (common random numbers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.control.baseline import CONTROLLERS, tune_pid
from companion.errors import ConfigError
from companion.gainfile import default_gain_file_path, load_gain_file, sea_state_gain_file_path
from tools.campaign.ship import wave_heading_deg

PROG = "campaign"
MAX_WORKERS = 2
PERSONAS = ("px4", "ardupilot")
SEA_CHOICES = ("paper", "3", "4", "5", "6", "7")
INTEGRAL_CHOICES = ("on", "off")
ESTIMATOR_ERROR_CHOICES = ("off", "px4", "ardupilot", "persona")


class CampaignError(ConfigError):
    """A campaign option is out of range: the message names it and the valid values."""


@dataclass(frozen=True)
class BatchTask:
    """One batch of landings (picklable: it travels to the workers)."""

    seed: int
    sea: str
    """``paper`` (the fully developed 30 kt sea) or a WMO code ``3``..``7``."""
    persona: str
    controller: str
    gain_file: str
    batch: int
    batch_index: int = 0
    first_landing: int = 0
    horizon_s: float = 130.0
    full_horizon: bool = False
    """Simulate the whole horizon even when every landing has ended (the benchmark)."""
    deck: str = "sines"
    wind_kt: float | None = None
    pid: dict[str, float] | None = None
    keep_series: bool = False
    estimator_error: str = "off"
    """The autopilot's estimator error: ``off``, ``px4``, ``ardupilot`` or ``persona`` (the
    batch's persona's own defaults, :mod:`sitl_bridge.estimator_error`)."""
    profile: str | None = None
    """A landing profile file (None: the paper's); e.g. ``relative_estimator: true``."""
    hover_thrust_error: float = 0.0
    """The persona's hover parameter (MPC_THR_HOVER / MOT_THST_HOVER) is the true hover thrust
    times ``1 + hover_thrust_error`` (what the companion reads; the world flies the true one)."""
    integral: str = "on"
    """``on``: the gain file's law; ``off``: a schema-2 file flown without its integrator (the
    same ``K_1``, ``K_2``: the paper's law), for the side-by-side comparison on the same seeds."""
    ship: str = "paper"
    """The ship preset (:data:`sitl_bridge.ship.SHIP_PRESETS`); ``paper``: the heave-only deck at rest."""
    ship_speed_kn: float = 0.0
    wave_heading: str = "head"
    """Where the waves come from relative to the ship's course (:data:`tools.campaign.ship.WAVE_HEADINGS`)."""
    ship_course_deg: float = 0.0
    ship_turn_rate_deg_s: float = 0.0

    @property
    def wave_from_deg(self) -> float:
        """The world's ``wave_from_deg``: the course plus the relative wave heading."""
        return (float(self.ship_course_deg) + wave_heading_deg(self.wave_heading)) % 360.0

    def ship_fields(self) -> dict[str, Any]:
        """The ship's :class:`sitl_bridge.world.WorldConfig` fields (none for ``paper``: the paper's
        path), the vehicles' start moving with the ship's mean velocity (hovering over it)."""
        if self.ship == "paper":
            return {}
        from companion.constants import KNOT_M_S

        u = float(self.ship_speed_kn) * KNOT_M_S
        c = math.radians(float(self.ship_course_deg))
        return {"ship": self.ship, "ship_speed_kn": float(self.ship_speed_kn),
                "ship_course_deg": float(self.ship_course_deg),
                "ship_turn_rate_deg_s": float(self.ship_turn_rate_deg_s), "wave_from_deg": self.wave_from_deg,
                # the vehicles hover with the ship (the batch starts them under the companion's control)
                "initial_vel_ned_m_s": (u * math.cos(c), u * math.sin(c), 0.0)}

    @property
    def world_seed(self) -> int:
        sea_key = 0 if self.sea == "paper" else int(self.sea)
        return int(np.random.SeedSequence([int(self.seed), sea_key, int(self.batch_index)]).generate_state(1)[0])


def resolve_gain_file(spec: str, sea: str) -> Path:
    """``paper`` -> gains/paper_ss6.yaml, ``matched`` -> gains/files/ssN.yaml of the sea, else a path."""
    if spec == "paper":
        return default_gain_file_path()
    if spec == "matched":
        return default_gain_file_path() if sea == "paper" else sea_state_gain_file_path(int(sea))
    if spec == "integral":  # the integral-action design of the sea state (paper: sea state 6's)
        base = sea_state_gain_file_path(6 if sea == "paper" else int(sea))
        return base.with_name(base.stem + "_integral.yaml")
    return Path(spec)


@dataclass
class CampaignSpec:
    """What a campaign flies (validated by :meth:`tasks`)."""

    n: int = 100
    """Landings per (sea state, persona, controller, gain file) cell."""
    seed: int = 0
    seas: Sequence[str] = ("paper",)
    personas: Sequence[str] = ("px4",)
    controllers: Sequence[str] = ("ie",)
    gain_files: Sequence[str] = ("paper",)
    batch: int = 125
    horizon_s: float = 130.0
    full_horizon: bool = False
    deck: str = "sines"
    wind_kt: float | None = None
    pid: dict[str, float] | None = None
    estimator_error: str = "off"
    hover_thrust_errors: Sequence[float] = (0.0,)
    profile: str | None = None
    integral: Sequence[str] = ("on",)
    ships: Sequence[str] = ("paper",)
    ship_speeds_kn: Sequence[float] = (0.0,)
    wave_headings: Sequence[str] = ("head",)
    ship_course_deg: float = 0.0
    ship_turn_rate_deg_s: float = 0.0

    def validate(self) -> None:
        """Every option in range and every gain file loadable, else :class:`CampaignError` (or the
        gain file's own error, with its one-line message)."""
        if self.n < 1:
            raise CampaignError(f"--n {self.n}: expected at least 1 landing")
        if self.batch < 1:
            raise CampaignError(f"--batch {self.batch}: expected at least 1")
        if not 10.0 <= self.horizon_s <= 3600.0:
            raise CampaignError(f"--horizon {self.horizon_s}: expected 10..3600 s")
        if self.seed < 0:
            raise CampaignError(f"--seed {self.seed}: expected an integer >= 0")
        for s in self.seas:
            if s not in SEA_CHOICES:
                raise CampaignError(f"sea state {s!r}: expected one of {', '.join(SEA_CHOICES)}")
        for p in self.personas:
            if p not in PERSONAS:
                raise CampaignError(f"persona {p!r}: expected one of {', '.join(PERSONAS)}")
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise CampaignError(f"controller {c!r}: expected one of {', '.join(CONTROLLERS)}")
        if self.deck not in ("sines", "stochastic"):
            raise CampaignError(f"--deck {self.deck!r}: expected sines or stochastic")
        if self.estimator_error not in ESTIMATOR_ERROR_CHOICES:
            raise CampaignError(f"--estimator-error {self.estimator_error!r}: expected one of "
                                f"{', '.join(ESTIMATOR_ERROR_CHOICES)}")
        for h in self.hover_thrust_errors:
            if not -0.6 <= float(h) <= 0.6:
                raise CampaignError(f"--hover-thrust-error {h!r}: expected fractions in -0.6..0.6")
        for i in self.integral:
            if i not in INTEGRAL_CHOICES:
                raise CampaignError(f"--integral {i!r}: expected on or off")
        self._validate_ship()
        for gspec in self.gain_files:
            for s in self.seas:
                path = resolve_gain_file(gspec, s)
                load_gain_file(path)  # a bad file fails here, once, with its one-line message
        if self.profile is not None:
            from companion.profile import load_profile

            load_profile(self.profile)  # likewise

    def _validate_ship(self) -> None:
        from sitl_bridge.ship import MAX_SHIP_SPEED_KN, SHIP_PRESETS

        for sh in self.ships:
            if sh not in SHIP_PRESETS:
                raise CampaignError(f"--ships {sh!r}: expected presets of {', '.join(SHIP_PRESETS)}")
        for v in self.ship_speeds_kn:
            if not (isinstance(v, (int, float)) and 0.0 <= float(v) <= MAX_SHIP_SPEED_KN):
                raise CampaignError(f"--ship-speeds-kn {v!r}: expected speeds in 0..{MAX_SHIP_SPEED_KN:g} kn")
        for h in self.wave_headings:
            try:
                wave_heading_deg(h)
            except ValueError as exc:
                raise CampaignError(f"--wave-headings: {exc}") from None
        if not (math.isfinite(float(self.ship_course_deg)) and -360.0 <= float(self.ship_course_deg) <= 360.0):
            raise CampaignError(f"--ship-course-deg {self.ship_course_deg!r}: expected a heading in -360..360 deg")
        if not abs(float(self.ship_turn_rate_deg_s)) <= 10.0:
            raise CampaignError(f"--ship-turn-rate-deg-s {self.ship_turn_rate_deg_s!r}: expected -10..10 deg/s")
        underway = (any(float(v) != 0.0 for v in self.ship_speeds_kn) or float(self.ship_turn_rate_deg_s) != 0.0
                    or any(wave_heading_deg(h) != 0.0 for h in self.wave_headings))
        if "paper" in self.ships and underway:
            raise CampaignError("--ships paper: the paper's deck is heave-only at rest (speed 0, turn 0, head "
                                "seas only); expected hull presets (frigate, patrol, workboat, barge) with "
                                "--ship-speeds-kn, --wave-headings or --ship-turn-rate-deg-s")
        if any(sh != "paper" for sh in self.ships) and self.deck != "sines":
            raise CampaignError(f"--deck {self.deck}: expected sines with a ship preset (the stochastic deck "
                                "is heave-only)")

    def ship_cells(self) -> list[tuple[str, float, str]]:
        """(preset, speed kn, wave heading) of every ship cell (``paper``: one, at rest)."""
        out: list[tuple[str, float, str]] = []
        for sh in self.ships:
            if sh == "paper":
                out.append(("paper", 0.0, "head"))
                continue
            out.extend((sh, float(v), str(h)) for v in self.ship_speeds_kn for h in self.wave_headings)
        return out

    def tasks(self) -> list[BatchTask]:
        """The batches, cell by cell (sea, gain file, ship, speed, wave heading, persona, controller),
        after :meth:`validate`."""
        self.validate()
        out: list[BatchTask] = []
        for s in self.seas:
            for gspec in self.gain_files:
                pid = self.pid
                if pid is None and "pid" in self.controllers:
                    g = load_gain_file(resolve_gain_file(gspec, s))
                    pid = tune_pid(float(g.u_max_m_s2)).as_dict()
                cells = [(sc, p, c, h, i) for sc in self.ship_cells() for p in self.personas
                         for c in self.controllers for h in self.hover_thrust_errors for i in self.integral]
                for (ship, speed, heading), p, c, h, integ in cells:
                    first = 0
                    j = 0
                    while first < self.n:
                        bsz = min(self.batch, self.n - first)
                        out.append(BatchTask(seed=self.seed, sea=s, persona=p, controller=c, gain_file=gspec,
                                             batch=bsz, batch_index=j, first_landing=first,
                                             horizon_s=self.horizon_s, full_horizon=self.full_horizon,
                                             deck=self.deck, wind_kt=self.wind_kt,
                                             pid=pid if c == "pid" else None,
                                             estimator_error=self.estimator_error, profile=self.profile,
                                             hover_thrust_error=float(h), integral=integ, ship=ship,
                                             ship_speed_kn=speed, wave_heading=heading,
                                             ship_course_deg=float(self.ship_course_deg) if ship != "paper" else 0.0,
                                             ship_turn_rate_deg_s=float(self.ship_turn_rate_deg_s)
                                             if ship != "paper" else 0.0))
                        first += bsz
                        j += 1
        return out
