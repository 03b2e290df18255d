"""Ground-truth recorder of a run: time, vehicle state, deck state, commands, contact events.

Format (a directory, e.g. ``runs/landing-0001/``)::

    meta.json          run metadata (written at open, rewritten at close with the summary)
    events.jsonl       one contact event per line, appended and flushed as they happen
    chunk_00000.npz    samples, one file per chunk (written every ``chunk_samples`` samples)
    ...
    record.npz         at close: all chunks merged (then the chunk files are removed)
    record.json        at close: metadata + events in one file

Crash safety: a killed process loses at most the samples of the chunk being filled (default 250
samples, 5 s at 50 Hz); events are on disk as soon as the world reports them. :func:`load_record`
reads a closed record (``record.npz`` + ``record.json``) or, failing that, whatever chunks,
events and metadata a killed run left. Each chunk is written to a temporary name and renamed,
so a chunk file is either complete or absent.

Arrays (``T`` samples, ``B`` members; ``members`` may select a subset of the batch)::

    time_s (T,)
    pos_ned_m, vel_ned_m_s, accel_ned_m_s2, omega_frd_rad_s (T, B, 3); q_ned_to_frd (T, B, 4)
    rotor_speed_rad_s (T, B, 4); thrust_n, tilt_cos (T, B)
    pad_pos_ned_m, pad_vel_ned_m_s (T, B, 3); heave_m, heave_rate_m_s, heave_accel_m_s2 (T, B)
    cmd_q_sp_ned_to_frd (T, B, 4), cmd_body_rate_ff_frd_rad_s (T, B, 3), cmd_thrust_n (T, B),
    cmd_angle_boost (T, B)   -- the inner setpoint the world held
    armed, landed (T, B) bool; landed_state (T, B) int
    extra_<name> for arrays passed to :meth:`GroundTruthRecorder.sample` as ``extra``

With the world's estimator error on (``WorldConfig.estimator_error``, see
:mod:`sitl_bridge.estimator_error`) also (:data:`ESTIMATOR_FIELDS`)::

    est_pos_ned_m, est_vel_ned_m_s (T, B, 3); est_q_ned_to_frd (T, B, 4) -- the autopilot's
        estimate (truth + estimator error, without the white sensor noise of the frame)
    est_err_pos_ned_m, est_err_vel_ned_m_s (T, B, 3); est_err_att_rad (T, B, 3) (roll, pitch,
        yaw) -- the estimator error itself (estimate - truth)
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from companion.errors import ShipLandingError

__all__ = ["RecordError", "GroundTruthRecorder", "load_record", "FIELDS", "ESTIMATOR_FIELDS"]

log = logging.getLogger(__name__)

FIELDS = (
    "pos_ned_m", "vel_ned_m_s", "accel_ned_m_s2", "q_ned_to_frd", "omega_frd_rad_s",
    "rotor_speed_rad_s", "thrust_n", "tilt_cos",
    "pad_pos_ned_m", "pad_vel_ned_m_s", "heave_m", "heave_rate_m_s", "heave_accel_m_s2",
    "cmd_q_sp_ned_to_frd", "cmd_body_rate_ff_frd_rad_s", "cmd_thrust_n", "cmd_angle_boost",
    "armed", "landed", "landed_state",
)
"""Per-sample arrays besides ``time_s`` (module docstring)."""

ESTIMATOR_FIELDS = (
    "est_pos_ned_m", "est_vel_ned_m_s", "est_q_ned_to_frd",
    "est_err_pos_ned_m", "est_err_vel_ned_m_s", "est_err_att_rad",
)
"""Per-sample arrays of the estimator error, present only when the world's model is on."""


class RecordError(ShipLandingError, RuntimeError):
    """A record cannot be written or read: the message names the path and the problem."""


def _jsonable(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    return repr(v)


class GroundTruthRecorder:
    """Record a :class:`sitl_bridge.world.World` every control period (module docstring).

    No I/O in the constructor: :meth:`open` creates the directory and writes ``meta.json``.
    Call :meth:`sample` after each ``world.step(...)`` (every ``decimation``-th call is kept),
    :meth:`close` at the end (also as a context manager).
    """

    def __init__(self, path: str | os.PathLike[str], world: Any, *, decimation: int = 1,
                 chunk_samples: int = 250, members: Any = None,
                 metadata: Mapping[str, Any] | None = None) -> None:
        if isinstance(decimation, bool) or not isinstance(decimation, int) or decimation < 1:
            raise RecordError(f"decimation={decimation!r}: expected an integer >= 1")
        if isinstance(chunk_samples, bool) or not isinstance(chunk_samples, int) or chunk_samples < 1:
            raise RecordError(f"chunk_samples={chunk_samples!r}: expected an integer >= 1")
        self.path = Path(path)
        self.world = world
        self.decimation = decimation
        self.chunk_samples = chunk_samples
        self.members = None if members is None else np.asarray(members, dtype=np.intp)
        self.metadata = dict(metadata or {})
        self._buf: dict[str, list[np.ndarray]] = {}
        self._n_calls = 0
        self._n_samples = 0
        self._chunk = 0
        self._events_seen = 0
        self._n_events = 0
        self._events_file: Any = None
        self._open = False
        self._closed = False

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> GroundTruthRecorder:
        """Create the directory and write ``meta.json`` (raises :class:`RecordError`)."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            if (self.path / "record.npz").exists() or any(self.path.glob("chunk_*.npz")):
                raise RecordError(f"{self.path}: already holds a record (expected a new or empty directory)")
            meta = self._meta(closed=False)
            _write_json(self.path / "meta.json", meta)
            self._events_file = open(self.path / "events.jsonl", "a", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise RecordError(f"{self.path}: cannot create the record: {exc.strerror}") from None
        self._open = True
        return self

    def __enter__(self) -> GroundTruthRecorder:
        return self.open() if not self._open else self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _meta(self, closed: bool) -> dict[str, Any]:
        w = self.world
        cfg = getattr(w, "config", None)
        meta: dict[str, Any] = {
            "format": "sitl_bridge.record/1",
            "created_unix_s": time.time(),
            "batch": int(getattr(w, "batch", 1)),
            "members": None if self.members is None else self.members.tolist(),
            "decimation": self.decimation,
            "physics_dt_s": float(getattr(w, "dt_s", float("nan"))),
            "world_config": cfg.to_metadata() if hasattr(cfg, "to_metadata") else None,
            "closed": closed,
            "samples": self._n_samples,
            "events": self._n_events,
        }
        meta.update(self.metadata)
        return _jsonable(meta)

    # ------------------------------------------------------------------ sampling
    def _sel(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a)
        return a.copy() if self.members is None else a[self.members].copy()

    def sample(self, extra: Mapping[str, Any] | None = None) -> None:
        """Record the world now (every ``decimation``-th call) and append its new events."""
        if not self._open:
            self.open()
        if self._closed:
            raise RecordError(f"{self.path}: sample() after close()")
        self._write_events()
        self._n_calls += 1
        if (self._n_calls - 1) % self.decimation:
            return
        w = self.world
        tr, dk, sp = w.truth(), w.deck_truth(), w.setpoint
        row: dict[str, np.ndarray] = {"time_s": np.asarray(w.time_s, dtype=float)}
        for name in ("pos_ned_m", "vel_ned_m_s", "accel_ned_m_s2", "q_ned_to_frd", "omega_frd_rad_s",
                     "rotor_speed_rad_s", "thrust_n", "tilt_cos"):
            row[name] = self._sel(getattr(tr, name))
        for name in ("pad_pos_ned_m", "pad_vel_ned_m_s", "heave_m", "heave_rate_m_s", "heave_accel_m_s2"):
            row[name] = self._sel(getattr(dk, name))
        row["cmd_q_sp_ned_to_frd"] = self._sel(sp.q_sp_ned_to_frd)
        row["cmd_body_rate_ff_frd_rad_s"] = self._sel(sp.body_rate_ff_frd_rad_s)
        row["cmd_thrust_n"] = self._sel(sp.thrust_n)
        row["cmd_angle_boost"] = self._sel(sp.angle_boost)
        row["armed"] = self._sel(w.armed)
        row["landed"] = self._sel(w.landed)
        row["landed_state"] = self._sel(w.landed_state)
        err = getattr(w, "estimator_error", None)
        if err is not None:
            est = w.estimated_vehicle()
            row["est_pos_ned_m"] = self._sel(est.pos_ned_m)
            row["est_vel_ned_m_s"] = self._sel(est.vel_ned_m_s)
            row["est_q_ned_to_frd"] = self._sel(est.q_ned_to_frd)
            row["est_err_pos_ned_m"] = self._sel(err.pos_ned_m)
            row["est_err_vel_ned_m_s"] = self._sel(err.vel_ned_m_s)
            row["est_err_att_rad"] = self._sel(err.att_rad)
        for k, v in (extra or {}).items():
            row[f"extra_{k}"] = np.array(v)
        for k, v in row.items():
            self._buf.setdefault(k, []).append(v)
        self._n_samples += 1
        if len(self._buf["time_s"]) >= self.chunk_samples:
            self.flush()

    def _write_events(self) -> None:
        evs = self.world.contact_events(self._events_seen)
        if not evs:
            return
        self._events_seen += len(evs)
        members = None if self.members is None else set(self.members.tolist())
        for ev in evs:
            if members is not None and ev.index not in members:
                continue
            self._events_file.write(json.dumps(_jsonable(ev.as_dict())) + "\n")
            self._n_events += 1
        self._events_file.flush()

    def flush(self) -> None:
        """Write the buffered samples as the next chunk file (atomic rename)."""
        if not self._buf or not self._buf.get("time_s"):
            return
        arrays = {k: np.stack(v) for k, v in self._buf.items()}
        name = self.path / f"chunk_{self._chunk:05d}.npz"
        tmp = self.path / f".chunk_{self._chunk:05d}.tmp.npz"
        try:
            np.savez(tmp, **arrays)
            os.replace(tmp, name)
        except OSError as exc:
            raise RecordError(f"{name}: cannot write: {exc.strerror}") from None
        self._chunk += 1
        self._buf = {}

    def close(self) -> Path:
        """Flush, merge the chunks into ``record.npz``, write ``record.json``; returns the path."""
        if self._closed:
            return self.path
        if not self._open:
            self.open()
        finish = getattr(self.world, "finish", None)
        if callable(finish):
            finish()
        self._write_events()
        self.flush()
        self._events_file.close()
        data = _read_chunks(self.path)
        try:
            np.savez(self.path / ".record.tmp.npz", **data)
            os.replace(self.path / ".record.tmp.npz", self.path / "record.npz")
            meta = self._meta(closed=True)
            events = _read_events(self.path / "events.jsonl")
            _write_json(self.path / "record.json", {"metadata": meta, "events": events})
            _write_json(self.path / "meta.json", meta)
            for c in sorted(self.path.glob("chunk_*.npz")):
                c.unlink()
        except OSError as exc:
            raise RecordError(f"{self.path}: cannot finish the record: {exc.strerror}") from None
        self._closed = True
        log.info("record %s: %d samples, %d events", self.path, self._n_samples, self._n_events)
        return self.path


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name("." + path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _read_events(path: Path) -> list[dict[str, Any]]:
    out = []
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                log.warning("%s: skipped a truncated event line", path)
    return out


def _read_chunks(path: Path) -> dict[str, np.ndarray]:
    parts: dict[str, list[np.ndarray]] = {}
    for c in sorted(path.glob("chunk_*.npz")):
        with np.load(c) as z:
            for k in z.files:
                parts.setdefault(k, []).append(z[k])
    return {k: np.concatenate(v) for k, v in parts.items()}


def load_record(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a record directory: ``{"arrays": {name: array}, "events": [dict], "metadata": dict}``.

    Works on a closed record and on the remains of a killed run (chunks + events.jsonl +
    meta.json). Raises :class:`RecordError` if ``path`` holds no record."""
    p = Path(path)
    if (p / "record.npz").exists():
        with np.load(p / "record.npz") as z:
            arrays = {k: z[k] for k in z.files}
        if (p / "record.json").exists():
            doc = json.loads((p / "record.json").read_text(encoding="utf-8"))
            return {"arrays": arrays, "events": doc.get("events", []), "metadata": doc.get("metadata", {})}
        meta = json.loads((p / "meta.json").read_text(encoding="utf-8")) if (p / "meta.json").exists() else {}
        return {"arrays": arrays, "events": _read_events(p / "events.jsonl"), "metadata": meta}
    if not (p / "meta.json").exists():
        raise RecordError(f"{p}: no record here (expected record.npz or meta.json)")
    meta = json.loads((p / "meta.json").read_text(encoding="utf-8"))
    return {"arrays": _read_chunks(p), "events": _read_events(p / "events.jsonl"), "metadata": meta}
