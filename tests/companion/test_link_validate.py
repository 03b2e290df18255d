"""The deck ODOMETRY validator (companion.link.validate.parse_odometry) against its reference.

The validator runs at every frame and checks its components written out (issue 15 item 4); the
oracle here is the list form it replaced (``_finite`` and ``_max_abs`` on each vector), run on
seeded random messages with NaN, infinities, implausible positions, speeds and rates, and
quaternions off unit length: the same rejection reason, or the same sample, bit for bit.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from companion.link.validate import (
    MAX_POSITION_M,
    MAX_RATE_RAD_S,
    MAX_SPEED_M_S,
    QUAT_NORM_TOLERANCE,
    Rejected,
    parse_odometry,
)

SPECIAL = [math.nan, math.inf, -math.inf, 2.0 * MAX_POSITION_M, -2.0 * MAX_SPEED_M_S, 2.0 * MAX_RATE_RAD_S, 0.0]


def reference(msg: Any, now: float, tel: float) -> tuple[str, tuple[np.ndarray, ...] | None]:
    """The list form: each vector through float(), its sum's finiteness, max(abs())."""
    if int(msg.frame_id) != 1 or int(msg.child_frame_id) != 1:
        return "bad_frame", None
    if int(msg.quality) <= 0:
        return "quality_zero", None

    def finite(vals: Any) -> list[float]:
        out = [float(v) for v in vals]
        if not math.isfinite(sum(out)):
            raise Rejected("not_finite")
        return out

    try:
        p, v, q = finite((msg.x, msg.y, msg.z)), finite((msg.vx, msg.vy, msg.vz)), finite(msg.q)
    except Rejected as r:
        return str(r), None
    if max(abs(c) for c in p) > MAX_POSITION_M or max(abs(c) for c in v) > MAX_SPEED_M_S:
        return "out_of_range", None
    n = math.sqrt(sum(c * c for c in q))
    qn = [c / n for c in q] if abs(n - 1.0) <= QUAT_NORM_TOLERANCE else [1.0, 0.0, 0.0, 0.0]
    w = [float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)]
    ok = math.isfinite(sum(w)) and max(abs(c) for c in w) <= MAX_RATE_RAD_S
    return "", (np.array(p), np.array(v), np.array(qn), np.array(w) if ok else np.zeros(3))


def message(rng: np.random.Generator) -> SimpleNamespace:
    def value(scale: float) -> float:
        return float(SPECIAL[rng.integers(len(SPECIAL))]) if rng.random() < 0.08 else float(rng.normal() * scale)

    q = rng.normal(size=4)
    q = q / np.linalg.norm(q) * (1.0 + (rng.random() - 0.5) * 0.2)  # within and beyond the tolerance
    return SimpleNamespace(frame_id=1 if rng.random() < 0.97 else 8, child_frame_id=1,
                           quality=int(rng.integers(-1, 101)), time_usec=int(rng.integers(0, 2**40)),
                           x=value(50.0), y=value(50.0), z=value(5.0), vx=value(3.0), vy=value(3.0), vz=value(1.0),
                           q=[value(1.0) if rng.random() < 0.05 else float(c) for c in q],
                           rollspeed=value(0.3), pitchspeed=value(0.3), yawspeed=value(0.3))


@pytest.mark.parametrize("seed", range(2))
def test_parse_odometry_equals_the_list_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    outcomes: set[str] = set()
    for _ in range(3000):
        msg = message(rng)
        why, want = reference(msg, 1.5, 2.5)
        try:
            s = parse_odometry(msg, 1.5, 2.5)
        except Rejected as r:
            assert str(r) == why and want is None
            outcomes.add(why)
            continue
        assert want is not None and why == ""
        for got, exp in zip((s.pos_ned_m, s.vel_ned_m_s, s.q_ned_to_frd, s.rates_frd_rad_s), want, strict=True):
            assert got.dtype == exp.dtype and got.shape == exp.shape
            assert np.array_equal(got, exp, equal_nan=True)
        assert (s.time_usec, s.quality, s.rx_wall_s, s.rx_telemetry_s) == (msg.time_usec, msg.quality, 1.5, 2.5)
        outcomes.add("ok")
    # every branch was exercised
    assert outcomes >= {"ok", "not_finite", "out_of_range", "quality_zero", "bad_frame"}
