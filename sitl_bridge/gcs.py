"""The ground-station link: the autopilot's second MAVLink link, for QGroundControl or MAVProxy.

PX4 SITL runs two MAVLink instances: the onboard link (to the companion, 14540) and the
ground-station link (``mavlink start -u 18570 -r 4000000 -f``, sending to 14550), both with
forwarding on (``-f``, ``MAV_x_FORWARD``). ArduPilot routes between all its channels by
system/component id. :class:`GcsLink` is that second link of the simulated autopilot
(``sitl-bridge --gcs-url udpout:127.0.0.1:14550``, off by default; ``docs/world.md``, "The
ground-station link"):

* the autopilot (its system/component id, its own encoder and sequence numbers on this link)
  sends HEARTBEAT and a few low-rate streams (:data:`GCS_RATES_HZ`) and its STATUSTEXTs;
* messages from the companion's link are forwarded as the firmware routes them (the frame
  unchanged: the companion's ids, sequence and signature), :class:`Router`:

  - PX4 (``src/modules/mavlink/mavlink_main.cpp``, ``Mavlink::forward_message``): every message
    except those targeted at the autopilot itself (target system and component both its own)
    goes to the other instances with forwarding on, if its target was seen there (a broadcast
    always); HEARTBEAT only with ``MAV_HB_FORW_EN`` (modelled off here);
  - ArduPilot (``libraries/GCS_MAVLink/MAVLink_routing.cpp``,
    ``MAVLink_routing::check_and_forward``): routes are learned from the source ids of what
    each channel receives; a message is forwarded to a channel with a matching route (a
    broadcast: to every channel with any route), never back to its own channel; HEARTBEAT goes
    to every channel that is not a known source of its ids (``handle_heartbeat``); RADIO,
    RADIO_STATUS and ADSB_VEHICLE are not forwarded;

* what the ground station sends is routed the same way to the companion's link (so ArduPilot
  forwards the ground station's HEARTBEAT, sysid 255, to the companion; PX4 does not; a
  COMMAND_LONG addressed to the companion, component 191, reaches it on both). A COMMAND_LONG
  addressed to the autopilot itself (arm, mode, MAV_CMD_NAV_TAKEOFF between sorties) is
  handled as on the companion's link and answered here (``gcs_rx_commands``); everything else
  is not acted on (parameter requests are answered on the companion's link only; counted
  ``gcs_rx_not_handled``).

The link's counters are its own (``gcs_*`` in :attr:`sitl_bridge.server.SitlServer.stats`): what
the ground station sends never counts as the companion's rejected input (``rx_bad``).
Timestamps are simulation time, as on the companion's link. The streams are sent at the first
loop turn at or after their instants and do not add instants of their own to the simulation:
their rates divide the autopilot's control rate (100 Hz by default), so the world steps as it
does without the link, and a seeded lockstep run repeats with or without it.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from companion.mav import mavlink2
from sitl_bridge.decode import FrameDecoder
from sitl_bridge.dispatch import Dispatcher
from sitl_bridge.endpoint import EndpointState, ServerConfig
from sitl_bridge.health import Counters
from sitl_bridge.links import Link
from sitl_bridge.personas import AutopilotType, Persona, VehicleView
from sitl_bridge.plant import Plant
from sitl_bridge.stream import link_for_url
from sitl_bridge.systems import MavSystem
from sitl_bridge.telemetry import Telemetry

log = logging.getLogger(__name__)

M = mavlink2

GCS_RATES_HZ = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0, "ATTITUDE": 10.0,
                "GLOBAL_POSITION_INT": 5.0, "LOCAL_POSITION_NED": 1.0}
"""The ground-station link's streams (Hz): low rates in the spirit of PX4's ``normal`` mode,
each a divisor of the default control rate (see the module docstring)."""

GCS_STREAMS = ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "GLOBAL_POSITION_INT",
               "LOCAL_POSITION_NED")
"""The order of the streams due at the same instant."""

ARDUPILOT_NOT_FORWARDED = frozenset({M.MAVLINK_MSG_ID_RADIO, M.MAVLINK_MSG_ID_RADIO_STATUS,
                                     M.MAVLINK_MSG_ID_ADSB_VEHICLE})
"""What ArduPilot's router never forwards (``MAVLink_routing::check_and_forward``)."""

EARTH_RADIUS_M = 6378137.0
UINT32 = 2**32


def targets(msg: Any) -> tuple[int, int]:
    """A message's target system and component (-1: the message has no such field)."""
    ts = getattr(msg, "target_system", None)
    tc = getattr(msg, "target_component", None)
    return (-1 if ts is None else int(ts), -1 if tc is None else int(tc))


class Router:
    """The firmware's forwarding rule between the companion's link and the ground station's.

    ``autopilot`` picks the rule (module docstring); ``sysid``/``compid`` are the autopilot's.
    Channels are named ``"companion"`` and ``"gcs"``; :meth:`learn` records the source ids
    seen on a channel, :meth:`forward_to` answers whether a message received on one channel goes
    out on the other."""

    def __init__(self, autopilot: AutopilotType, sysid: int, compid: int) -> None:
        self.autopilot = autopilot
        self.sysid = sysid
        self.compid = compid
        self.routes: dict[str, set[tuple[int, int]]] = {"companion": set(), "gcs": set()}

    def learn(self, channel: str, msg: Any) -> None:
        src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        if src[0] != 0 and src != (self.sysid, self.compid):
            self.routes[channel].add(src)

    def forward_to(self, in_channel: str, msg: Any) -> bool:
        """True if ``msg`` (received on ``in_channel``, its route learned) goes to the other."""
        out = "gcs" if in_channel == "companion" else "companion"
        src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        if src == (self.sysid, self.compid):
            return False  # our own frame looped back
        mid = int(msg.get_msgId())
        if self.autopilot is AutopilotType.ARDUPILOT:
            return self._ardupilot(out, src, mid, msg)
        return self._px4(out, mid, msg)

    def _px4(self, out: str, mid: int, msg: Any) -> bool:
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return False  # MAV_HB_FORW_EN off
        ts, tc = targets(msg)
        ts, tc = max(ts, 0), max(tc, 0)
        if ts == self.sysid and tc == self.compid:
            return False  # only for us
        if ts == 0:
            return True
        return any(s == ts and (tc == 0 or c == tc) for s, c in self.routes[out])

    def _ardupilot(self, out: str, src: tuple[int, int], mid: int, msg: Any) -> bool:
        if mid in ARDUPILOT_NOT_FORWARDED:
            return False
        routes = self.routes[out]
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return src not in routes  # every channel that is not a known source of these ids
        ts, tc = targets(msg)
        broadcast_system = ts in (0, -1)
        broadcast_component = tc in (0, -1)
        match_system = broadcast_system or ts == self.sysid
        match_component = match_system and (broadcast_component or tc == self.compid)
        if match_system and match_component and not broadcast_system and not broadcast_component:
            return False  # it can only be for us
        for s, c in routes:
            if broadcast_system or (ts == s and (broadcast_component or tc == c or not match_system)):
                return True
        return False


class _GcsEndpoint:
    """The endpoint as the telemetry encoders see it, with the ground-station link's autopilot
    system as ``ap`` (so that :class:`Telemetry` encodes onto this link)."""

    def __init__(self, server: EndpointState, ap: MavSystem) -> None:
        self._server = server
        self._ap = ap

    @property
    def config(self) -> ServerConfig:
        return self._server.config

    @property
    def counters(self) -> Counters:
        return self._server.counters

    @property
    def persona(self) -> Persona:
        return self._server.persona

    @property
    def plant(self) -> Plant:
        return self._server.plant

    @property
    def ap(self) -> MavSystem | None:
        return self._ap

    @property
    def ship(self) -> MavSystem | None:
        return None

    @property
    def home_ned_m(self) -> np.ndarray:
        return self._server.home_ned_m

    @property
    def time_us(self) -> int:
        return self._server.time_us

    @property
    def time_s(self) -> float:
        return self._server.time_s

    def vehicle_view(self) -> VehicleView:
        return self._server.vehicle_view()


class GcsLink:
    """The autopilot's ground-station link (module docstring).

    ``server`` is the endpoint (read only: ids, persona, plant, time), ``link`` the ground
    station's transport (None: the link is off and every method does nothing),
    ``companion_link`` the companion's (what the ground station sends is forwarded there by the
    router's rule). Call :meth:`open`, then every loop turn :meth:`service` (reads the ground
    station, sends the streams due), :meth:`from_companion` for every accepted message of the
    companion's link, :meth:`close`."""

    def __init__(self, server: EndpointState, link: Link | None,
                 companion_link: Link | None) -> None:
        cfg = server.config
        self.server = server
        self.link = link
        self.companion_link = companion_link
        self.router = Router(server.persona.autopilot_type, cfg.sysid, cfg.compid)
        self.counters = Counters()
        self._decoder = FrameDecoder(self.counters, cfg.sysid, cfg.compid)
        self.ap: MavSystem | None = None
        self._telemetry: Telemetry | None = None
        self._logged_peer = False
        self.dispatcher: Dispatcher | None = None
        """Commands the ground station addresses to the autopilot (arm, mode, take-off) are
        handled by it, answered on this link (:meth:`Dispatcher.gcs_command`)."""

    @classmethod
    def create(cls, server: EndpointState, link: Link | None, companion_link: Link,
               dispatcher: Dispatcher) -> GcsLink:
        """The ground-station link of ``server`` on ``link`` (an injected link), else on
        ``config.gcs_url`` (neither: the link is off); the companion's accepted messages are
        routed to it through ``dispatcher.forward``."""
        url = server.config.gcs_url
        if link is None and url is not None:
            link = link_for_url(url, name="gcs")  # UDP, serial or TCP
        gcs = cls(server, link, companion_link)
        gcs.dispatcher = dispatcher
        dispatcher.forward = gcs.from_companion if link is not None else None
        return gcs

    @property
    def enabled(self) -> bool:
        return self.link is not None

    def open(self) -> None:
        """Open the transport (raises LinkError) and build the link's autopilot system."""
        if self.link is None:
            return
        self.link.open()
        cfg = self.server.config
        self.ap = MavSystem(self.link, cfg.sysid, cfg.compid, GCS_RATES_HZ, GCS_STREAMS)
        self._telemetry = Telemetry(_GcsEndpoint(self.server, self.ap))
        log.info("ground-station link on %s (%s routing)", cfg.gcs_url or self.link.name,
                 self.router.autopilot.value)

    def close(self) -> None:
        if self.link is not None:
            self.link.close()

    @property
    def stats(self) -> dict[str, int]:
        if self.link is None:
            return {}
        out = {f"gcs_{k}": v for k, v in sorted(self.counters.values.items())}
        for k, v in self.link.stats.items():
            out[f"gcs_{k}"] = v
        return out

    # -- outgoing --------------------------------------------------------------------------------
    def service(self, now_us: int) -> None:
        """Read what the ground station sent, then send the streams due at ``now_us``."""
        self._read()
        ap, tm = self.ap, self._telemetry
        if ap is None or tm is None:
            return
        due = {st.name for st in ap.due(now_us)}
        for name in GCS_STREAMS:
            if name not in due:
                continue
            if name == "GLOBAL_POSITION_INT":
                self._send_global_position(now_us)
            else:
                tm.send_stream(name, now_us)
            ap.streams[name].advance(now_us)
            self.counters.add(f"tx_{name.lower()}")

    def send_statustext(self, severity: int, text: str) -> None:
        """The autopilot's own STATUSTEXT (the firmware sends it on every link)."""
        if self._telemetry is not None:
            self._telemetry.send_statustext(severity, text)

    def _send_global_position(self, now_us: int) -> None:
        """GLOBAL_POSITION_INT from the local NED state about the configured home (flat earth)."""
        s = self.server
        ap = self.ap
        if ap is None:
            return
        cfg = s.config
        v = s.vehicle_view()
        n, e, d = (float(a) for a in v.pos_ned_m)
        lat = cfg.home_lat_deg + math.degrees(n / EARTH_RADIUS_M)
        lon = cfg.home_lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(cfg.home_lat_deg))))
        alt_m = cfg.home_alt_m - d
        rel_m = float(s.home_ned_m[2]) - d
        vn, ve, vd = (float(a) for a in v.vel_ned_m_s)
        yaw = math.atan2(2.0 * (float(v.q_ned_to_frd[0]) * float(v.q_ned_to_frd[3])
                                + float(v.q_ned_to_frd[1]) * float(v.q_ned_to_frd[2])),
                         1.0 - 2.0 * (float(v.q_ned_to_frd[2]) ** 2 + float(v.q_ned_to_frd[3]) ** 2))
        hdg = int(round(math.degrees(yaw) % 360.0 * 100)) % 36000

        def cm_s(x: float) -> int:
            return int(max(-32768, min(32767, round(x * 100))))

        ap.send(M.MAVLink_global_position_int_message(
            (now_us // 1000) % UINT32, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt_m * 1000)), int(round(rel_m * 1000)), cm_s(vn), cm_s(ve), cm_s(vd), hdg))

    # -- forwarding ------------------------------------------------------------------------------
    def from_companion(self, msg: Any) -> None:
        """A message accepted on the companion's link: learn its route, forward it if the
        firmware would (the frame as received)."""
        if self.link is None:
            return
        r = self.router
        r.learn("companion", msg)
        if r.forward_to("companion", msg):
            buf = msg.get_msgbuf()
            if buf and self.link is not None:
                self.link.send(bytes(buf))
                self.counters.add("fwd_to_gcs")
                self.counters.add(f"fwd_to_gcs_{msg.get_type().lower()}")

    def _read(self) -> None:
        if self.link is None:
            return
        for data in self.link.recv(64):
            self.counters.add("rx_datagrams")
            for msg in self._decoder.decode(data):
                self._from_gcs(msg)

    def _from_gcs(self, msg: Any) -> None:
        r = self.router
        c = self.counters
        r.learn("gcs", msg)
        if not self._logged_peer:
            self._logged_peer = True
            log.info("ground station %d/%d heard on %s", msg.get_srcSystem(),
                     msg.get_srcComponent(), getattr(self.link, "name", "gcs"))
        c.add("rx_messages")
        if msg.get_msgId() == M.MAVLINK_MSG_ID_HEARTBEAT:
            c.add("rx_heartbeats")
        elif (msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_LONG and self.dispatcher is not None
              and self.dispatcher.gcs_command(msg, self.ap)):
            c.add("rx_commands")
        else:
            c.add("rx_not_handled")
        if r.forward_to("gcs", msg):
            buf = msg.get_msgbuf()
            if buf and self.companion_link is not None:
                self.companion_link.send(bytes(buf))
                c.add("fwd_to_companion")
                c.add(f"fwd_to_companion_{msg.get_type().lower()}")


__all__ = ["ARDUPILOT_NOT_FORWARDED", "GCS_RATES_HZ", "GCS_STREAMS", "GcsLink", "Router", "targets"]
