"""A null-modem cable between two pseudo-terminals, for a serial link without the hardware.

:class:`PtyCable` opens two pseudo-terminal pairs (``os.openpty``), puts both slave ends in raw
mode at a nominal baud (termios; a pseudo-terminal moves bytes as fast as they are read, the
baud is only what ``tcgetattr`` reports), and copies bytes between the two master ends in a
thread: what one process writes to ``paths[0]`` the other reads from ``paths[1]``, and back, as
over a TX/RX-crossed cable between two UARTs (what ``socat -d -d pty,raw,echo=0 pty,raw,echo=0``
does). It keeps its own descriptors of both slave ends open, so that the raw mode holds before
either process opens its end and a process that closes its end does not end the cable.

The byte counts (:attr:`PtyCable.bytes_moved`) give the link's load against the baud
(:meth:`PtyCable.utilisation`: a 921600-baud 8N1 line carries 92160 bytes/s).
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time

from sitl_bridge.stream import set_raw

PUMP_WAIT_S = 0.05
"""The relay thread's longest wait (it checks its stop flag this often)."""
PENDING_MAX = 1 << 20
"""Bytes held per direction when the far end is not reading; beyond, they are dropped (counted)."""


class PtyCable:
    """Two pseudo-terminals joined as a crossed serial cable (module docstring). ``open()``
    creates them and starts the relay, ``close()`` stops and closes everything (a context
    manager does both)."""

    def __init__(self, baud: int = 921600) -> None:
        self.baud = int(baud)
        self.paths: tuple[str, str] = ("", "")
        self.bytes_moved = [0, 0]
        """Bytes relayed from end 0 to end 1, and from end 1 to end 0."""
        self.dropped = [0, 0]
        self._masters: list[int] = []
        self._slaves: list[int] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        self._t1: float | None = None

    def open(self) -> PtyCable:
        for _ in range(2):
            m, s = os.openpty()
            set_raw(s, self.baud)
            os.set_blocking(m, False)
            self._masters.append(m)
            self._slaves.append(s)
        self.paths = (os.ttyname(self._slaves[0]), os.ttyname(self._slaves[1]))
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._pump, name="pty-cable", daemon=True)
        self._thread.start()
        return self

    def url(self, end: int) -> str:
        """pymavlink's URL of one end: ``/dev/pts/N,BAUD``."""
        return f"{self.paths[end]},{self.baud}"

    def utilisation(self) -> list[float]:
        """The share of the line's capacity (baud / 10 bytes a second, 8N1) used in each
        direction, averaged over the cable's life so far."""
        t = (self._t1 or time.monotonic()) - self._t0
        cap = self.baud / 10.0 * max(t, 1e-9)
        return [b / cap for b in self.bytes_moved]

    def _pump(self) -> None:
        a, b = self._masters
        pending = [bytearray(), bytearray()]  # to b (from a), to a (from b)
        while not self._stop.is_set():
            wants_w = [fd for fd, p in ((b, pending[0]), (a, pending[1])) if p]
            try:
                r, w, _ = select.select([a, b], wants_w, [], PUMP_WAIT_S)
            except (OSError, ValueError):
                return
            for src, dst, k in ((a, b, 0), (b, a, 1)):
                if src in r:
                    try:
                        data = os.read(src, 65536)
                    except (BlockingIOError, InterruptedError):
                        data = b""
                    except OSError as exc:
                        if exc.errno == errno.EIO:
                            data = b""
                        else:
                            return
                    if data:
                        room = PENDING_MAX - len(pending[k])
                        if len(data) > room:
                            self.dropped[k] += len(data) - max(room, 0)
                            data = data[:max(room, 0)]
                        pending[k] += data
                if pending[k]:
                    try:
                        n = os.write(dst, pending[k])
                    except (BlockingIOError, InterruptedError):
                        n = 0
                    except OSError:
                        return
                    self.bytes_moved[k] += n
                    del pending[k][:n]

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._t1 is None and self._t0:
            self._t1 = time.monotonic()
        for fd in self._masters + self._slaves:
            try:
                os.close(fd)
            except OSError:
                pass
        self._masters, self._slaves = [], []

    def __enter__(self) -> PtyCable:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["PtyCable"]
