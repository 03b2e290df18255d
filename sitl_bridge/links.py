"""Transports of the simulator's MAVLink endpoint: datagram links (byte streams: :mod:`sitl_bridge.stream`).

A :class:`Link` moves whole datagrams (one MAVLink frame each, as pymavlink and PX4 send them).
:class:`UdpLink` is the real transport; wrappers (the fault injector of
:mod:`sitl_bridge.faults`, the benchmark's in-process links) subclass :class:`Link` and are
passed to :class:`sitl_bridge.server.SitlServer` as ``links={"autopilot": ..., "ship": ...}``.

The server drives a link through: :meth:`Link.open`, :meth:`Link.fileno` (what it waits on),
:meth:`Link.send`, :meth:`Link.recv` (non-blocking), :meth:`Link.next_event_wall_s` and
:meth:`Link.next_event_sim_s` (when a held datagram becomes due without new input, so that the
loop wakes, or the world stops, for it), :meth:`Link.service` (every loop turn),
:meth:`Link.close` and :attr:`Link.stats`. A link that needs the simulation clock (a link that
delays frames in simulation time) receives a :class:`LinkHost` through :meth:`Link.attach`.
"""

from __future__ import annotations

import socket
from collections import OrderedDict
from dataclasses import dataclass
from typing import Protocol

from companion.errors import ConfigError, LinkError


class LinkHost(Protocol):
    """What the server offers a link that works in simulation time (see :meth:`Link.attach`).

    * ``now_sim_s()``: the simulation time of "now" (s). In lockstep and selfstep it is the time
      the world has reached (deterministic); in realtime / speedup it is the simulation time the
      pacing maps the wall clock's now to (never ahead of the world).
    * ``wall_at_sim_s(t)``: the wall time (the server's wall clock) at which simulation time
      ``t`` is due, or None when the clock does not pace (lockstep locked, selfstep).
    * ``lockstep``: True when the clock is the lockstep clock.
    * ``frame_delivered(frame_ms)``: a link that defers frames (:attr:`Link.defers_frames`)
      calls this when the autopilot's LOCAL_POSITION_NED with ``time_boot_ms = frame_ms`` has
      really been put on the wire (the lockstep wait starts then, not when it was encoded).
    * ``setpoint_seen(data)``: a link that holds back or drops datagrams from the companion
      shows each SET_ATTITUDE_TARGET datagram here as it arrives, before holding or dropping it,
      so that the lockstep clock is released by the answer (a timing hint only: the setpoint
      itself is validated when it is delivered).
    """

    lockstep: bool

    def now_sim_s(self) -> float: ...

    def wall_at_sim_s(self, sim_s: float) -> float | None: ...

    def frame_delivered(self, frame_ms: int) -> None: ...

    def setpoint_seen(self, data: bytes) -> None: ...


class Link:
    """A datagram link. Subclasses implement the transport; wrappers may add faults.

    ``recv`` never blocks and returns whole datagrams; ``fileno`` is what the server waits on
    (None: nothing to wait on, poll only); ``next_event_wall_s`` is the wall time at which a
    wrapper will have something to deliver or to send without new input (None: nothing held);
    ``next_event_sim_s`` is the same in simulation time (the world stops there, so that a
    delayed frame leaves at its simulation instant); ``service`` lets a wrapper release what is
    due. ``defers_frames`` True means the link itself reports (through
    :meth:`LinkHost.frame_delivered`) when a LOCAL_POSITION_NED frame has left.
    """

    name: str = "link"
    defers_frames: bool = False

    def open(self) -> None:
        """Acquire the transport (bind a socket). Idempotent."""

    def attach(self, host: LinkHost) -> None:
        """Receive the server's simulation clock and lockstep hooks (called by ``open``)."""

    def fileno(self) -> int | None:  # pragma: no cover - interface
        return None

    def send(self, data: bytes) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def recv(self, max_datagrams: int = 256) -> list[bytes]:  # pragma: no cover - interface
        raise NotImplementedError

    def next_event_wall_s(self) -> float | None:
        return None

    def next_event_sim_s(self) -> float | None:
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


class LinkWriter:
    """The file-like object pymavlink's MAVLink encoder writes frames to."""

    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, data: bytes) -> None:
        self.link.send(bytes(data))


__all__ = ["Link", "LinkHost", "LinkWriter", "UdpLink", "UdpUrl"]
