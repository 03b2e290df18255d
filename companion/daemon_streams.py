"""The autopilot's streams the companion never reads, turned off on its link (an option).

An autopilot streams more on the companion's link than the companion reads: PX4's onboard mode
sends ATTITUDE at 100 Hz, HIGHRES_IMU and GLOBAL_POSITION_INT at 50 Hz, its ODOMETRY, TIMESYNC,
ATTITUDE_TARGET, SYS_STATUS; the simulator's persona sends most of them (ArduPilot streams only
what it is asked for). The companion counts each as ignored
(``rx_ignored`` ``unhandled``) without decoding it (:mod:`companion.link.fastpath`), but every
datagram still wakes the process: in a real-time landing over UDP that was some 350 datagrams
and 250 wake-ups a second, about a quarter of the process's CPU
(``tools/bench_companion.py`` prints the landing with and without this option).

With the profile's ``quiet_unused_streams: true``, :class:`QuietStreams` asks the autopilot
once, after the set-up (the one-shot daemon: and the first setpoint; the service: its set-up
on connecting), to stop those streams on this link (wired for both by
:func:`companion.link_open.attach_profile_hooks`): MAV_CMD_SET_MESSAGE_INTERVAL with interval -1 for
each id of :data:`UNUSED_STREAM_IDS` (the interval is the link's own, not saved:
../shared/docs/flight-stacks.md). A refusal (a stream the autopilot does not send) is logged by
the transaction and changes nothing else. Off by default (the paper's case): the streams may be wanted downstream, e.g. by a ground
station behind a router on the same link. It is meant for real-time links: against the
simulator a seeded landing with it differs from the paper's case (seed 3: touchdown at 78.889 s
instead of 78.843 s; the simulator's world is stepped differently when it sends fewer streams);
the same in every run, the request going out at a frame.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

from companion.mav import mavlink2  # type: ignore[attr-defined, unused-ignore]

if TYPE_CHECKING:
    from companion.link import CommandTransaction, CompanionLink

log = logging.getLogger("companion.daemon")

UNUSED_STREAM_NAMES = ("ATTITUDE", "HIGHRES_IMU", "GLOBAL_POSITION_INT", "ODOMETRY", "TIMESYNC", "DISTANCE_SENSOR",
                       "ATTITUDE_TARGET", "SYS_STATUS")
"""PX4's onboard-link streams (../shared/docs/flight-stacks.md) the companion does not read, turned
off: none is read from the autopilot
(:data:`companion.link.receive.AUTOPILOT_READ_IDS`; the ship's ODOMETRY and GLOBAL_POSITION_INT
come from the ship's own system, which is not asked)."""
UNUSED_STREAM_IDS = tuple(int(getattr(mavlink2, "MAVLINK_MSG_ID_" + n)) for n in UNUSED_STREAM_NAMES)


class QuietStreams:
    """Once ``ready()`` is true, MAV_CMD_SET_MESSAGE_INTERVAL -1 for each id of
    :data:`UNUSED_STREAM_IDS` to the autopilot (the link queues them, one at a time).

    ``at_frames`` (a frame-driven daemon, ``time_source: telemetry``): ``ready`` is checked at
    every frame, before its setpoint (:meth:`companion.link.CompanionLink.defer`, renewed at
    each frame until the requests are out), so that a lockstep simulation gets them at the same
    frame in every run; otherwise at each loop iteration, as a link service hook (``__call__``).
    """

    def __init__(self, link: CompanionLink, ready: Callable[[], bool], at_frames: bool = False):
        self.link = link
        self.ready = ready
        self.at_frames = at_frames
        self.requests: list[CommandTransaction] = []
        if at_frames:
            link.defer(self._at_frame)

    def _request(self) -> None:
        self.requests = [self.link.set_message_interval(mid, 0.0) for mid in UNUSED_STREAM_IDS]
        log.info("asked the autopilot to stop the streams the companion does not read: %s",
                 ", ".join(UNUSED_STREAM_NAMES))

    def _at_frame(self) -> None:
        if self.requests:
            return
        if self.ready():
            self._request()
        else:
            self.link.defer(self._at_frame)  # the next frame's turn

    def __call__(self, now: float) -> None:
        if not self.at_frames and not self.requests and self.ready():
            self._request()


__all__ = ["UNUSED_STREAM_IDS", "UNUSED_STREAM_NAMES", "QuietStreams"]
