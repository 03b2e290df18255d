"""What a campaign flies: the options' ranges, one batch's task and its seed, and
:class:`CampaignSpec`, which validates the options and splits every cell (sea state x persona x
controller x gain file) into batches.

Seeds: batch ``j`` of a campaign with seed ``s`` on sea ``n`` flies the world seeded with
``SeedSequence([s, n, j])`` (:attr:`BatchTask.world_seed`); the persona and the controller are not
part of the seed, so PX4 and ArduPilot, the invariant-ellipsoid law and the PID baseline meet the
same seas, winds and noise. A landing is identified by (seed, sea, batch, member) and depends on
the batch size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.control.baseline import CONTROLLERS, tune_pid
from companion.errors import ConfigError
from companion.gainfile import default_gain_file_path, load_gain_file, sea_state_gain_file_path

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
        for gspec in self.gain_files:
            for s in self.seas:
                path = resolve_gain_file(gspec, s)
                load_gain_file(path)  # a bad file fails here, once, with its one-line message
        if self.profile is not None:
            from companion.profile import load_profile

            load_profile(self.profile)  # likewise

    def tasks(self) -> list[BatchTask]:
        """The batches, cell by cell (sea, gain file, persona, controller), after :meth:`validate`."""
        self.validate()
        out: list[BatchTask] = []
        for s in self.seas:
            for gspec in self.gain_files:
                pid = self.pid
                if pid is None and "pid" in self.controllers:
                    g = load_gain_file(resolve_gain_file(gspec, s))
                    pid = tune_pid(float(g.u_max_m_s2)).as_dict()
                cells = [(p, c, h, i) for p in self.personas for c in self.controllers
                         for h in self.hover_thrust_errors for i in self.integral]
                for p, c, h, integ in cells:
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
                                             hover_thrust_error=float(h), integral=integ))
                        first += bsz
                        j += 1
        return out
