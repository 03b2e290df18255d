"""Stream transports of the simulator's MAVLink endpoint: a serial port, TCP (client or server).

A flight controller's TELEM port is a UART, and PX4 / ArduPilot SITL also listen on TCP; the
companion meets the simulator there as it meets the real thing. :class:`StreamLink` is a
:class:`sitl_bridge.links.Link` over a byte stream:

* ``/dev/PATH,BAUD`` (pymavlink's form; ``serial:/dev/PATH:BAUD`` is rewritten to it): a serial
  device or a pseudo-terminal, opened non-blocking, raw, 8N1, no flow control, at BAUD (termios;
  a pseudo-terminal's baud is nominal: it moves bytes as fast as they are read);
* ``tcp:HOST:PORT``: connects to a listening peer (in :meth:`StreamLink.open`, tried again while
  refused for at most :data:`CONNECT_TIMEOUT_S`);
* ``tcpin:HOST:PORT``: listens and serves up to ``max_peers`` clients, each with its own framer;
  what the endpoint sends goes to every client (as ``udpin:`` answers every peer).

What arrives is cut by :class:`companion.link.stream.StreamFramer` into whole frames and garbage
runs, and :meth:`StreamLink.recv` returns them as the datagrams :class:`sitl_bridge.inputs.InputPump`
decodes: a frame is decoded as a UDP datagram holding it, a garbage run is counted as such a
datagram is (``rx_bad_prefix``, ``rx_truncated``, ...), under the same bounds (frames per poll,
the inbox). A write that the kernel cannot take whole is kept and finished later (frames are
never interleaved); beyond :data:`TX_BUFFER_MAX` bytes waiting the newest frame is dropped
(``tx_overflow``), so that a stalled reader costs frames, never the loop.

:func:`link_for_url` builds the link a URL names (UDP or stream); :func:`check_link_url` is the
configuration's check.
"""

from __future__ import annotations

import errno
import logging
import os
import socket
import termios
import time
import tty
from collections import deque

from companion.errors import ConfigError, LinkError
from companion.link.stream import LinkUrl, StreamFramer, parse_link_url
from sitl_bridge.links import Link, UdpLink, UdpUrl

log = logging.getLogger(__name__)

RX_READ_BYTES = 4096
"""Bytes asked for by one read."""
RX_BYTES_PER_RECV = 65536
"""Most bytes one :meth:`StreamLink.recv` reads (the rest waits in the kernel)."""
TX_BUFFER_MAX = 1 << 18
"""Bytes waiting to be written, per peer, beyond which new frames are dropped (``tx_overflow``)."""
CONNECT_TIMEOUT_S = 10.0
"""How long ``tcp:`` tries to connect in :meth:`StreamLink.open` (a refused connection is tried
again every :data:`CONNECT_RETRY_S`: the peer may still be starting)."""
CONNECT_RETRY_S = 0.1


def check_link_url(url: str) -> LinkUrl:
    """Check a link URL of the endpoint (UDP as :class:`UdpUrl`, or a stream form); raises
    :class:`ConfigError` with one line naming what was wrong."""
    parsed = parse_link_url(url)
    if parsed.kind in ("udpbcast",):
        raise ConfigError(f"link URL {url!r}: expected udpout:, udpin:, tcp:, tcpin: or a serial "
                          "device /dev/PATH,BAUD")
    if not parsed.is_stream:
        UdpUrl.parse(parsed.url)
    return parsed


def link_for_url(url: str, name: str) -> Link:
    """The link ``url`` names: :class:`UdpLink` for the UDP forms, :class:`StreamLink` else."""
    parsed = check_link_url(url)
    return StreamLink(url, name=name) if parsed.is_stream else UdpLink(url, name=name)


class _Peer:
    """One byte stream (a serial port, a TCP connection) with its framer and write queue."""

    def __init__(self, fd: int, sock: socket.socket | None) -> None:
        self.fd = fd
        self.sock = sock
        self.framer = StreamFramer()
        self.tx: deque[memoryview] = deque()
        self.tx_bytes = 0

    def read(self, n: int) -> bytes | None:
        """Bytes waiting (b"" at EOF), None if none."""
        try:
            return self.sock.recv(n) if self.sock is not None else os.read(self.fd, n)
        except (BlockingIOError, InterruptedError):
            return None

    def write(self, data: memoryview) -> int:
        if self.sock is not None:
            return self.sock.send(data)
        return os.write(self.fd, data)

    def close(self) -> None:
        try:
            if self.sock is not None:
                self.sock.close()
            else:
                os.close(self.fd)
        except OSError:
            pass


class StreamLink(Link):
    """MAVLink over a byte stream (module docstring); ``url`` a serial, ``tcp:`` or ``tcpin:``
    URL. Nothing is opened before :meth:`open`."""

    def __init__(self, url: str, name: str = "stream", max_peers: int = 4) -> None:
        self.url = parse_link_url(url)
        if not self.url.is_stream:
            raise ConfigError(f"link URL {url!r}: expected tcp:HOST:PORT, tcpin:HOST:PORT or a "
                              "serial device /dev/PATH,BAUD")
        self.name = name
        self.max_peers = max_peers
        self._peers: list[_Peer] = []
        self._listen: socket.socket | None = None
        self._rx: deque[bytes] = deque()
        self._opened = False
        self._stats = {"rx_bytes": 0, "rx_frames": 0, "rx_garbage_chunks": 0, "rx_garbage_bytes": 0,
                       "rx_resyncs": 0, "rx_errors": 0, "tx_bytes": 0, "tx_frames": 0,
                       "tx_errors": 0, "tx_overflow": 0, "tx_no_peer": 0, "peers_accepted": 0,
                       "peers_closed": 0}

    # -- opening -------------------------------------------------------------------------------
    def open(self) -> None:
        if self._opened:
            return
        u = self.url
        try:
            if u.kind == "serial":
                self._peers.append(_Peer(open_serial(u.path, u.baud), None))
            elif u.kind == "tcp":
                sock = _connect(u.host, u.port, CONNECT_TIMEOUT_S)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                sock.setblocking(False)
                self._peers.append(_Peer(sock.fileno(), sock))
            else:
                ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                ls.bind((socket.gethostbyname(u.host), u.port))
                ls.listen(self.max_peers)
                ls.setblocking(False)
                self._listen = ls
        except OSError as exc:
            raise LinkError(f"cannot open {u.url}: {exc.strerror or exc}") from None
        self._opened = True

    @property
    def local_address(self) -> tuple[str, int]:
        """The listening address of a ``tcpin:`` link (port 0 asked: the one chosen)."""
        if self._listen is None:
            raise LinkError(f"link {self.name} is not a listening TCP link, or not open")
        addr = self._listen.getsockname()
        return str(addr[0]), int(addr[1])

    @property
    def peer_count(self) -> int:
        return len(self._peers)

    def _accept(self) -> None:
        ls = self._listen
        if ls is None:
            return
        while True:
            try:
                sock, _addr = ls.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._stats["rx_errors"] += 1
                return
            if len(self._peers) >= self.max_peers:
                sock.close()
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setblocking(False)
            self._peers.append(_Peer(sock.fileno(), sock))
            self._stats["peers_accepted"] += 1

    def _drop(self, peer: _Peer, why: str) -> None:
        log.warning("%s: %s: connection closed (%s)", self.name, self.url.url, why)
        peer.close()
        self._stats["peers_closed"] += 1
        self._peers.remove(peer)

    # -- the Link interface --------------------------------------------------------------------
    def fileno(self) -> int | None:
        fds = self.filenos()
        return fds[0] if fds else None

    def filenos(self) -> list[int]:
        """Every descriptor to wait on (a server's listening socket and its clients)."""
        fds = [p.fd for p in self._peers]
        if self._listen is not None:
            fds.append(self._listen.fileno())
        return fds

    def next_event_wall_s(self) -> float | None:
        # chunks cut but not yet taken (more than one recv's worth): the wait must not sleep
        return float("-inf") if self._rx else None

    def tx_pending(self) -> bool:
        """Bytes the kernel could not take yet (the wait polls every millisecond meanwhile)."""
        return any(p.tx for p in self._peers)

    def send(self, data: bytes) -> None:
        if not self._peers:
            self._stats["tx_no_peer"] += 1
            return
        for peer in list(self._peers):
            if peer.tx_bytes + len(data) > TX_BUFFER_MAX:
                self._stats["tx_overflow"] += 1
                continue
            peer.tx.append(memoryview(bytes(data)))
            peer.tx_bytes += len(data)
            self._stats["tx_frames"] += 1
            self._flush(peer)

    def _flush(self, peer: _Peer) -> None:
        while peer.tx:
            head = peer.tx[0]
            try:
                n = peer.write(head)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._stats["tx_errors"] += 1
                if exc.errno in (errno.EPIPE, errno.ECONNRESET) and peer.sock is not None:
                    self._drop(peer, exc.strerror or str(exc))
                return
            self._stats["tx_bytes"] += n
            peer.tx_bytes -= n
            if n >= len(head):
                peer.tx.popleft()
            else:
                peer.tx[0] = head[n:]
                return

    def service(self, now_wall_s: float) -> None:
        self._accept()
        for peer in list(self._peers):
            if peer.tx:
                self._flush(peer)

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        self._accept()
        budget = RX_BYTES_PER_RECV
        rx = self._rx
        st = self._stats
        for peer in list(self._peers):
            while len(rx) < max_datagrams and budget > 0:
                try:
                    data = peer.read(min(RX_READ_BYTES, budget))
                except OSError as exc:
                    st["rx_errors"] += 1
                    if peer.sock is not None:
                        self._drop(peer, exc.strerror or str(exc))
                    break
                if data is None:
                    break
                if not data:
                    if peer.sock is not None:
                        self._drop(peer, "closed by the peer")
                    break
                budget -= len(data)
                st["rx_bytes"] += len(data)
                for is_frame, chunk in peer.framer.feed(data):
                    if is_frame:
                        st["rx_frames"] += 1
                    else:
                        st["rx_garbage_chunks"] += 1
                        st["rx_garbage_bytes"] += len(chunk)
                    rx.append(chunk)
            st["rx_resyncs"] = sum(p.framer.stats["resyncs"] for p in self._peers)
        out: list[bytes] = []
        while rx and len(out) < max_datagrams:
            out.append(rx.popleft())
        return out

    def close(self) -> None:
        for peer in self._peers:
            peer.close()
        self._peers = []
        if self._listen is not None:
            self._listen.close()
            self._listen = None
        self._rx.clear()
        self._opened = False

    @property
    def stats(self) -> dict[str, int]:
        return dict(self._stats)


def _connect(host: str, port: int, timeout_s: float) -> socket.socket:
    """A TCP connection to ``host:port``, tried until ``timeout_s`` while it is refused."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return socket.create_connection((host, port), timeout=max(0.1, deadline - time.monotonic()))
        except ConnectionRefusedError:
            if time.monotonic() + CONNECT_RETRY_S >= deadline:
                raise
            time.sleep(CONNECT_RETRY_S)


def open_serial(path: str, baud: int) -> int:
    """Open a serial device (or a pseudo-terminal) non-blocking, raw, 8N1, no flow control, at
    ``baud`` (what pyserial does for pymavlink on the companion's side). Raises OSError."""
    speed = getattr(termios, f"B{baud}", None)
    if speed is None:
        raise OSError(errno.EINVAL, f"baud {baud} is not offered by termios here")
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        set_raw(fd, baud)
    except (OSError, termios.error) as exc:
        os.close(fd)
        raise OSError(errno.EINVAL, f"{path}: not a terminal ({exc})") from None
    return fd


def set_raw(fd: int, baud: int) -> None:
    """Raw mode (no echo, no line editing, no CR/LF translation), 8N1, no flow control, ``baud``."""
    speed = getattr(termios, f"B{baud}")
    tty.setraw(fd, termios.TCSANOW)
    attrs = termios.tcgetattr(fd)
    attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
    attrs[4] = attrs[5] = speed
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


__all__ = ["StreamLink", "check_link_url", "link_for_url", "open_serial", "set_raw"]
