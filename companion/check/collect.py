"""What the pre-flight check records while it listens: every sample's sender time and arrival,
the deck's height and vertical speed, AUTOPILOT_VERSION, answer times, signed frames.

:class:`Collector` is installed as one of :attr:`companion.link.CompanionLink.rx_observers` for
the length of the check: it sees each received message before the link validates it, so it
counts every sample (the link keeps only the latest), and it keeps its own validation (finite
values only, the autopilot's and the ship's system ids).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.link.config import LinkConfig

MAVLINK2_MAGIC = 0xFD
IFLAG_SIGNED = 0x01


@dataclass
class Stream:
    """One telemetry stream: sender times (s) and arrival times (wall s) of distinct samples."""

    sender_s: list[float] = field(default_factory=list)
    arrival_s: list[float] = field(default_factory=list)
    repeats: int = 0

    def add(self, sender_s: float, arrival_s: float) -> bool:
        if not math.isfinite(sender_s):
            return False
        if self.sender_s and sender_s <= self.sender_s[-1]:
            self.repeats += 1
            return False
        self.sender_s.append(sender_s)
        self.arrival_s.append(arrival_s)
        return True

    def since(self, wall_s: float) -> Stream:
        """The samples that arrived at or after ``wall_s``."""
        out = Stream()
        for s, a in zip(self.sender_s, self.arrival_s, strict=True):
            if a >= wall_s:
                out.sender_s.append(s)
                out.arrival_s.append(a)
        return out

    @property
    def count(self) -> int:
        return len(self.sender_s)

    def rate_hz(self) -> float:
        """Distinct samples per second of the sender's clock (NaN with fewer than 2)."""
        if self.count < 2:
            return math.nan
        span = self.sender_s[-1] - self.sender_s[0]
        return (self.count - 1) / span if span > 0 else math.nan

    def arrival_jitter(self) -> tuple[float, float]:
        """``(std of the arrival intervals (wall s), that std over their mean)`` (NaN if < 3)."""
        if self.count < 3:
            return math.nan, math.nan
        d = np.diff(np.asarray(self.arrival_s))
        mean = float(np.mean(d))
        std = float(np.std(d))
        return std, (std / mean if mean > 0 else math.nan)


@dataclass
class Collector:
    """The observer; ``cfg`` gives the autopilot's and the ship's ids."""

    cfg: LinkConfig
    position: Stream = field(default_factory=Stream)
    attitude: Stream = field(default_factory=Stream)
    deck: Stream = field(default_factory=Stream)
    deck_z_m: list[float] = field(default_factory=list)
    deck_vz_m_s: list[float] = field(default_factory=list)
    vehicle_z_m: list[float] = field(default_factory=list)
    vehicle_vz_m_s: list[float] = field(default_factory=list)
    autopilot_version: Any = None
    autopilot_version_s: float | None = None
    acks_s: dict[int, float] = field(default_factory=dict)
    """First COMMAND_ACK arrival per command id (wall s)."""
    param_values_s: dict[str, float] = field(default_factory=dict)
    """First PARAM_VALUE arrival per parameter name (wall s)."""
    autopilot_frames: int = 0
    autopilot_signed: int = 0
    ship_frames: int = 0
    ship_signed: int = 0

    def __call__(self, msg: Any, now: float) -> None:
        try:
            mtype = msg.get_type()
            src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        except Exception:  # noqa: BLE001 - not a message: the link counts it
            return
        cfg = self.cfg
        if src == (cfg.vehicle_system_id, cfg.autopilot_component_id):
            self.autopilot_frames += 1
            self.autopilot_signed += _signed(msg)
            try:
                self._autopilot(mtype, msg, now)
            except (AttributeError, TypeError, ValueError, OverflowError):
                return
        elif src[0] == cfg.ship_system_id:
            self.ship_frames += 1
            self.ship_signed += _signed(msg)
            if mtype == "ODOMETRY":
                try:
                    z, vz = float(msg.z), float(msg.vz)
                    if math.isfinite(z) and math.isfinite(vz) and self.deck.add(int(msg.time_usec) * 1e-6, now):
                        self.deck_z_m.append(z)
                        self.deck_vz_m_s.append(vz)
                except (AttributeError, TypeError, ValueError, OverflowError):
                    return

    def _autopilot(self, mtype: str, msg: Any, now: float) -> None:
        if mtype == "LOCAL_POSITION_NED":
            if all(math.isfinite(float(getattr(msg, k))) for k in ("x", "y", "z", "vx", "vy", "vz")) \
                    and self.position.add(int(msg.time_boot_ms) * 1e-3, now):
                self.vehicle_z_m.append(float(msg.z))
                self.vehicle_vz_m_s.append(float(msg.vz))
        elif mtype == "ATTITUDE_QUATERNION":
            if all(math.isfinite(float(getattr(msg, k))) for k in ("q1", "q2", "q3", "q4")):
                self.attitude.add(int(msg.time_boot_ms) * 1e-3, now)
        elif mtype == "AUTOPILOT_VERSION":
            if self.autopilot_version is None:
                self.autopilot_version, self.autopilot_version_s = msg, now
        elif mtype == "COMMAND_ACK":
            self.acks_s.setdefault(int(msg.command), now)
        elif mtype == "PARAM_VALUE":
            pid = msg.param_id
            name = (pid.decode("ascii", "replace") if isinstance(pid, bytes) else str(pid)).rstrip("\x00")
            self.param_values_s.setdefault(name, now)

    def deck_since(self, wall_s: float) -> tuple[list[float], list[float], list[float]]:
        """``(sender times s, z m, vz m/s)`` of the deck samples that arrived at or after ``wall_s``."""
        keep = [i for i, a in enumerate(self.deck.arrival_s) if a >= wall_s]
        return ([self.deck.sender_s[i] for i in keep], [self.deck_z_m[i] for i in keep],
                [self.deck_vz_m_s[i] for i in keep])

    def vehicle_since(self, wall_s: float) -> tuple[list[float], list[float], list[float]]:
        """``(sender times s, z m, vz m/s)`` of the vehicle's LOCAL_POSITION_NED since ``wall_s``."""
        keep = [i for i, a in enumerate(self.position.arrival_s) if a >= wall_s]
        return ([self.position.sender_s[i] for i in keep], [self.vehicle_z_m[i] for i in keep],
                [self.vehicle_vz_m_s[i] for i in keep])


def _signed(msg: Any) -> int:
    """1 if the frame carries MAVLink 2's signed flag (checked against a key or not)."""
    buf = getattr(msg, "_msgbuf", None)
    if not buf or len(buf) < 3:
        return 0
    return int(buf[0] == MAVLINK2_MAGIC and bool(buf[2] & IFLAG_SIGNED))


def decode_version(word: int) -> str:
    """AUTOPILOT_VERSION.flight_sw_version: ``major.minor.patch`` and the FIRMWARE_VERSION_TYPE
    of the low byte (0 dev, 64 alpha, 128 beta, 192 rc, 255 official)."""
    w = int(word) & 0xFFFFFFFF
    kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(w & 0xFF, f"type {w & 0xFF}")
    return f"{(w >> 24) & 0xFF}.{(w >> 16) & 0xFF}.{(w >> 8) & 0xFF} {kind}"
