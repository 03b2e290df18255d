"""From the decoupled thrust ``T`` (newtons) to SET_ATTITUDE_TARGET.thrust (0..1), per autopilot.

``T = m (u + g) / c`` with ``c = cos(phi) cos(theta)`` (limited at the tilt limit) is what the
altitude law wants the rotors to produce (:mod:`companion.control.altitude`). The hover throttle
``hover`` is the normalized command that produces ``m g``; for a thrust linear in the command
(see ../shared/docs/flight-stacks.md: *inferred* for PX4) the command for a thrust ``T`` is
``T hover / (m g)``.

* **PX4** passes the normalized thrust straight to the rotors (the hover scaling and the
  ``1 / cos`` division live only in PX4's own position controller), so the companion sends

      thrust = T hover / (m g) = (u + g) hover / (g c)          [hover = MPC_THR_HOVER]

* **ArduPilot** with GUID_OPTIONS bit 3 (8) takes ``thrust`` as a throttle and its angle boost
  (ATC_ANGLE_BOOST) divides by the tilt itself. The companion must not divide a second time:

      thrust = m (u + g) hover / (m g) = T c hover / (m g)      [hover = MOT_THST_HOVER]

  (``T c`` is the vertical thrust the law asked for, so a saturated ``T`` stays saturated.)

The mass cancels in both: ``(u + g) hover / g`` needs no mass model, which is what lets the
same companion fly a vehicle whose mass it does not know, with the hover throttle read from
the autopilot. The result is clipped to ``[0, 1]`` and each clip is flagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.autopilot import AutopilotKind
from companion.constants import GRAVITY_M_S2
from companion.control._num import arr
from companion.errors import ConfigError

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

HOVER_MIN = 0.05
HOVER_MAX = 0.95


def check_hover(hover: float, source: str) -> float:
    """A hover throttle must lie in ``[0.05, 0.95]``; ConfigError naming ``source`` otherwise."""
    h = float(hover)
    if not (HOVER_MIN <= h <= HOVER_MAX):
        raise ConfigError(f"{source}: hover thrust {hover!r} out of range (expected {HOVER_MIN} to {HOVER_MAX}, normalized)")
    return h


@dataclass(frozen=True)
class ThrustMapping:
    """The per-autopilot mapping of :func:`thrust_command`."""

    kind: AutopilotKind
    hover_thrust: float
    """Normalized command that hovers (MPC_THR_HOVER / MOT_THST_HOVER or the fallback)."""
    mass_kg: float
    hover_source: str = "fallback"
    """Where ``hover_thrust`` came from (the parameter name, or ``fallback``)."""

    def command(self, thrust_n: ArrayLike, tilt_cos_used: ArrayLike) -> tuple[Array, BoolArray]:
        return thrust_command(self.kind, thrust_n, tilt_cos_used, self.mass_kg, self.hover_thrust)

    @property
    def hover_command(self) -> float:
        """The thrust field that holds a level hover on this autopilot."""
        return float(self.hover_thrust)


def thrust_command(
    kind: AutopilotKind,
    thrust_n: ArrayLike,
    tilt_cos_used: ArrayLike,
    mass_kg: ArrayLike,
    hover_thrust: ArrayLike,
) -> tuple[Array, BoolArray]:
    """``(thrust field in [0, 1], clipped flag)`` for ``T`` (N) and the ``c`` it was divided by."""
    t = arr(thrust_n)
    scale = arr(hover_thrust) / (arr(mass_kg) * GRAVITY_M_S2)
    if kind is AutopilotKind.PX4:
        raw = t * scale
    elif kind is AutopilotKind.ARDUPILOT:
        raw = t * arr(tilt_cos_used) * scale
    else:  # pragma: no cover - enum exhausted
        raise ValueError(f"unknown autopilot kind {kind!r}")
    out = np.minimum(np.maximum(raw, 0.0), 1.0)
    return out, (raw > 1.0) | (raw < 0.0)
