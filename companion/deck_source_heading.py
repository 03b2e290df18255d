"""The heading before the descent: the held heading turned toward the ship's (issue 13).

Over a ship that makes way the vehicle lands aligned with the deck (the flight deck's markings,
the hangar ahead, the gear's footprint along the ship). Before the descent (CLIMB and TRACK) the
procedure's held heading turns toward the deck's yaw (the Z-Y-X yaw of the deck attitude the
deck source reports: the ship's heading plus its wave yaw) at most at the profile's
``align_heading_rate_deg_s``, the short way round; from the descent on it is frozen (no yaw
manoeuvre near the deck). numpy and :mod:`companion.frames` only (the campaign's batch runs it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion import frames

MAX_STEP_S = 0.1
"""The longest time step one call turns for (a gap in the ticks is not made up at once)."""


def align_heading(yaw_hold_rad: np.ndarray, turning: np.ndarray, pad_q_ned_to_frd: Any, t_s: float,
                  t_prev_s: float | None, rate_deg_s: float) -> tuple[np.ndarray, float]:
    """The held headings (B,) turned toward the deck's yaw where ``turning`` (B,) and the heading
    is held (not NaN), by at most ``rate_deg_s`` times the time since ``t_prev_s`` (capped at
    :data:`MAX_STEP_S`); returns the new headings (wrapped into [-pi, pi)) and ``t_s`` (the next
    call's ``t_prev_s``). A non-finite deck attitude leaves the heading alone."""
    if t_prev_s is None:
        return yaw_hold_rad, t_s
    dt = min(max(t_s - t_prev_s, 0.0), MAX_STEP_S)
    b = yaw_hold_rad.shape[0]
    target = np.asarray(frames.yaw_of(np.asarray(pad_q_ned_to_frd, dtype=float).reshape(b, 4)), dtype=float)
    err = (target - yaw_hold_rad + math.pi) % (2.0 * math.pi) - math.pi
    lim = math.radians(rate_deg_s) * dt
    step = np.minimum(np.maximum(err, -lim), lim)
    ok = np.asarray(turning, dtype=bool) & np.isfinite(step)
    new = np.where(ok, (yaw_hold_rad + np.where(ok, step, 0.0) + math.pi) % (2.0 * math.pi) - math.pi, yaw_hold_rad)
    return new, t_s
