"""Home on the pad: the autopilot's own Return goes to the ship, not to where the ship was.

A ship making way carries the pad away from where the vehicle was armed (its home). While the
companion flies, :class:`HomeOnPad` moves the autopilot's home onto the pad every
``home_on_pad_period_s`` of the telemetry clock with MAV_CMD_DO_SET_HOME (179; param1 0: the
given location, param4 the ship's heading in degrees, param5-7 the pad's WGS-84 latitude,
longitude and altitude AMSL, from the deck sample and the autopilot's GPS_GLOBAL_ORIGIN through
:func:`companion.frames.geodetic_from_ned`). PX4 (``src/modules/commander/Commander.cpp``,
``HomePosition::setManually`` in ``src/modules/commander/HomePosition.cpp``) takes it when its
local position is global and COM_HOME_EN is 1, computes the home's local x, y, z in its own frame
(the local origin does not move) and marks the home manual (not reset at arming); ArduPilot takes
it too (``GCS_MAVLINK::handle_command_do_set_home`` in ``libraries/GCS_MAVLink/GCS_Common.cpp``,
once its EKF origin is set). The rule and its limits (the home stands still between two updates
and after the companion stops: docs/safety.md, "The ship underway").

It runs as a link service hook (:attr:`companion.link.CompanionLink.service_hooks`, called at
every loop pass), one fire-and-forget command at a time (a newer one supersedes an unanswered
one); a refusal (UNSUPPORTED, DENIED) stops it for the run, with one warning.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from companion import frames

if TYPE_CHECKING:
    from companion.link import CompanionLink
    from companion.link.transactions import CommandTransaction

log = logging.getLogger("companion.home")

MAV_CMD_DO_SET_HOME = 179
MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 2, 3
MAX_DECK_AGE_S = 0.5
"""A deck sample older than this (telemetry clock) is not sent as home."""


class HomeOnPad:
    """Keeps the autopilot's home on the pad while ``flying()`` (the companion commands)."""

    def __init__(self, link: CompanionLink, period_s: float, flying: Callable[[], bool]) -> None:
        self.link = link
        self.period_s = float(period_s)
        self.flying = flying
        self.sent = 0
        self.accepted = 0
        self.stopped = ""
        """Non-empty: the autopilot refused the command (the reason); no more are sent."""
        self._next_tel_s: float | None = None

    def home_now(self) -> tuple[float, float, float, float] | None:
        """(latitude deg, longitude deg, altitude m AMSL, heading deg) of the pad now, None without a
        fresh deck sample or the autopilot's GPS_GLOBAL_ORIGIN."""
        link = self.link
        deck, origin = link.deck, link.deck_source.beacon.origin
        if deck is None or origin is None or link.deck_age_s() > MAX_DECK_AGE_S:
            return None
        lat, lon, alt = frames.geodetic_from_ned(np.asarray(deck.pos_ned_m, dtype=float), origin.lat_deg,
                                                 origin.lon_deg, origin.alt_m)
        yaw = float(frames.euler_from_quat(np.asarray(deck.q_ned_to_frd, dtype=float))[2])
        out = (float(lat), float(lon), float(alt), math.degrees(yaw) % 360.0)
        return out if math.isfinite(sum(out)) else None

    def __call__(self, now: float) -> None:
        if self.period_s <= 0.0 or self.stopped or not self.flying():
            return
        t = self.link.telemetry_s
        if self._next_tel_s is not None and t < self._next_tel_s:
            return
        home = self.home_now()
        if home is None:
            return
        lat, lon, alt, hdg = home
        self.link.command(MAV_CMD_DO_SET_HOME, (0.0, 0.0, 0.0, hdg, lat, lon, alt), "home on the pad", attempts=1,
                          replace=True, on_done=self._done)
        self.sent += 1
        self._next_tel_s = t + self.period_s

    def _done(self, tx: CommandTransaction) -> None:
        if tx.ok:
            self.accepted += 1
            return
        if getattr(tx, "result", None) not in (MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED):
            return  # a lost, late, superseded or temporarily rejected one: the next one goes out anyway
        self.stopped = err = str(getattr(tx, "error", "refused"))
        log.warning("the autopilot refused MAV_CMD_DO_SET_HOME (%s): its home stays where it was set; "
                    "its own Return does not go to the ship", err)
