"""The ship underway: presets, the mean track (speed, course, turn) and what the world builds from them.

A ship preset (:data:`SHIP_PRESETS`) is a hull with its RAO table (:mod:`sitl_bridge.ship_rao`,
computed offline by ``tools/synth_rao.py``) and the landing pad's lever arm from the centre of
motion. ``paper`` is the paper's case: no table, the deck heaves with the wave (unit RAO) and the
ship stands still; it is the default and runs the original heave-only code path unchanged.

Frames. The world's local NED frame (origin at mean sea level, the vehicle's origin). The ship's
mean track: heading ``psi(t) = course + r t`` (turn rate r, clockwise positive), speed U along
the heading, the centre of motion at ``p(t)`` (north, east) with ``p' = U (cos psi, sin psi)``:
straight, ``p = p0 + U t (cos, sin)``; turning, ``p = p0 + (U / r) (sin psi - sin psi0,
cos psi0 - cos psi)``. ``p0`` puts the pad's centre at ``WorldConfig.pad_center_ne_m`` at t = 0.
The wave motions (surge, sway, heave, roll, pitch, yaw) are added about that mean pose
(:mod:`sitl_bridge.ship_motion`); the pad is at a lever arm from the centre of motion
(:mod:`sitl_bridge.ship_pad`).

Waves: ``wave_from_deg`` is where the waves come from (compass, like a wind); they travel toward
``wave_from + 180 deg``. The relative heading of the tables is ``beta = (wave_from + 180) - psi``:
``wave_from == course`` is head seas (beta = 180 deg).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.constants import KNOT_M_S
from companion.errors import ConfigError

__all__ = ["SHIP_PRESETS", "ShipPreset", "ShipTrack", "MAX_SHIP_SPEED_KN", "add_ship_arguments",
           "ship_preset", "ship_world_fields"]

Array = NDArray[np.float64]

MAX_SHIP_SPEED_KN = 15.0
"""The fastest recovery speed the world flies (issue 13: the pad moving at up to 15 kn)."""


@dataclass(frozen=True)
class ShipPreset:
    """A ship: its hull (for the docs), its RAO table and its flight deck.

    Attributes:
        name: the preset's name (``--ship``).
        description: one line for ``--help`` and the docs.
        rao_table: the table's preset name (``sitl_bridge/data/rao_<name>.npz``), None = unit
            heave RAO (the paper).
        length_m, beam_m, draft_m: the hull's size.
        pad_lever_x_m, pad_lever_y_m: the pad's centre from the centre of motion, ship FRD
            (x forward: a flight deck aft is negative; y starboard).
        pad_height_m: the pad's surface above the mean waterline.
    """

    name: str
    description: str
    rao_table: str | None
    length_m: float
    beam_m: float
    draft_m: float
    pad_lever_x_m: float
    pad_lever_y_m: float
    pad_height_m: float


SHIP_PRESETS: dict[str, ShipPreset] = {
    "paper": ShipPreset("paper", "the paper's deck: heave only (unit RAO), speed 0", None,
                        0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
    "frigate": ShipPreset("frigate", "frigate-size ship, 120 m, flight deck aft", "frigate",
                          120.0, 15.0, 4.5, -45.0, 0.0, 5.0),
    "patrol": ShipPreset("patrol", "patrol vessel, 50 m, helideck aft", "patrol",
                         50.0, 8.0, 2.5, -17.0, 0.0, 3.0),
    "workboat": ShipPreset("workboat", "small workboat, 15 m, pad on the aft deck", "workboat",
                           15.0, 5.0, 1.0, -4.5, 0.0, 1.5),
    "barge": ShipPreset("barge", "box barge 20 x 8 x 2 m, pad amidships (the closed-form case)",
                        "barge", 20.0, 8.0, 2.0, 0.0, 0.0, 1.0),
}
"""The ship presets (``docs/world.md``: hulls, lever arms, where the tables come from)."""


def ship_preset(name: str) -> ShipPreset:
    """The preset called ``name`` (one-line :class:`ConfigError` naming the choices)."""
    try:
        return SHIP_PRESETS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"ship preset {name!r}: expected one of {', '.join(SHIP_PRESETS)}") from None


@dataclass(frozen=True)
class ShipTrack:
    """The ship's mean track in local NED (module docstring): speed, initial heading, turn rate,
    and the centre of motion's (north, east) at t = 0."""

    speed_m_s: float
    course_rad: float
    turn_rate_rad_s: float
    start_ne_m: tuple[float, float]

    @classmethod
    def make(cls, speed_kn: float, course_deg: float, turn_rate_deg_s: float,
             pad_center_ne_m: tuple[float, float], preset: ShipPreset) -> ShipTrack:
        """The track whose pad is at ``pad_center_ne_m`` at t = 0 (the lever arm rotated by the
        course)."""
        psi = math.radians(course_deg)
        c, s = math.cos(psi), math.sin(psi)
        lx, ly = preset.pad_lever_x_m, preset.pad_lever_y_m
        n0 = float(pad_center_ne_m[0]) - (c * lx - s * ly)
        e0 = float(pad_center_ne_m[1]) - (s * lx + c * ly)
        return cls(speed_kn * KNOT_M_S, psi, math.radians(turn_rate_deg_s), (n0, e0))

    def mean(self, t_s: Array) -> tuple[Array, Array, Array, Array]:
        """(position (K, 2), velocity (K, 2), acceleration (K, 2), heading (K,)) at times (K,)."""
        t = np.asarray(t_s, dtype=float)
        u, r, psi0 = self.speed_m_s, self.turn_rate_rad_s, self.course_rad
        psi = psi0 + r * t
        c, s = np.cos(psi), np.sin(psi)
        vel = np.stack([u * c, u * s], axis=-1)
        if r == 0.0:
            pos = np.stack([self.start_ne_m[0] + u * t * math.cos(psi0),
                            self.start_ne_m[1] + u * t * math.sin(psi0)], axis=-1)
            acc = np.zeros_like(vel)
        else:
            rad = u / r
            pos = np.stack([self.start_ne_m[0] + rad * (s - math.sin(psi0)),
                            self.start_ne_m[1] + rad * (math.cos(psi0) - c)], axis=-1)
            acc = np.stack([-u * r * s, u * r * c], axis=-1)
        return pos, vel, acc, psi

    @property
    def straight(self) -> bool:
        """The heading never changes (the RAO is looked up once)."""
        return self.turn_rate_rad_s == 0.0


def add_ship_arguments(group: Any, number: Callable[[str], float]) -> None:
    """The ``sitl-bridge`` options of the ship (``number``: the CLI's finite-float parser)."""
    group.add_argument("--ship", default="paper", choices=tuple(SHIP_PRESETS),
                       help="the ship: 'paper' (heave only, speed 0: the paper's deck) or a hull whose "
                            "six motions come from its RAO table (docs/world.md)")
    group.add_argument("--ship-speed-kn", type=number, default=0.0,
                       help=f"the ship's speed, 0-{MAX_SHIP_SPEED_KN:g} kn")
    group.add_argument("--ship-course-deg", type=number, default=0.0,
                       help="the ship's heading at t = 0 (compass, deg)")
    group.add_argument("--ship-turn-rate-deg-s", type=number, default=0.0,
                       help="the ship's rate of turn (deg/s, clockwise positive; 0: straight)")
    group.add_argument("--wave-from-deg", type=number, default=None,
                       help="where the waves come from (compass, deg; default: --ship-course-deg, "
                            "head seas)")


def ship_world_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The ``WorldConfig`` fields of the ship options (the waves from ahead by default)."""
    course = float(getattr(args, "ship_course_deg", 0.0))
    wave_from = getattr(args, "wave_from_deg", None)
    return {"ship": getattr(args, "ship", "paper"), "ship_speed_kn": getattr(args, "ship_speed_kn", 0.0),
            "ship_course_deg": course, "ship_turn_rate_deg_s": getattr(args, "ship_turn_rate_deg_s", 0.0),
            "wave_from_deg": course if wave_from is None else wave_from}
