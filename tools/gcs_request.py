"""A minimal ground station for the landing service: take off, request a landing, cancel it.

``python -m tools.gcs_request --listen udpin:127.0.0.1:14550 land`` binds where the autopilot's
ground-station link sends (``sitl-bridge --gcs-url udpout:127.0.0.1:14550``, a real autopilot's
telemetry radio through MAVProxy ``--out``), sends its HEARTBEAT (system 255, component 190,
MAV_TYPE_GCS) once a second to the peer it hears, and sends one command:

* ``land`` / ``cancel`` / ``query``: COMMAND_LONG MAV_CMD_USER_1 to the companion (the vehicle's
  system, component 191), param1 1 / 0 / 2 (``docs/mavlink.md``, "The landing service"); prints
  the COMMAND_ACK (result and reason code) and the companion's STATUSTEXT answer;
* ``takeoff``: the autopilot's hold mode, arm, MAV_CMD_NAV_TAKEOFF to ``--height`` m (param7), then
  waits until the vehicle is in the air near that height (a sortie's start under the autopilot).

Exit status: 0 the command was ACCEPTED (takeoff: and the height reached), 1 refused or no
answer within ``--timeout``, 2 bad option. :class:`GroundStation` is the library the service's
soak (``tools/soak_service.py``) and its tests use.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2
MAV_CMD_USER_1 = 31010
COMPANION_COMPONENT = 191
ACTIONS = {"cancel": 0, "land": 1, "query": 2}
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED"}
HOLD_MODE = {"px4": (1, 4, 3), "ardupilot": (1, 5, 0)}
"""DO_SET_MODE (base mode, custom main, custom sub) of each stack's hold: PX4 AUTO.LOITER,
ArduCopter LOITER."""
PX4_OFFBOARD_MAIN = 6
ARDU_GUIDED_NOGPS = 20


@dataclass
class Seen:
    """What the station has received."""

    heartbeats: dict[tuple[int, int], Any] = field(default_factory=dict)
    modes: list[tuple[float, int, bool]] = field(default_factory=list)
    """The autopilot's (wall time, custom_mode, armed) at each change."""
    texts: list[tuple[float, tuple[int, int], str]] = field(default_factory=list)
    acks: list[Any] = field(default_factory=list)
    landed_state: int | None = None
    z_m: float | None = None
    positions: int = 0
    """LOCAL_POSITION_NED received from the autopilot (1 Hz of simulated time on sitl-bridge's
    ground-station link: a clock that runs with the simulation, whatever the machine's speed)."""
    setpoints_forwarded: int = 0


class GroundStation:
    """A pymavlink ground station on one UDP socket bound to 127.0.0.1 (module docstring)."""

    def __init__(self, port: int, sysid: int = 1, clock: Callable[[], float] = time.monotonic) -> None:
        self.port = int(port)
        self.sysid = int(sysid)
        self.clock = clock
        self.seen = Seen()
        self.autopilot_type: str | None = None
        self._sock: socket.socket | None = None
        self._peer: tuple[str, int] | None = None
        self._next_hb = 0.0
        self._parser = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parser.robust_parsing = True
        self._enc = M.MAVLink(None, srcSystem=255, srcComponent=190)

    def open(self) -> GroundStation:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", self.port))
        self._sock.settimeout(0.02)
        return self

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- receive -------------------------------------------------------------------------------
    def spin(self, duration_s: float = 0.0) -> None:
        """Receive (and send the HEARTBEAT when due) for ``duration_s`` (at least one read)."""
        end = self.clock() + duration_s
        while True:
            self._once()
            if self.clock() >= end:
                return

    def _once(self) -> None:
        assert self._sock is not None
        now = self.clock()
        if self._peer is not None and now >= self._next_hb:
            self._send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3))
            self._next_hb = now + 1.0
        try:
            data, addr = self._sock.recvfrom(65535)
        except (TimeoutError, InterruptedError, BlockingIOError):
            return
        self._peer = addr
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a bad datagram is skipped
            return
        for m in msgs:
            self._on(m, now)

    def _on(self, m: Any, now: float) -> None:
        t = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        s = self.seen
        if t == "HEARTBEAT":
            s.heartbeats[src] = m
            if src == (self.sysid, 1):
                if self.autopilot_type is None:
                    self.autopilot_type = "px4" if m.autopilot == M.MAV_AUTOPILOT_PX4 else "ardupilot"
                armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                if not s.modes or s.modes[-1][1:] != (int(m.custom_mode), armed):
                    s.modes.append((now, int(m.custom_mode), armed))
        elif t == "STATUSTEXT":
            raw = m.text
            text = (raw if isinstance(raw, str) else bytes(raw).decode("utf-8", "replace")).rstrip("\x00")
            s.texts.append((now, src, text))
            del s.texts[:-2000]
        elif t == "COMMAND_ACK" and m.target_system in (0, 255):
            s.acks.append(m)
        elif t == "EXTENDED_SYS_STATE" and src == (self.sysid, 1):
            s.landed_state = int(m.landed_state)
        elif t == "LOCAL_POSITION_NED" and src == (self.sysid, 1):
            s.z_m = float(m.z)
            s.positions += 1
        elif t == "SET_ATTITUDE_TARGET":
            s.setpoints_forwarded += 1

    def _send(self, msg: Any) -> None:
        if self._sock is not None and self._peer is not None:
            self._sock.sendto(msg.pack(self._enc), self._peer)

    # -- commands --------------------------------------------------------------------------------
    def wait_peer(self, timeout_s: float) -> bool:
        """Until the autopilot's HEARTBEAT has been heard (and so its address)."""
        end = self.clock() + timeout_s
        while self.clock() < end:
            self.spin(0.05)
            if (self.sysid, 1) in self.seen.heartbeats:
                return True
        return False

    def command(self, component: int, command: int, params: Sequence[float], timeout_s: float = 5.0,
                retry_s: float = 1.0) -> Any | None:
        """COMMAND_LONG to (vehicle, ``component``), resent every ``retry_s`` with the
        confirmation counted up; the COMMAND_ACK, or None after ``timeout_s``."""
        p = list(params) + [0.0] * (7 - len(params))
        end = self.clock() + timeout_s
        confirmation = 0
        n0 = len(self.seen.acks)
        while self.clock() < end:
            self._send(M.MAVLink_command_long_message(self.sysid, component, command, confirmation, *p))
            confirmation = min(confirmation + 1, 255)
            t_next = self.clock() + retry_s
            while self.clock() < min(t_next, end):
                self.spin(0.02)
                for a in self.seen.acks[n0:]:
                    if int(a.command) == command and a.get_srcComponent() == component:
                        return a
        return None

    def request(self, action: str, timeout_s: float = 5.0) -> Any | None:
        """The landing service's request (``land``, ``cancel``, ``query``): its COMMAND_ACK."""
        return self.command(COMPANION_COMPONENT, MAV_CMD_USER_1, [float(ACTIONS[action])], timeout_s)

    def takeoff(self, height_m: float, timeout_s: float = 60.0) -> str:
        """Hold mode, arm, MAV_CMD_NAV_TAKEOFF; wait until in the air within 1 m of ``height_m``
        above the take-off point. Returns "" or what failed."""
        if not self.wait_peer(min(timeout_s, 10.0)):
            return "no autopilot HEARTBEAT"
        kind = self.autopilot_type or "px4"
        steps = ((M.MAV_CMD_DO_SET_MODE, list(map(float, HOLD_MODE[kind])), "hold mode"),
                 (M.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], "arm"))
        for cmd, params, what in steps:
            a = self.command(1, cmd, params, timeout_s=10.0)
            if a is None or int(a.result) != 0:
                return f"{what}: {RESULT_NAMES.get(int(a.result), a.result) if a else 'no answer'}"
        z0 = self.seen.z_m
        a = self.command(1, M.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, math.nan, math.nan, float(height_m)], 10.0)
        if a is None or int(a.result) != 0:
            return f"takeoff: {RESULT_NAMES.get(int(a.result), a.result) if a else 'no answer'}"
        end = self.clock() + timeout_s
        while self.clock() < end:
            self.spin(0.05)
            z = self.seen.z_m
            if (z0 is not None and z is not None and abs((z0 - z) - height_m) < 1.0
                    and self.seen.landed_state == M.MAV_LANDED_STATE_IN_AIR):
                return ""
        return f"takeoff: not at {height_m:g} m within {timeout_s:g} s (z {self.seen.z_m})"

    def autopilot_mode_is_hold(self, custom_mode: int) -> bool:
        """The autopilot's hold (PX4 AUTO.LOITER, ArduCopter LOITER) in a HEARTBEAT custom_mode."""
        if self.autopilot_type == "ardupilot":
            return custom_mode == HOLD_MODE["ardupilot"][1]
        _b, main, sub = HOLD_MODE["px4"]
        return custom_mode == (main << 16) | (sub << 24)

    def autopilot_mode_is_companions(self, custom_mode: int) -> bool:
        """The companion's mode (PX4 OFFBOARD, ArduCopter GUIDED_NOGPS) in a HEARTBEAT custom_mode."""
        if self.autopilot_type == "ardupilot":
            return custom_mode == ARDU_GUIDED_NOGPS
        return (custom_mode >> 16) & 0xFF == PX4_OFFBOARD_MAIN


def _port_of(url: str) -> int:
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udpin" or host not in ("127.0.0.1", "localhost") or not port.isdigit():
        raise ValueError(f"--listen {url!r}: expected udpin:127.0.0.1:PORT")
    return int(port)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="gcs_request", description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=("land", "cancel", "query", "takeoff"))
    p.add_argument("--listen", default="udpin:127.0.0.1:14550", help="where the autopilot's GCS link sends")
    p.add_argument("--sysid", type=int, default=1, help="the vehicle's system id")
    p.add_argument("--height", type=float, default=9.0, help="takeoff: height above the take-off point (m)")
    p.add_argument("--timeout", type=float, default=60.0, help="wall seconds at most")
    args = p.parse_args(argv)
    try:
        port = _port_of(args.listen)
    except ValueError as exc:
        print(f"gcs_request: error: {exc}", file=sys.stderr)
        return 2
    gs = GroundStation(port, args.sysid).open()
    try:
        if not gs.wait_peer(min(args.timeout, 10.0)):
            print("gcs_request: no autopilot HEARTBEAT", file=sys.stderr)
            return 1
        if args.action == "takeoff":
            why = gs.takeoff(args.height, args.timeout)
            print(f"takeoff: {why or 'at height'}")
            return 1 if why else 0
        ack = gs.request(args.action, min(args.timeout, 10.0))
        gs.spin(0.3)  # the STATUSTEXT that says why
        if ack is None:
            print(f"{args.action}: no COMMAND_ACK from the companion", file=sys.stderr)
            return 1
        texts = [t for _w, src, t in gs.seen.texts if src[1] == COMPANION_COMPONENT and t.startswith("request")]
        print(f"{args.action}: {RESULT_NAMES.get(int(ack.result), ack.result)} (reason {ack.result_param2})"
              + (f": {texts[-1]}" if texts else ""))
        return 0 if int(ack.result) == 0 else 1
    finally:
        gs.close()


if __name__ == "__main__":
    sys.exit(main())
