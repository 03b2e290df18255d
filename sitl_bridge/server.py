"""The simulator's MAVLink endpoint: the autopilot and the ship as MAVLink systems over UDP.

What the companion sees (``docs/mavlink.md`` is the contract):

* the **autopilot**, system ``sysid`` (1) component 1: HEARTBEAT (MAV_TYPE_QUADROTOR, the
  persona's autopilot id, truthful base_mode / custom_mode / system_status), the telemetry
  streams (PX4: its onboard-link defaults; ArduPilot: nothing but HEARTBEAT and STATUSTEXT until
  asked), COMMAND_ACK for every COMMAND_LONG / COMMAND_INT addressed to it, the parameter
  protocol, TIMESYNC, AUTOPILOT_VERSION and HOME_POSITION on request;
* the **ship**, its own system ``ship_sysid`` (2) component 1: HEARTBEAT as
  MAV_TYPE_SURFACE_BOAT / MAV_AUTOPILOT_INVALID and the landing pad as ODOMETRY at 50 Hz, on
  the autopilot's link or on its own (``ship_url``).

Layers, each replaceable:

* :class:`Link` moves datagrams (:class:`UdpLink`; the fault injector of issue 8 wraps a Link:
  it may hold datagrams back and report when through :meth:`Link.next_event_wall_s`);
* :class:`MavSystem` is one MAVLink system's encoder and stream table on a link (MAVLink 2
  signing plugs in here: :meth:`MavSystem.setup_signing`);
* :class:`Plant` is the world and the autopilot's own controllers as the server needs them
  (:class:`WorldPlant` adapts :class:`sitl_bridge.world.World`);
* :class:`SitlServer` is the endpoint: it decodes and dispatches, drives the persona, schedules
  telemetry in simulation time and runs the loop under a :class:`sitl_bridge.clock.SimClock`.

Nothing a peer sends stops the loop: garbage, truncated frames, unknown ids, MAVLink 1 frames,
NaN setpoints and messages for other systems are dropped and counted in :attr:`SitlServer.stats`
(logged once per kind as they first occur and in a summary at the end).

Scheduling (simulation time, integer microseconds): message ``m`` with interval ``I_m`` is due
at the multiples ``k I_m`` and sent at the first physics step at or after it; messages due at
the same step go out in a fixed order that ends with deck ODOMETRY, ATTITUDE_QUATERNION and
LOCAL_POSITION_NED (the lockstep frame). The autopilot's controllers run every
``1 / autopilot_rate_hz`` and whenever a setpoint or command has arrived.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from companion.errors import ConfigError, LinkError
from companion.frames import euler_from_quat, ned_to_frd
from companion.mav import mavlink2
from companion.params import VehicleParams
from sitl_bridge.clock import ClockConfig, SimClock
from sitl_bridge.personas import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    AttitudeSetpoint,
    AutopilotType,
    Demand,
    DemandKind,
    Persona,
    SetpointVerdict,
    VehicleView,
    make_persona,
)

log = logging.getLogger(__name__)

M = mavlink2
UINT32 = 2**32

# ==============================================================================================
# Link layer


class Link:
    """A datagram link. Subclasses implement the transport; wrappers may add faults.

    ``recv`` never blocks and returns whole datagrams; ``fileno`` is what the server waits on
    (None: nothing to wait on, poll only); ``next_event_wall_s`` is the wall time at which a
    wrapper will have something to deliver or to send without new input (None: nothing held);
    ``service`` lets a wrapper release what is due.
    """

    name: str = "link"

    def open(self) -> None:
        """Acquire the transport (bind a socket). Idempotent."""

    def fileno(self) -> int | None:  # pragma: no cover - interface
        return None

    def send(self, data: bytes) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def recv(self, max_datagrams: int = 256) -> list[bytes]:  # pragma: no cover - interface
        raise NotImplementedError

    def next_event_wall_s(self) -> float | None:
        return None

    def service(self, now_wall_s: float) -> None:
        """Called by the server every loop iteration and after each wait."""

    def close(self) -> None:
        """Release the transport."""

    @property
    def stats(self) -> dict[str, int]:
        return {}


@dataclass(frozen=True)
class UdpUrl:
    """A parsed ``udpout:HOST:PORT`` (send to a fixed peer) or ``udpin:HOST:PORT`` (bind, send to
    the peers heard from; ``udp:`` is the same) connection string."""

    kind: str
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> UdpUrl:
        text = str(url).strip()
        kind, _, rest = text.partition(":")
        kind = kind.lower()
        host, _, port_text = rest.rpartition(":")
        if kind not in ("udpout", "udpin", "udp") or not host or not port_text.isdigit():
            raise ConfigError(f"link URL {url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
        port = int(port_text)
        if kind == "udp":
            kind = "udpin"
        if not (0 <= port <= 65535) or (kind == "udpout" and port == 0):
            raise ConfigError(f"link URL {url!r}: port {port} out of range "
                              "(expected 1..65535, or 0 for udpin: an ephemeral port)")
        return cls(kind, host, port)


class UdpLink(Link):
    """MAVLink over UDP, one datagram per MAVLink frame (what pymavlink and PX4 do).

    ``udpout``: binds an ephemeral port on 127.0.0.1 (on all interfaces only if the target is
    not a loopback address) and sends to the target; replies come back to that port.
    ``udpin``: binds HOST:PORT (port 0: ephemeral, see :attr:`local_address`) and sends to every
    peer it has heard from (at most ``max_peers``, the most recent kept).
    """

    def __init__(self, url: str, name: str = "udp", max_peers: int = 8) -> None:
        self.url = UdpUrl.parse(url)
        self.name = name
        self.max_peers = max_peers
        self._sock: socket.socket | None = None
        self._peers: OrderedDict[tuple[str, int], None] = OrderedDict()
        self._target: tuple[str, int] | None = None
        self._stats = {"tx_datagrams": 0, "tx_errors": 0, "tx_no_peer": 0,
                       "rx_datagrams": 0, "rx_errors": 0}

    def open(self) -> None:
        if self._sock is not None:
            return
        u = self.url
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            if u.kind == "udpout":
                target_ip = socket.gethostbyname(u.host)
                self._target = (target_ip, u.port)
                bind_ip = "127.0.0.1" if target_ip.startswith("127.") else "0.0.0.0"
                sock.bind((bind_ip, 0))
            else:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind((socket.gethostbyname(u.host), u.port))
            sock.setblocking(False)
        except OSError as exc:
            raise LinkError(f"cannot open {u.kind}:{u.host}:{u.port}: {exc.strerror or exc}") from None
        self._sock = sock

    @property
    def local_address(self) -> tuple[str, int]:
        if self._sock is None:
            raise LinkError(f"link {self.name} is not open")
        return self._sock.getsockname()

    @property
    def peers(self) -> list[tuple[str, int]]:
        return [self._target] if self._target else list(self._peers)

    def fileno(self) -> int | None:
        return self._sock.fileno() if self._sock is not None else None

    def send(self, data: bytes) -> None:
        if self._sock is None:
            return
        dests = [self._target] if self._target else list(self._peers)
        if not dests:
            self._stats["tx_no_peer"] += 1
            return
        for dest in dests:
            try:
                self._sock.sendto(data, dest)
                self._stats["tx_datagrams"] += 1
            except OSError:
                self._stats["tx_errors"] += 1

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        out: list[bytes] = []
        if self._sock is None:
            return out
        for _ in range(max_datagrams):
            try:
                data, addr = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._stats["rx_errors"] += 1
                break
            self._stats["rx_datagrams"] += 1
            if self._target is None:
                self._peers[addr] = None
                self._peers.move_to_end(addr)
                while len(self._peers) > self.max_peers:
                    self._peers.popitem(last=False)
            out.append(data)
        return out

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def stats(self) -> dict[str, int]:
        return dict(self._stats)


class _LinkWriter:
    """The file-like object pymavlink's MAVLink encoder writes frames to."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, data: bytes) -> None:
        self.link.send(bytes(data))


# ==============================================================================================
# Streams and systems

MSG = {
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "TIMESYNC": M.MAVLINK_MSG_ID_TIMESYNC,
    "ATTITUDE_TARGET": M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "ODOMETRY": M.MAVLINK_MSG_ID_ODOMETRY,
    "ATTITUDE_QUATERNION": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "AUTOPILOT_VERSION": M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION,
}

STREAM_ORDER = ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "TIMESYNC", "ATTITUDE_TARGET",
                "ATTITUDE", "ODOMETRY", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
"""Autopilot streams in the order they are sent when due at the same step (LPN last)."""

PX4_DEFAULT_RATES_HZ = {"HEARTBEAT": 1.0, "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0,
                        "LOCAL_POSITION_NED": 30.0, "ODOMETRY": 30.0, "TIMESYNC": 10.0,
                        "ATTITUDE_TARGET": 10.0, "EXTENDED_SYS_STATE": 5.0, "SYS_STATUS": 5.0}
"""PX4's onboard-link defaults (flight-stacks.md) for the streams the simulator has."""

ARDUPILOT_DEFAULT_RATES_HZ = {"HEARTBEAT": 1.0}
"""ArduPilot streams nothing but HEARTBEAT (and STATUSTEXT) until asked."""

ARDUPILOT_DATA_STREAMS = {1: (), 2: ("SYS_STATUS", "EXTENDED_SYS_STATE"),
                          6: ("LOCAL_POSITION_NED",), 10: ("ATTITUDE",)}
"""REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) that ArduPilot answers, for the legacy path."""

SPIN_S = 0.0003
"""In a paced wait the last 0.3 ms before a telemetry instant are spun, not slept."""

MIN_INTERVAL_US = 1000
"""The fastest stream: one message per millisecond (PX4 clamps rates to the link, too)."""


@dataclass
class Stream:
    """A periodic message: its interval (µs; None = off), its default and next due time."""

    name: str
    default_interval_us: int | None
    interval_us: int | None = None
    next_due_us: int = 0

    def set_interval(self, interval_us: int | None, now_us: int) -> None:
        self.interval_us = interval_us
        if interval_us is not None:
            # keep the phase on the multiples of the interval so that equal rates coincide
            self.next_due_us = (now_us // interval_us + 1) * interval_us if now_us > 0 else 0


def _interval_us(rate_hz: float) -> int:
    return max(MIN_INTERVAL_US, int(round(1e6 / rate_hz)))


class MavSystem:
    """One MAVLink system/component on a link: its encoder (sequence numbers, signing) and its
    stream table."""

    def __init__(self, link: Link, sysid: int, compid: int, streams: dict[str, float],
                 streamable: Iterable[str]) -> None:
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self.mav = M.MAVLink(_LinkWriter(link), srcSystem=sysid, srcComponent=compid)
        self.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.streams: dict[str, Stream] = {}
        for name in streamable:
            rate = streams.get(name)
            iv = _interval_us(rate) if rate else None
            self.streams[name] = Stream(name, iv, iv, 0)

    def setup_signing(self, secret_key: bytes, link_id: int = 0,
                      initial_timestamp: int | None = None) -> None:
        """Sign every frame this system sends (MAVLink 2 signing, off by default)."""
        s = self.mav.signing
        s.secret_key = bytes(secret_key)
        s.sign_outgoing = True
        s.link_id = link_id
        s.timestamp = initial_timestamp or int((time.time() - 1420070400) * 100000)

    def send(self, msg: Any) -> None:
        self.mav.send(msg)

    def due(self, now_us: int) -> list[Stream]:
        return [s for s in self.streams.values()
                if s.interval_us is not None and s.next_due_us <= now_us]

    def next_due_us(self) -> int | None:
        dues = [s.next_due_us for s in self.streams.values() if s.interval_us is not None]
        return min(dues) if dues else None


# ==============================================================================================
# The plant: what the server needs from the world and the autopilot's own controllers


@dataclass(frozen=True)
class DeckSample:
    """The landing pad as the ship's deck reference unit reports it (local NED of the vehicle).

    ``quality`` 0-100 (0: invalid); ``pos_var_m2`` / ``vel_var_m2_s2`` NaN when unknown.
    """

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    q_ned_to_frd: np.ndarray
    omega_frd_rad_s: np.ndarray
    quality: int = 100
    pos_var_m2: float = math.nan
    vel_var_m2_s2: float = math.nan


class Plant(Protocol):
    """The world with the autopilot's controllers, for one vehicle (see :class:`WorldPlant`)."""

    physics_dt_s: float

    @property
    def time_s(self) -> float: ...

    def vehicle_view(self) -> VehicleView:
        """The autopilot's estimate of its vehicle (with its last thrust command)."""

    def deck_sample(self) -> DeckSample:
        """The deck reference unit's measurement of the pad."""

    def apply(self, demand: Demand, armed: bool) -> None:
        """Turn the persona's demand into the inner setpoint held until the next call."""

    def step(self, n_steps: int) -> None:
        """Advance the physics ``n_steps`` steps under the held inner setpoint."""

    def attitude_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(q_sp, body-rate feed-forward, thrust / T_max) the attitude controller tracks."""


class WorldPlant:
    """:class:`sitl_bridge.world.World` (batch 1) with the autopilot's outer loops, as a :class:`Plant`.

    The persona's :class:`Demand` becomes the world's :class:`InnerSetpoint`:

    * DISARMED / IDLE: level at the held heading, thrust 0 (rotors stopped / at idle);
    * ATTITUDE_THRUST: the attitude, feed-forward and ``thrust_n`` as given, ``angle_boost`` as
      the persona says (the world divides by the tilt cosine itself);
    * HOLD, LAND, ATTITUDE_CLIMB: :class:`sitl_bridge.flight_control.OuterLoops`
      (``hold_setpoint``, ``land_setpoint``, ``climb_rate_setpoint``) re-evaluated at
      ``outer_rate_hz`` (default 50 Hz, the rate of PX4's position controller) and whenever the
      demand changes, with ``dt`` the time since the last evaluation.

    The autopilot's estimate (:meth:`vehicle_view`) is ``World.measured_vehicle()``; the deck
    sample is ``World.measured_deck()`` (a heave-only deck:
    identity attitude, zero rates, covariance unknown, quality 100).
    """

    def __init__(self, world: Any, outer_rate_hz: float = 50.0, outer_loops: Any = None) -> None:
        from sitl_bridge.flight_control import OuterLoops

        if not (math.isfinite(outer_rate_hz) and 1.0 <= outer_rate_hz <= 1000.0):
            raise ConfigError(f"outer-loop rate {outer_rate_hz!r}: expected a number in 1..1000 (Hz)")
        if getattr(world, "batch", 1) != 1:
            raise ConfigError(f"world batch {world.batch}: expected 1 (one vehicle per server)")
        self.world = world
        self.vehicle: VehicleParams = world.vehicle
        self.physics_dt_s = float(world.dt_s)
        self.outer = outer_loops or OuterLoops(self.vehicle, 1)
        self._outer_steps = max(1, int(round(1.0 / (outer_rate_hz * self.physics_dt_s))))
        self._sp = world.setpoint
        self._demand: Demand | None = None
        self._outer_k: int | None = None
        self._armed: bool | None = None
        self._identity = np.array([1.0, 0.0, 0.0, 0.0])

    @property
    def time_s(self) -> float:
        return float(self.world.time_s)

    @property
    def setpoint(self) -> Any:
        return self._sp

    def vehicle_view(self) -> VehicleView:
        m = self.world.measured_vehicle()
        return VehicleView(m.pos_ned_m[0], m.vel_ned_m_s[0], m.q_ned_to_frd[0],
                           m.omega_frd_rad_s[0],
                           float(self._sp.thrust_n[0]) / self.vehicle.max_thrust_n)

    def deck_sample(self) -> DeckSample:
        d = self.world.measured_deck()
        return DeckSample(d.pad_pos_ned_m[0], d.pad_vel_ned_m_s[0], self._identity, np.zeros(3))

    def apply(self, demand: Demand, armed: bool) -> None:
        from sitl_bridge.flight_control import InnerSetpoint

        w = self.world
        if armed != self._armed:
            w.set_armed(np.array([armed]))
            if not armed:
                self.outer.reset()
            self._armed = armed
        k = int(w.steps)
        kind = demand.kind
        needs_outer = kind in (DemandKind.HOLD, DemandKind.LAND, DemandKind.ATTITUDE_CLIMB)
        if demand == self._demand and (not needs_outer or (
                self._outer_k is not None and k - self._outer_k < self._outer_steps)):
            return
        self._demand = demand
        if kind in (DemandKind.DISARMED, DemandKind.IDLE):
            self._sp = InnerSetpoint.make(1, demand.q_sp_ned_to_frd, thrust_n=0.0)
            return
        if kind is DemandKind.ATTITUDE_THRUST:
            self._sp = InnerSetpoint.make(1, demand.q_sp_ned_to_frd, demand.body_rate_ff_frd_rad_s,
                                          max(0.0, demand.thrust_n), demand.angle_boost)
            return
        last = self._outer_k
        dt_steps = self._outer_steps if last is None else min(max(k - last, 1), 2 * self._outer_steps)
        dt = dt_steps * self.physics_dt_s
        self._outer_k = k
        m = w.measured_vehicle()
        pos, vel = m.pos_ned_m, m.vel_ned_m_s
        if kind is DemandKind.HOLD:
            self._sp = self.outer.hold_setpoint(pos, vel, demand.hold_pos_ned_m, demand.yaw_rad, dt)
        elif kind is DemandKind.LAND:
            self._sp = self.outer.land_setpoint(pos, vel, demand.hold_pos_ned_m, demand.yaw_rad, dt,
                                                demand.descent_speed_m_s)
        else:
            sp = self.outer.climb_rate_setpoint(demand.q_sp_ned_to_frd, demand.climb_rate_m_s, vel,
                                                dt, demand.body_rate_ff_frd_rad_s)
            sp.angle_boost[:] = demand.angle_boost
            self._sp = sp

    def step(self, n_steps: int) -> None:
        self.world.step(self._sp, int(n_steps))

    def attitude_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        sp = self._sp
        return sp.q_sp_ned_to_frd[0], sp.body_rate_ff_frd_rad_s[0], \
            float(sp.thrust_n[0]) / self.vehicle.max_thrust_n


# ==============================================================================================
# The endpoint


@dataclass(frozen=True)
class ServerConfig:
    """Endpoint settings (ids, URLs, rates, the geodetic home for HOME_POSITION)."""

    autopilot: AutopilotType = AutopilotType.PX4
    url: str = "udpout:127.0.0.1:14540"
    ship_url: str | None = None
    sysid: int = 1
    compid: int = 1
    ship_sysid: int = 2
    ship_compid: int = 1
    ship_odometry_rate_hz: float = 50.0
    autopilot_rate_hz: float = 100.0
    start_airborne: bool = True
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    stats_log_period_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("sysid", "ship_sysid"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 1 <= v <= 255:
                raise ConfigError(f"{name.replace('_', '-')} {v!r}: expected an integer in 1..255")
        if self.sysid == self.ship_sysid:
            raise ConfigError(f"ship-sysid {self.ship_sysid}: expected a system id other than "
                              f"the vehicle's ({self.sysid})")
        for name in ("compid", "ship_compid"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 1 <= v <= 255:
                raise ConfigError(f"{name} {v!r}: expected an integer in 1..255")
        if not (math.isfinite(self.ship_odometry_rate_hz) and 0 < self.ship_odometry_rate_hz <= 1000):
            raise ConfigError(f"ship odometry rate {self.ship_odometry_rate_hz!r}: expected a "
                              "number in (0, 1000] (Hz)")
        if not (math.isfinite(self.autopilot_rate_hz) and 1 <= self.autopilot_rate_hz <= 1000):
            raise ConfigError(f"autopilot rate {self.autopilot_rate_hz!r}: expected a number in "
                              "1..1000 (Hz)")
        UdpUrl.parse(self.url)
        if self.ship_url is not None:
            UdpUrl.parse(self.ship_url)


def _q_tuple(q: Any) -> tuple[float, float, float, float]:
    a = np.asarray(q, dtype=float).reshape(-1)
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


@dataclass
class _Counters:
    values: dict[str, int] = field(default_factory=dict)
    seen: set[str] = field(default_factory=set)

    def add(self, key: str, n: int = 1, warn: bool = False) -> None:
        self.values[key] = self.values.get(key, 0) + n
        if warn and key not in self.seen:
            self.seen.add(key)
            log.warning("rejected input: %s (counted; further ones are not logged)", key)


WARN_COUNTERS_PREFIX = ("rx_bad", "rx_unknown", "rx_mavlink1", "rx_truncated", "rx_handler",
                        "rx_foreign", "setpoint_rejected", "param_unknown", "cmd_unsupported")


class SitlServer:
    """The MAVLink endpoint of the simulator (see the module docstring).

    ``plant`` is the world with the autopilot's controllers, ``persona`` the firmware; ``links``
    may be injected (``{"autopilot": Link, "ship": Link}``; the ship entry may be the same
    object), otherwise they are built from the URLs by :meth:`open`. ``recorder`` (optional)
    gets ``sample(time_s, server)`` every control period and ``close()`` at the end.
    No I/O happens before :meth:`open` (or :meth:`run`).
    """

    def __init__(self, config: ServerConfig, plant: Plant, vehicle: VehicleParams,
                 persona: Persona | None = None, clock: SimClock | None = None,
                 links: dict[str, Link] | None = None, recorder: Any = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.plant = plant
        self.vehicle = vehicle
        self.persona = persona or make_persona(config.autopilot, vehicle, config.sysid, config.compid)
        self.clock = clock or SimClock(ClockConfig(), wall=wall)
        self.recorder = recorder
        self._wall = wall
        self._links_given = links
        self.links: dict[str, Link] = {}
        self.ap: MavSystem | None = None
        self.ship: MavSystem | None = None
        self._parsers: dict[int, Any] = {}
        self._counters = _Counters()
        self._step_us = int(round(plant.physics_dt_s * 1e6))
        if self._step_us <= 0 or abs(self._step_us - plant.physics_dt_s * 1e6) > 1e-6:
            raise ConfigError(f"physics step {plant.physics_dt_s!r} s: expected a whole number "
                              "of microseconds")
        self._steps = int(round(plant.time_s / plant.physics_dt_s))
        self._ctrl_us = max(self._step_us,
                            int(round(1e6 / config.autopilot_rate_hz / self._step_us)) * self._step_us)
        self._next_ctrl_us = self._steps * self._step_us
        self._dirty = True
        self._armed_applied: bool | None = None
        self._home_ned_m = np.zeros(3)
        self._stop = threading.Event()
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._opened = False
        self._started = False
        self._last_stats_log_wall = 0.0
        self._view_cache: VehicleView | None = None
        self._signing_key: bytes | None = None
        self._allow_unsigned: Callable[[Any, int], bool] | None = None

    def _view(self) -> VehicleView:
        """The plant's vehicle view, read once per state (invalidated by step and apply)."""
        v = self._view_cache
        if v is None:
            v = self._view_cache = self.plant.vehicle_view()
        return v

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def time_us(self) -> int:
        return self._steps * self._step_us

    @property
    def time_s(self) -> float:
        return self.time_us * 1e-6

    def open(self) -> None:
        """Open the links and build the MAVLink systems. Raises LinkError on a bad socket."""
        if self._opened:
            return
        cfg = self.config
        if self._links_given is not None:
            self.links = dict(self._links_given)
            self.links.setdefault("ship", self.links["autopilot"])
        else:
            ap_link = UdpLink(cfg.url, name="autopilot")
            self.links = {"autopilot": ap_link,
                          "ship": UdpLink(cfg.ship_url, name="ship") if cfg.ship_url else ap_link}
        try:
            for link in self._unique_links():
                link.open()
        except Exception:
            for link in self._unique_links():
                link.close()
            raise
        is_px4 = self.persona.autopilot_type is AutopilotType.PX4
        defaults = PX4_DEFAULT_RATES_HZ if is_px4 else ARDUPILOT_DEFAULT_RATES_HZ
        self.ap = MavSystem(self.links["autopilot"], cfg.sysid, cfg.compid, defaults, STREAM_ORDER)
        self.ship = MavSystem(self.links["ship"], cfg.ship_sysid, cfg.ship_compid,
                              {"HEARTBEAT": 1.0, "ODOMETRY": cfg.ship_odometry_rate_hz},
                              ("HEARTBEAT", "ODOMETRY"))
        for link in self._unique_links():
            p = M.MAVLink(None, srcSystem=cfg.sysid, srcComponent=cfg.compid)
            p.robust_parsing = True
            self._parsers[id(link)] = p
        self.clock_frames_check()
        if self._signing_key is not None:
            self._apply_signing()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._opened = True
        log.info("sitl-bridge %s: autopilot %d/%d on %s, ship %d/%d on %s",
                 self.persona.autopilot_type.value, cfg.sysid, cfg.compid, cfg.url,
                 cfg.ship_sysid, cfg.ship_compid, cfg.ship_url or cfg.url)

    def setup_signing(self, secret_key: bytes,
                      allow_unsigned: Callable[[Any, int], bool] | None = None) -> None:
        """MAVLink 2 signing (off by default): sign every frame the autopilot and the ship send
        and accept only validly signed frames, or unsigned ones ``allow_unsigned(mav, msg_id)``
        accepts (pymavlink's ``allow_unsigned_callback``). Rejected frames are counted as
        ``rx_bad_signature``. Call before :meth:`open` or after it."""
        key = bytes(secret_key)
        if len(key) != 32:
            raise ConfigError(f"signing key of {len(key)} bytes: expected 32 bytes")
        self._signing_key = key
        self._allow_unsigned = allow_unsigned
        if self._opened:
            self._apply_signing()

    def _apply_signing(self) -> None:
        key = self._signing_key
        assert key is not None
        for sysm in (self.ap, self.ship):
            if sysm is not None:
                sysm.setup_signing(key)
        for parser in self._parsers.values():
            parser.signing.secret_key = key
            parser.signing.allow_unsigned_callback = self._allow_unsigned

    def _unique_links(self) -> list[Link]:
        out: list[Link] = []
        for link in self.links.values():
            if all(link is not o for o in out):
                out.append(link)
        return out

    def close(self) -> None:
        """Close the links and the recorder; log the counters."""
        if self.recorder is not None:
            try:
                self.recorder.close()
            except Exception:  # noqa: BLE001 - closing must not mask the run's outcome
                log.exception("closing the record failed")
            self.recorder = None
        for link in self._unique_links():
            link.close()
        for s in (self._wake_r, self._wake_w):
            if s is not None:
                s.close()
        self._wake_r = self._wake_w = None
        if self._opened:
            log.info("sitl-bridge stopped at t=%.3f s: %s", self.time_s, self.stats)
        self._opened = False

    def request_stop(self) -> None:
        """Ask :meth:`run` to return (thread- and signal-handler-safe)."""
        self._stop.set()
        w = self._wake_w
        if w is not None:
            try:
                w.send(b"x")
            except OSError:
                pass

    @property
    def stats(self) -> dict[str, int]:
        """Every counter: rx/tx, rejections by kind, setpoint verdicts, commands, clock, links."""
        out = dict(sorted(self._counters.values.items()))
        for k, v in self.clock.stats.items():
            out[k] = v
        for name, link in self.links.items():
            if name == "ship" and link is self.links.get("autopilot"):
                continue
            for k, v in link.stats.items():
                out[f"{name}_{k}"] = v
        for k, v in self.persona.events.items():
            out[f"persona_{k}"] = v
        return out

    # -- the loop ------------------------------------------------------------------------------
    def start(self) -> None:
        """Initial persona state and clock anchor (called by :meth:`run`)."""
        if self._started:
            return
        self.open()
        view = self._view()
        self.persona.start(self.config.start_airborne, view, self.time_s)
        self._home_ned_m = np.array(view.pos_ned_m, dtype=float)
        self.clock.start(self.time_s)
        self._last_stats_log_wall = self._wall()
        self._started = True

    def run(self, max_iterations: int | None = None) -> dict[str, int]:
        """Run until :meth:`request_stop`, the clock's duration, or ``max_iterations``.

        Per iteration at simulation time t: send the telemetry due at t; in lockstep, after a
        LOCAL_POSITION_NED, wait for its setpoint; read the inputs; run the autopilot if due;
        step the physics to the next event; wait for the wall clock to reach it (reading inputs
        meanwhile). Returns :attr:`stats`.
        """
        self.start()
        it = 0
        try:
            while not self._stop.is_set():
                if self.clock.finished(self.time_s):
                    break
                self._iteration()
                it += 1
                if max_iterations is not None and it >= max_iterations:
                    break
        finally:
            if self.recorder is not None and self.clock.finished(self.time_s):
                self.recorder.sample(self.time_s, self)  # the state at the end of the duration
            self._log_stats(force=True)
        return self.stats

    def _iteration(self) -> None:
        now_us = self.time_us
        frame = self._send_due(now_us)
        if frame is not None:
            self.clock.begin_frame(frame)
            if self.clock.waiting:
                self._wait(self.clock.frame_deadline(), lockstep=True)
                if self.clock.waiting and not self._stop.is_set():
                    self.clock.on_timeout(self.time_s)
        self._poll_inputs()
        if self._dirty or now_us >= self._next_ctrl_us:
            self._control(now_us)
        next_us = self._next_event_us(now_us)
        n = max(1, (next_us - now_us + self._step_us - 1) // self._step_us)
        self.plant.step(n)
        self._view_cache = None
        self._steps += n
        deadline = self.clock.wall_deadline(self.time_s)
        if deadline is not None:
            self._wait(deadline, lockstep=False)
        self._log_stats()

    def _next_event_us(self, now_us: int) -> int:
        cands = [self._next_ctrl_us]
        for sysm in (self.ap, self.ship):
            if sysm is not None:
                d = sysm.next_due_us()
                if d is not None:
                    cands.append(d)
        dur = self.clock.config.duration_s
        if dur is not None:
            cands.append(int(round(dur * 1e6)))
        nxt = min(c for c in cands)
        return max(nxt, now_us + self._step_us)

    def _control(self, now_us: int) -> None:
        view = self._view()
        demand = self.persona.update(now_us * 1e-6, view)
        self.plant.apply(demand, self.persona.armed)
        self._view_cache = None
        if self.persona.armed != self._armed_applied:
            self._armed_applied = self.persona.armed
            if self.persona.armed:
                self._home_ned_m = np.array(view.pos_ned_m, dtype=float)
        for severity, text in self.persona.pop_status_texts():
            self._send_statustext(severity, text)
        if self.recorder is not None:
            self.recorder.sample(now_us * 1e-6, self)
        self._dirty = False
        while self._next_ctrl_us <= now_us:
            self._next_ctrl_us += self._ctrl_us

    def _wait(self, deadline_wall_s: float, lockstep: bool) -> None:
        """Read inputs until ``deadline_wall_s`` (or, in lockstep, until released)."""
        links = self._unique_links()
        maybe = [lk.fileno() for lk in links]
        pollable = all(f is not None for f in maybe)  # a link without a socket is polled at 1 kHz
        fds: list[int] = [f for f in maybe if f is not None]
        if self._wake_r is not None:
            fds.append(self._wake_r.fileno())
        while not self._stop.is_set():
            self._poll_inputs()
            if lockstep and not self.clock.waiting:
                return
            now = self._wall()
            for link in links:
                link.service(now)
            limit = deadline_wall_s
            for link in links:
                ev = link.next_event_wall_s()
                if ev is not None:
                    limit = min(limit, ev)
            timeout = limit - now
            if timeout <= 0:
                if limit >= deadline_wall_s:
                    return
                continue
            if not pollable:
                timeout = min(timeout, 0.001)
            if not lockstep and limit >= deadline_wall_s:
                # wake SPIN_S early and spin to the deadline: the timer slack of select()
                # (~0.1 ms) would otherwise land on every telemetry instant
                if timeout <= SPIN_S:
                    continue
                timeout -= SPIN_S
            try:
                ready, _, _ = select.select(fds, [], [], timeout)
            except (OSError, ValueError):
                time.sleep(min(timeout, 0.001))
                ready = []
            if ready:
                self._drain_wake()

    def _drain_wake(self) -> None:
        if self._wake_r is None:
            return
        try:
            while self._wake_r.recv(64):
                pass
        except (BlockingIOError, OSError):
            pass

    def _log_stats(self, force: bool = False) -> None:
        now = self._wall()
        if not force and now - self._last_stats_log_wall < self.config.stats_log_period_s:
            return
        self._last_stats_log_wall = now
        bad = {k: v for k, v in self._counters.values.items() if k.startswith(WARN_COUNTERS_PREFIX)}
        log.info("t=%.1f s mode=%s armed=%s rx=%d tx=%d rejected=%s", self.time_s,
                 self.persona.mode_name, self.persona.armed,
                 self._counters.values.get("rx_messages", 0),
                 self.ap.mav.total_packets_sent if self.ap else 0, bad or "none")

    # -- inputs --------------------------------------------------------------------------------
    def _poll_inputs(self) -> None:
        for name, link in self.links.items():
            if name == "ship" and link is self.links.get("autopilot"):
                continue
            for data in link.recv():
                self.handle_datagram(data, link)

    def handle_datagram(self, data: bytes, link: Link | None = None) -> None:
        """Decode one datagram and dispatch every message in it. Never raises."""
        c = self._counters
        c.add("rx_datagrams")
        link = link or self.links.get("autopilot")
        parser = self._parsers.get(id(link)) if link is not None else None
        if parser is None:
            return
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a hostile datagram must not escape
            msgs = []
            c.add("rx_bad_parse_exception", warn=True)
        assert link is not None
        if parser.buf_len() > 0:
            c.add("rx_truncated", warn=True)
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = M.HEADER_LEN_V1 + 2
        for msg in msgs:
            try:
                self._dispatch(msg, link)
            except Exception:  # noqa: BLE001 - a handler bug must not stop the simulator
                c.add("rx_handler_errors", warn=True)
                log.exception("handler failed for %s", msg.get_type())

    def _dispatch(self, msg: Any, link: Link) -> None:
        c = self._counters
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            kind = "crc" if "CRC" in reason else "prefix" if "prefix" in reason else \
                "signature" if "signature" in reason else "length" if "length" in reason else "other"
            c.add(f"rx_bad_{kind}", warn=True)
            return
        if mtype.startswith("UNKNOWN_"):
            c.add("rx_unknown_id", warn=True)
            return
        buf = getattr(msg, "_msgbuf", None)
        if buf and buf[0] == M.PROTOCOL_MARKER_V1:
            c.add("rx_mavlink1", warn=True)
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src in ((self.config.sysid, self.config.compid),
                   (self.config.ship_sysid, self.config.ship_compid)):
            c.add("rx_own_echo")
            return
        c.add("rx_messages")
        handler = getattr(self, f"_on_{mtype.lower()}", None)
        if handler is None:
            c.add("rx_unhandled")
            return
        handler(msg)

    def _for_autopilot(self, target_system: int, target_component: int) -> bool:
        return (target_system in (0, self.config.sysid)
                and target_component in (0, self.config.compid))

    def _for_ship(self, target_system: int, target_component: int) -> bool:
        return (target_system == self.config.ship_sysid
                and target_component in (0, self.config.ship_compid))

    def _on_heartbeat(self, msg: Any) -> None:
        self._counters.add("rx_heartbeats")

    def _on_set_attitude_target(self, msg: Any) -> None:
        c = self._counters
        sp = AttitudeSetpoint.from_message(msg)
        if sp.target_system not in (0, self.config.sysid):
            c.add("setpoint_rejected_wrong_target", warn=True)
            return
        self.clock.on_setpoint(sp.time_boot_ms, self.time_s)
        verdict = self.persona.on_setpoint(sp, self.time_s)
        if verdict in (SetpointVerdict.APPLIED, SetpointVerdict.STORED):
            c.add(f"setpoint_{verdict.value}")
            self._dirty = True
        else:
            c.add(f"setpoint_rejected_{verdict.value}", warn=True)

    def _on_command_long(self, msg: Any) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(msg, int(msg.command), [float(p) for p in params])

    def _on_command_int(self, msg: Any) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(msg, int(msg.command), [float(p) for p in params])

    def _command(self, msg: Any, command: int, p: list[float]) -> None:
        c = self._counters
        ts, tc = int(msg.target_system), int(msg.target_component)
        requester = (msg.get_srcSystem(), msg.get_srcComponent())
        if self._for_ship(ts, tc):
            result = self._ship_command(command, p)
            self._ack(self.ship, command, result, requester)
            return
        if not self._for_autopilot(ts, tc):
            c.add("rx_foreign_target", warn=True)
            return
        c.add(f"cmd_{command}")
        result, after = self._autopilot_command(command, p)
        if result == MAV_RESULT_UNSUPPORTED:
            c.add("cmd_unsupported", warn=True)
        self._ack(self.ap, command, result, requester)
        if after is not None:
            after()
        self._dirty = True

    def _ack(self, sysm: MavSystem | None, command: int, result: int,
             requester: tuple[int, int]) -> None:
        if sysm is None:
            return
        sysm.send(M.MAVLink_command_ack_message(command, result, 0, 0, requester[0], requester[1]))
        self._counters.add(f"ack_result_{result}")

    def _autopilot_command(self, command: int, p: list[float]) -> tuple[int, Callable[[], None] | None]:
        """The result of a command to the autopilot and what to send after its ACK."""
        now = self.time_s
        persona = self.persona
        if command == M.MAV_CMD_DO_SET_MODE:
            return persona.command_set_mode(p[0], p[1], p[2], now, self._view()), None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return persona.command_arm(p[0], p[1], now, self._view()), None
        if command == M.MAV_CMD_NAV_LAND:
            return persona.command_land(now, self._view()), None
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(self.ap, p[0], p[1]), None
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._get_message_interval(self.ap, p[0])
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0])
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return MAV_RESULT_ACCEPTED, self._send_autopilot_version
        if command == M.MAV_CMD_GET_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, self._send_home_position
        return MAV_RESULT_UNSUPPORTED, None

    def _ship_command(self, command: int, p: list[float]) -> int:
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(self.ship, p[0], p[1])
        if command == M.MAV_CMD_REQUEST_MESSAGE and math.isfinite(p[0]) and int(p[0]) == MSG["ODOMETRY"]:
            self._send_ship_odometry()
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_UNSUPPORTED

    @staticmethod
    def _stream_name(sysm: MavSystem, msg_id: float) -> str | None:
        if not math.isfinite(msg_id):
            return None
        for name, mid in MSG.items():
            if mid == int(msg_id) and name in sysm.streams:
                return name
        return None

    def _set_message_interval(self, sysm: MavSystem | None, msg_id: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: interval µs, -1 off, 0 default; DENIED if not a stream."""
        if sysm is None:
            return MAV_RESULT_DENIED
        name = self._stream_name(sysm, msg_id)
        if name is None or not math.isfinite(interval_us):
            return MAV_RESULT_DENIED
        stream = sysm.streams[name]
        iv = int(interval_us)
        if iv == -1:
            stream.set_interval(None, self.time_us)
        elif iv == 0:
            stream.set_interval(stream.default_interval_us, self.time_us)
        elif iv > 0:
            stream.set_interval(max(MIN_INTERVAL_US, iv), self.time_us)
        else:
            return MAV_RESULT_DENIED
        self.clock_frames_check()
        return MAV_RESULT_ACCEPTED

    def clock_frames_check(self) -> None:
        """Lockstep needs LOCAL_POSITION_NED frames; without them it only paces."""
        set_frames = getattr(self.clock, "set_frames_enabled", None)
        if set_frames is not None and self.ap is not None:
            set_frames(self.ap.streams["LOCAL_POSITION_NED"].interval_us is not None)

    def _get_message_interval(self, sysm: MavSystem | None, msg_id: float) -> tuple[int, Callable[[], None] | None]:
        if sysm is None:
            return MAV_RESULT_DENIED, None
        name = self._stream_name(sysm, msg_id)
        if name is None:
            return MAV_RESULT_DENIED, None
        iv = sysm.streams[name].interval_us
        mid = MSG[name]
        return MAV_RESULT_ACCEPTED, lambda: sysm.send(
            M.MAVLink_message_interval_message(mid, -1 if iv is None else iv))

    def _request_message(self, msg_id: float) -> tuple[int, Callable[[], None] | None]:
        if not math.isfinite(msg_id):
            return MAV_RESULT_DENIED, None
        mid = int(msg_id)
        if mid == MSG["AUTOPILOT_VERSION"]:
            return MAV_RESULT_ACCEPTED, self._send_autopilot_version
        if mid == MSG["HOME_POSITION"]:
            return MAV_RESULT_ACCEPTED, self._send_home_position
        if mid == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return MAV_RESULT_DENIED, None
        name = self._stream_name(self.ap, msg_id) if self.ap else None
        if name is not None:
            return MAV_RESULT_ACCEPTED, lambda: self._send_stream(name, self.time_us)
        return MAV_RESULT_DENIED, None

    def _on_set_mode(self, msg: Any) -> None:
        if int(msg.target_system) != self.config.sysid:
            self._counters.add("rx_foreign_target", warn=True)
            return
        result = self.persona.set_mode_message(int(msg.base_mode), int(msg.custom_mode),
                                               self.time_s, self._view())
        self._ack(self.ap, M.MAVLINK_MSG_ID_SET_MODE, result,
                  (msg.get_srcSystem(), msg.get_srcComponent()))
        self._dirty = True

    def _on_request_data_stream(self, msg: Any) -> None:
        """The legacy stream request, answered by ArduPilot only (PX4 ignores it)."""
        if (self.persona.autopilot_type is not AutopilotType.ARDUPILOT
                or not self._for_autopilot(int(msg.target_system), int(msg.target_component))
                or self.ap is None):
            return
        sid, rate, on = int(msg.req_stream_id), int(msg.req_message_rate), int(msg.start_stop)
        groups = ARDUPILOT_DATA_STREAMS.values() if sid == 0 else [ARDUPILOT_DATA_STREAMS.get(sid, ())]
        for names in groups:
            for name in names:
                iv = _interval_us(rate) if on and rate > 0 else None
                self.ap.streams[name].set_interval(iv, self.time_us)
        self.clock_frames_check()

    def _on_param_request_list(self, msg: Any) -> None:
        if not self._for_autopilot(int(msg.target_system), int(msg.target_component)):
            self._counters.add("rx_foreign_target", warn=True)
            return
        for name in self.persona.params.names():
            self._send_param(name)

    def _on_param_request_read(self, msg: Any) -> None:
        if not self._for_autopilot(int(msg.target_system), int(msg.target_component)):
            self._counters.add("rx_foreign_target", warn=True)
            return
        store = self.persona.params
        pid = msg.param_id
        name = pid.decode("ascii", "replace") if isinstance(pid, bytes) else str(pid)
        name = name.rstrip("\x00")
        if int(msg.param_index) >= 0:
            name = store.name_at(int(msg.param_index)) or ""
        if name not in store:
            self._counters.add("param_unknown", warn=True)
            return
        self._send_param(name)

    def _on_param_set(self, msg: Any) -> None:
        if not self._for_autopilot(int(msg.target_system), int(msg.target_component)):
            self._counters.add("rx_foreign_target", warn=True)
            return
        store = self.persona.params
        pid = msg.param_id
        name = (pid.decode("ascii", "replace") if isinstance(pid, bytes) else str(pid)).rstrip("\x00")
        if name not in store:
            self._counters.add("param_unknown", warn=True)
            return
        value = store.decode(name, float(msg.param_value))
        if store.set(name, value):
            self._counters.add("param_set")
            log.info("parameter %s set to %g", name, store[name])
        else:
            self._counters.add("param_rejected", warn=True)
        self._send_param(name)  # the current value, changed or not (what both stacks do)
        self._dirty = True

    def _on_timesync(self, msg: Any) -> None:
        if int(msg.tc1) == 0:
            if self.ap is not None:
                self.ap.send(M.MAVLink_timesync_message(self._sim_ns(), int(msg.ts1)))
            self._counters.add("timesync_answered")
        else:
            self._counters.add("timesync_replies")

    # -- outputs -------------------------------------------------------------------------------
    def _sim_ns(self) -> int:
        return max(1, self.time_us * 1000)

    def _send_due(self, now_us: int) -> int | None:
        """Send every stream due at ``now_us``; return the LPN frame time (ms) if one went out."""
        frame: int | None = None
        ap, ship = self.ap, self.ship
        if ap is None or ship is None:
            return None
        ap_due = {s.name for s in ap.due(now_us)}
        ship_due = {s.name for s in ship.due(now_us)}
        for name in STREAM_ORDER:
            if name == "ATTITUDE_QUATERNION":
                # the ship's messages go before the vehicle's frame (deck ODOMETRY, ATT_Q, LPN)
                for sname in ("HEARTBEAT", "ODOMETRY"):
                    if sname in ship_due:
                        self._send_ship_stream(sname)
                        self._advance(ship.streams[sname], now_us)
            if name in ap_due:
                self._send_stream(name, now_us)
                self._advance(ap.streams[name], now_us)
                if name == "LOCAL_POSITION_NED":
                    frame = now_us // 1000
        return frame

    @staticmethod
    def _advance(stream: Stream, now_us: int) -> None:
        iv = stream.interval_us
        if iv is None:
            return
        stream.next_due_us += iv
        if stream.next_due_us <= now_us:  # fell behind (rate changed, long step): skip ahead
            stream.next_due_us = (now_us // iv + 1) * iv

    def _send_stream(self, name: str, now_us: int) -> None:
        ap = self.ap
        if ap is None:
            return
        ms = (now_us // 1000) % UINT32
        p = self.persona
        if name == "HEARTBEAT":
            ap.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, p.mav_autopilot, p.base_mode,
                                                p.custom_mode, p.system_status, 3))
        elif name == "LOCAL_POSITION_NED":
            v = self._view()
            x, y, z = (float(a) for a in v.pos_ned_m)
            vx, vy, vz = (float(a) for a in v.vel_ned_m_s)
            ap.send(M.MAVLink_local_position_ned_message(ms, x, y, z, vx, vy, vz))
        elif name == "ATTITUDE_QUATERNION":
            v = self._view()
            q = _q_tuple(v.q_ned_to_frd)
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_attitude_quaternion_message(ms, *q, float(w[0]), float(w[1]),
                                                          float(w[2]), (0.0, 0.0, 0.0, 0.0)))
        elif name == "ATTITUDE":
            v = self._view()
            roll, pitch, yaw = (float(a) for a in euler_from_quat(v.q_ned_to_frd))
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_attitude_message(ms, roll, pitch, yaw, float(w[0]), float(w[1]),
                                               float(w[2])))
        elif name == "ODOMETRY":
            v = self._view()
            vb = ned_to_frd(v.q_ned_to_frd, v.vel_ned_m_s)
            cov = [math.nan] + [0.0] * 20
            w = v.omega_frd_rad_s
            ap.send(M.MAVLink_odometry_message(
                now_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                float(v.pos_ned_m[0]), float(v.pos_ned_m[1]), float(v.pos_ned_m[2]),
                _q_tuple(v.q_ned_to_frd), float(vb[0]), float(vb[1]), float(vb[2]),
                float(w[0]), float(w[1]), float(w[2]), cov, cov, 0,
                M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100))
        elif name == "SYS_STATUS":
            sensors = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                       | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                       | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                       | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_AHRS)
            errors = sum(v for k, v in self._counters.values.items()
                         if k.startswith(WARN_COUNTERS_PREFIX))
            total = max(1, self._counters.values.get("rx_datagrams", 0))
            drop = min(10000, int(10000 * errors / total))
            # no battery model: a full 4S pack, current and remaining unknown-free nominal values
            ap.send(M.MAVLink_sys_status_message(sensors, sensors, sensors, 100, 16200, -1, 100,
                                                 drop, min(errors, 65535), 0, 0, 0, 0))
        elif name == "EXTENDED_SYS_STATE":
            ap.send(M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, p.landed_state))
        elif name == "TIMESYNC":
            ap.send(M.MAVLink_timesync_message(0, self._sim_ns()))
        elif name == "ATTITUDE_TARGET":
            q_sp, rates, thrust = self.plant.attitude_target()
            ap.send(M.MAVLink_attitude_target_message(ms, 0, _q_tuple(q_sp), float(rates[0]),
                                                      float(rates[1]), float(rates[2]),
                                                      float(thrust)))

    def _send_ship_stream(self, name: str) -> None:
        if self.ship is None:
            return
        if name == "HEARTBEAT":
            self.ship.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SURFACE_BOAT,
                                                       M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                       M.MAV_STATE_ACTIVE, 3))
        elif name == "ODOMETRY":
            self._send_ship_odometry()

    def _send_ship_odometry(self) -> None:
        """The pad as ODOMETRY (docs/mavlink.md): LOCAL_NED position and velocity, deck q."""
        if self.ship is None:
            return
        d = self.plant.deck_sample()
        pcov = [float(d.pos_var_m2)] + [0.0] * 20
        vcov = [float(d.vel_var_m2_s2)] + [0.0] * 20
        w = d.omega_frd_rad_s
        self.ship.send(M.MAVLink_odometry_message(
            self.time_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED,
            float(d.pos_ned_m[0]), float(d.pos_ned_m[1]), float(d.pos_ned_m[2]),
            _q_tuple(d.q_ned_to_frd), float(d.vel_ned_m_s[0]), float(d.vel_ned_m_s[1]),
            float(d.vel_ned_m_s[2]), float(w[0]), float(w[1]), float(w[2]), pcov, vcov, 0,
            M.MAV_ESTIMATOR_TYPE_NAIVE, int(min(max(d.quality, 0), 100))))

    def _send_statustext(self, severity: int, text: str) -> None:
        if self.ap is not None:
            self.ap.send(M.MAVLink_statustext_message(severity, text.encode("ascii", "replace")[:50]))

    def _send_param(self, name: str) -> None:
        if self.ap is None:
            return
        store = self.persona.params
        value, ptype = store.encode(name)
        self.ap.send(M.MAVLink_param_value_message(name.encode("ascii"), value, ptype,
                                                   len(store), store.index(name)))

    def _send_autopilot_version(self) -> None:
        if self.ap is None:
            return
        px4 = self.persona.autopilot_type is AutopilotType.PX4
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE if px4
                   else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST))
        version = ((1 << 24) | (14 << 16) | (0 << 8) | 255) if px4 else \
            ((4 << 24) | (5 << 16) | (0 << 8) | 255)
        custom = list(b"sitlbrdg")
        self.ap.send(M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, custom, custom, custom, 0, 0, 0x5117B0000 + self.config.sysid,
            [0] * 18))

    def _send_home_position(self) -> None:
        if self.ap is None:
            return
        cfg = self.config
        h = self._home_ned_m
        self.ap.send(M.MAVLink_home_position_message(
            int(round(cfg.home_lat_deg * 1e7)), int(round(cfg.home_lon_deg * 1e7)),
            int(round((cfg.home_alt_m - float(h[2])) * 1000)), float(h[0]), float(h[1]),
            float(h[2]), (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, self.time_us))


__all__ = ["DeckSample", "Link", "MavSystem", "Plant", "ServerConfig", "SitlServer", "Stream",
           "UdpLink", "UdpUrl", "WorldPlant"]
