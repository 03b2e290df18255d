"""The companion's logs: a MAVLink telemetry log and a per-tick record of the controller.

* ``<dir>/companion.tlog``: every MAVLink frame sent and received, each preceded by its wall
  time as an 8-byte big-endian count of microseconds since the Unix epoch, the format pymavlink
  writes and reads (``mavlogdump.py companion.tlog``).
* ``<dir>/ticks.csv``: one row per control tick (:data:`TICK_FIELDS`), flushed row by row so
  that a crash leaves a readable file whose last row is the last tick computed (and a watcher,
  such as the SIGKILL tests, sees each tick at once).
* ``<dir>/run.json``: the run's identity (files with their SHA-256, autopilot, hover thrust,
  versions), the health counters every ``health_period_s``, then its outcome and counters;
  rewritten atomically (write a temporary file, then rename), so it is always whole JSON.

A crash leaves readable files: ``ticks.csv`` is flushed row by row, ``companion.tlog`` written
in whole frames (:class:`TlogWriter`), ``run.json`` replaced atomically, ``companion.log``
flushed per record by :mod:`logging`.

No I/O in constructors: :meth:`TlogWriter.open` / :meth:`TickRecorder.open` open the files.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import math
import os
import struct
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from io import FileIO

log = logging.getLogger(__name__)

TICK_FIELDS: tuple[str, ...] = (
    "t_s", "time_boot_ms", "phase", "attempt",
    "h_m", "deck_m", "ref_h_m", "ref_rate_m_s", "ref_accel_m_s2",
    "e1_m", "e2_m_s", "v_nominal", "v_noise", "u_m_s2", "thrust_n", "thrust",
    "q_w", "q_x", "q_y", "q_z", "roll_sp_deg", "pitch_sp_deg", "yaw_sp_deg",
    "rate_x", "rate_y", "rate_z",
    "roll_deg", "pitch_deg", "yaw_deg",
    "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
    "pad_x_m", "pad_y_m", "pad_z_m", "pad_vz_m_s",
    "lat_err_n_m", "lat_err_e_m", "wind_est_n_m_s2", "wind_est_e_m_s2",
    "tilt_limited", "thrust_saturated", "thrust_clipped", "valid", "deck_age_s", "latency_us",
)
"""Columns of ``ticks.csv`` (SI units as in the names; angles in degrees; ``thrust`` is the
SET_ATTITUDE_TARGET field; ``latency_us`` the time from the LOCAL_POSITION_NED read to the
setpoint sent)."""


def sha256_of(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex); ``""`` if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


class TlogWriter:
    """Writes MAVLink frames with 8-byte big-endian microsecond timestamps (pymavlink's .tlog).

    Frames are gathered in memory and written whole, with one ``write`` per flush on an
    unbuffered file: the file always ends at a frame boundary, so a crash (SIGKILL included)
    leaves a readable log that lacks at most the last ``flush_period_s`` (or ``flush_every``
    frames) of traffic.
    """

    def __init__(self, path: str | Path, clock: Callable[[], float] = time.time, flush_every: int = 200,
                 flush_period_s: float = 0.25) -> None:
        self.path = Path(path)
        self.clock = clock
        self.flush_every = int(flush_every)
        self.flush_period_s = float(flush_period_s)
        self._f: FileIO | None = None
        self._pending = bytearray()
        self._n = 0
        self._last_flush = 0.0
        self.frames = 0

    def open(self) -> TlogWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab", buffering=0)  # noqa: SIM115 - closed in close()
        self._last_flush = self.clock()
        return self

    def write(self, frame: bytes) -> None:
        if self._f is None or not frame:
            return
        now = self.clock()
        usec = int(now * 1e6) & ~3
        self._pending += struct.pack(">Q", usec)
        self._pending += frame
        self.frames += 1
        self._n += 1
        if self._n >= self.flush_every or now - self._last_flush >= self.flush_period_s:
            self.flush()

    def flush(self) -> None:
        if self._f is None:
            return
        self._last_flush = self.clock()
        if not self._pending:
            return
        data = memoryview(bytes(self._pending))
        self._pending.clear()
        self._n = 0
        while data:
            n = self._f.write(data)
            if not n:
                break
            data = data[n:]

    def close(self) -> None:
        if self._f is not None:
            try:
                self.flush()
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()
            self._f = None


def _fmt(v: Any) -> str:
    t = type(v)
    if t is float:
        return "nan" if v != v else f"{v:.6g}"
    if t is str:
        return v  # type: ignore[no-any-return]
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return f"{v:.6g}"
    return str(v)


class TickRecorder:
    """``ticks.csv``: one row per tick, each row written whole and flushed (the default,
    ``flush_period_s`` 0: a crash leaves every computed tick, and a process watching the file sees
    each tick at once); ``flush_period_s`` > 0 gathers the rows and writes them every that many
    seconds of wall time instead (a crash then loses at most that much)."""

    def __init__(self, path: str | Path, fields: tuple[str, ...] = TICK_FIELDS, flush_period_s: float = 0.0,
                 clock: Callable[[], float] = time.monotonic):
        self.path = Path(path)
        self.fields = fields
        self._f: TextIO | None = None
        self.rows = 0
        self.flush_period_s = float(flush_period_s)
        self.clock = clock
        self._pending: list[str] = []
        self._last_flush = 0.0

    def open(self) -> TickRecorder:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "a", encoding="utf-8", newline="")  # noqa: SIM115 - closed in close()
        if new:
            self._f.write(",".join(self.fields) + "\n")
            self._f.flush()
        self._last_flush = self.clock()
        return self

    def format_row(self, row: Mapping[str, Any]) -> str:
        """A row as the file's line: the cells in :attr:`fields` order (missing ones empty),
        floats with 6 significant digits (``nan``, ``inf``), booleans ``1`` / ``0``."""
        get = row.get
        # _fmt inlined for the common cells (python floats, text): a call per cell was most of it
        return ",".join([
            (("nan" if v != v else format(v, ".6g")) if (t := type(v)) is float else v if t is str else _fmt(v))
            for v in [get(k, "") for k in self.fields]]) + "\n"

    def write(self, row: Mapping[str, Any]) -> None:
        if self._f is None:
            return
        self.write_line(self.format_row(row))

    def write_line(self, line: str) -> None:
        """A row already formatted as :meth:`format_row` formats it (the daemon's tick,
        :func:`companion.daemon_record.tick_line`), newline included."""
        if self._f is None:
            return
        self._pending.append(line)
        self.rows += 1
        now = self.clock()
        if now - self._last_flush >= self.flush_period_s:
            self.flush()

    def flush(self) -> None:
        """Write the gathered rows whole and flush them to the file."""
        self._last_flush = self.clock()
        if self._f is None or not self._pending:
            return
        data, self._pending = "".join(self._pending), []
        self._f.write(data)
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()
            self._f = None


def read_ticks(path: str | Path) -> dict[str, list[float | str]]:
    """Read ``ticks.csv`` into columns (numbers as floats, empty cells as NaN, the phase as text)."""
    cols: dict[str, list[float | str]] = {}
    with open(path, encoding="utf-8", newline="") as f:
        reader = csv.DictReader(f)
        for name in reader.fieldnames or []:
            cols[name] = []
        for row in reader:
            for k, v in row.items():
                if k is None:
                    continue
                if k == "phase":
                    cols[k].append(v)
                    continue
                try:
                    cols[k].append(float(v) if v not in ("", None) else math.nan)
                except (TypeError, ValueError):
                    cols[k].append(v)
    return cols


class RunRecord:
    """``run.json``: identity and outcome of a run, rewritten atomically on each update."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.data: dict[str, Any] = {}

    def update(self, **items: Any) -> None:
        self.data.update(items)
        self.save()

    def save(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(self.data, indent=2, sort_keys=True, default=str), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:
            log.warning("cannot write %s: %s", self.path, exc)


class RunLogs:
    """The three logs of a run in one directory (``None`` directory: no files, nothing written)."""

    def __init__(self, directory: str | Path | None):
        self.directory = Path(directory) if directory is not None else None
        self.tlog: TlogWriter | None = None
        self.ticks: TickRecorder | None = None
        self.run: RunRecord | None = None

    def open(self) -> RunLogs:
        if self.directory is None:
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(self.directory / "companion.tlog").open()
        self.ticks = TickRecorder(self.directory / "ticks.csv").open()
        self.run = RunRecord(self.directory / "run.json")
        return self

    def record_run(self, **items: Any) -> None:
        if self.run is not None:
            self.run.update(**items)

    def close(self) -> None:
        for obj in (self.tlog, self.ticks):
            if obj is not None:
                try:
                    obj.close()
                except OSError as exc:
                    log.warning("closing a log: %s", exc)


SORTIE_PREFIX = "sortie-"
"""Sortie directories of a service's log root: ``sortie-0001-20261217-171500`` (a number, then
the wall time it began)."""


def dir_bytes(path: Path) -> int:
    """The bytes of the files under ``path`` (0 if it cannot be read)."""
    total = 0
    try:
        for p in path.rglob("*"):
            try:
                if p.is_file():
                    total += p.stat().st_size
            except OSError:
                continue
    except OSError:
        return 0
    return total


class SortieLogs:
    """The bounded logs of a service (``companion --service``): one directory of
    :class:`RunLogs` per sortie under ``root`` (``companion.tlog``, ``ticks.csv``, ``run.json``:
    a sortie's files are never cut, so nothing of a sortie is lost), of which at most
    ``keep_sorties`` are kept and, beside the service's own files, at most ``max_total_bytes``
    in all: after each sortie the oldest whole sortie directories are deleted (never the one
    being written). The service's own text log rotates by size (:meth:`service_log_handler`)."""

    def __init__(self, root: str | Path, keep_sorties: int = 100, max_total_bytes: int = 4_000_000_000,
                 max_file_bytes: int = 20_000_000, clock: Callable[[], float] = time.time):
        self.root = Path(root)
        self.keep_sorties = max(1, int(keep_sorties))
        self.max_total_bytes = max(1, int(max_total_bytes))
        self.max_file_bytes = max(1, int(max_file_bytes))
        self.clock = clock
        self.deleted = 0

    def sortie_dirs(self) -> list[Path]:
        """The sortie directories, oldest first (by their number)."""
        if not self.root.is_dir():
            return []
        out = [p for p in self.root.iterdir() if p.is_dir() and p.name.startswith(SORTIE_PREFIX)]
        return sorted(out, key=lambda p: p.name)

    def next_number(self) -> int:
        nums = []
        for p in self.sortie_dirs():
            try:
                nums.append(int(p.name[len(SORTIE_PREFIX):].split("-", 1)[0]))
            except ValueError:
                continue
        return max(nums, default=0) + 1

    def open_sortie(self) -> RunLogs:
        """A new sortie's logs (opened), numbered after the newest on disk."""
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(self.clock()))
        d = self.root / f"{SORTIE_PREFIX}{self.next_number():04d}-{stamp}"
        return RunLogs(d).open()

    def prune(self, keep: Path | None = None) -> list[Path]:
        """Delete the oldest sortie directories beyond ``keep_sorties`` and ``max_total_bytes``
        (``keep``: a directory never deleted, the sortie being written). Returns those deleted."""
        import shutil

        dirs = [d for d in self.sortie_dirs() if d != keep]
        sizes = {d: dir_bytes(d) for d in dirs}
        kept_current = 1 if keep is not None else 0
        total = sum(sizes.values()) + (dir_bytes(keep) if keep is not None else 0) + self.service_bytes()
        gone: list[Path] = []
        while dirs and (len(dirs) + kept_current > self.keep_sorties or total > self.max_total_bytes):
            d = dirs.pop(0)
            shutil.rmtree(d, ignore_errors=True)
            total -= sizes[d]
            gone.append(d)
            self.deleted += 1
        if gone:
            log.info("logs: deleted %d old sortie directories (keep %d, at most %.0f MB)", len(gone),
                     self.keep_sorties, self.max_total_bytes / 1e6)
        return gone

    def service_bytes(self) -> int:
        """The service's own files in the root (its rotated text log, ``service.json``)."""
        if not self.root.is_dir():
            return 0
        return sum(p.stat().st_size for p in self.root.iterdir() if p.is_file())

    def total_bytes(self) -> int:
        return dir_bytes(self.root)

    def service_log_handler(self, backups: int = 3) -> logging.Handler:
        """``<root>/companion.log``, rotated by size (``max_file_bytes``, ``backups`` old files)."""
        from logging.handlers import RotatingFileHandler

        self.root.mkdir(parents=True, exist_ok=True)
        return RotatingFileHandler(self.root / "companion.log", maxBytes=self.max_file_bytes,
                                   backupCount=int(backups), encoding="utf-8")
