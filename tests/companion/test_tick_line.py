"""The tick's line of ticks.csv written straight (companion.daemon_record.tick_line, issue 15 item 4).

Oracle: the reference, the row by column name (``tick_row``) formatted by
``TickRecorder.format_row``: the same text for random ticks (with and without the law's command,
reference, attitude and deck; NaN, infinities, numpy scalars and 0-d arrays among the values;
idle ticks), and the file the recorder writes is that text, row after row.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from companion import frames
from companion.daemon_record import record_tick, tick_line, tick_row
from companion.link import AttitudeSample, DeckSample, PositionSample
from companion.logs import TICK_FIELDS, RunLogs, TickRecorder


def _value(rng: np.random.Generator) -> object:
    v = float(rng.normal() * 10.0 ** int(rng.integers(-4, 5)))
    r = rng.random()
    if r < 0.05:
        v = math.nan
    elif r < 0.08:
        v = math.inf * (1 if rng.random() < 0.5 else -1)
    kind = rng.integers(0, 3)
    return v if kind == 0 else (np.float64(v) if kind == 1 else np.array(v))


def _vec(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.array([float(_value(rng)) for _ in range(n)])


def _tick(rng: np.random.Generator) -> tuple:
    q = frames.quat_from_euler(rng.normal() * 0.2, rng.normal() * 0.2, rng.normal())
    att = AttitudeSample(40, np.asarray(q), rng.normal(size=3), 1.0) if rng.random() < 0.9 else None
    deck = DeckSample(1000, _vec(rng, 3), _vec(rng, 3), np.array([1.0, 0, 0, 0]), 100, 1.0, 0.5) \
        if rng.random() < 0.9 else None
    age = float(rng.choice([0.0, 0.02, math.inf, float(rng.random())]))
    link = SimpleNamespace(attitude=att, deck=deck, deck_age_s=lambda: age)
    pos = PositionSample(int(rng.integers(0, 2**32)), _vec(rng, 3), _vec(rng, 3), 1.0)
    cmd = None
    if rng.random() < 0.85:
        cmd = SimpleNamespace(**{k: _value(rng) for k in (
            "deck_m", "e1_m", "e2_m_s", "v_nominal", "v_noise", "u_m_s2", "thrust_n", "thrust",
            "roll_sp_rad", "pitch_sp_rad")}, q_ned_to_frd=_vec(rng, 4), body_rates_frd_rad_s=_vec(rng, 3),
            lateral_error_ned_m=_vec(rng, 2), wind_estimate_ned_m_s2=_vec(rng, 2),
            **{k: (np.bool_(rng.random() < 0.3) if rng.random() < 0.5 else bool(rng.random() < 0.3))
               for k in ("tilt_limited", "thrust_saturated", "thrust_clipped")})
    ref = SimpleNamespace(height_m=_value(rng), height_rate_m_s=_value(rng), height_accel_m_s2=_value(rng)) \
        if rng.random() < 0.8 else None
    yaw = None if rng.random() < 0.2 else float(rng.normal())
    return (link, pos.time_s, pos, cmd, bool(rng.random() < 0.8), float(rng.choice([math.nan, rng.random() * 900])),
            str(rng.choice(["TRACK", "DESCEND", "TOUCHDOWN"])), int(rng.integers(0, 3)), bool(rng.random() < 0.2),
            ref, yaw)


def test_the_line_is_the_reference_rows_text():
    rng = np.random.default_rng(15)
    rec = TickRecorder("unused.csv")
    for _ in range(400):
        args = _tick(rng)
        line = tick_line(*args)
        assert line == rec.format_row(tick_row(*args))
        assert line.count(",") == len(TICK_FIELDS) - 1


@pytest.mark.parametrize("seed", [1, 2])
def test_the_file_holds_the_reference_rows(tmp_path, seed):
    rng = np.random.default_rng(seed)
    logs = RunLogs(tmp_path).open()
    rec = TickRecorder("unused.csv")
    want = [",".join(TICK_FIELDS) + "\n"]
    for _ in range(100):
        args = _tick(rng)
        record_tick(logs, *args)
        want.append(rec.format_row(tick_row(*args)))
    logs.close()
    assert (tmp_path / "ticks.csv").read_text(encoding="utf-8") == "".join(want)
