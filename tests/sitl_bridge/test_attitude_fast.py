"""The one-vehicle attitude law written out per axis (ScalarAttitudeController.moments) is
bit-equal to the loop over the axes it replaced (kept here as the reference), with and without
the integral frozen, through rate saturation and the anti-windup clamp."""

import math

import numpy as np
import pytest

from companion.frames import quat_from_euler
from companion.params import load_vehicle
from sitl_bridge import flight_control as FC

P = load_vehicle()
DT = 1e-3


def _reference_moments(c: FC.ScalarAttitudeController, ig: list[float], q0: float, q1: float, q2: float,
                       q3: float, w0: float, w1: float, w2: float, freeze: bool) -> tuple[float, float, float]:
    """The loop form of the law (the previous ScalarAttitudeController.moments)."""
    e = c._e
    s = 0.0
    v = [0.0, 0.0, 0.0]
    for i in range(4):
        row = e[i]
        qi = ((row[0] * q0 + row[1] * q1) + row[2] * q2) + row[3] * q3
        if i == 0:
            s = 1.0 if qi > 0.0 else (-1.0 if qi < 0.0 else 0.0)
        else:
            v[i - 1] = qi
    k2, ff, rmax, jkr, jki, lim = c._k2, c._ff, c._rmax, c._jkr, c._jki_dt, c._ilim
    out = [0.0, 0.0, 0.0]
    w = (w0, w1, w2)
    for a in range(3):
        r = s * k2[a] * v[a] + ff[a]
        if r > rmax[a]:
            r = rmax[a]
        elif r < -rmax[a]:
            r = -rmax[a]
        err = r - w[a]
        if not freeze:
            i_new = ig[a] + err * jki[a]
            ig[a] = lim[a] if i_new > lim[a] else (-lim[a] if i_new < -lim[a] else i_new)
        out[a] = err * jkr[a] + ig[a]
    return out[0], out[1], out[2]


@pytest.mark.parametrize("scale", [0.05, 1.0, 20.0])  # small errors, typical, saturated rates
def test_unrolled_moments_equal_the_loop_bit_for_bit(scale):
    rng = np.random.default_rng(11)
    c = FC.ScalarAttitudeController(P, DT)
    ref_ig = [0.0, 0.0, 0.0]
    clamped = 0
    for k in range(3000):
        if k % 300 == 0:
            q_sp = quat_from_euler(*(rng.normal(size=3) * 0.5))
            ff = tuple(rng.normal(size=3) * scale * 0.1)
            c.prepare(FC.InnerSetpoint.make(1, q_sp, ff, thrust_n=10.0))
        q = rng.normal(size=4) * [4, scale, scale, scale]
        if k % 97 == 0:
            q[:] = np.asarray(q_sp)  # exactly on the setpoint: the sign of q_err,0 and zeros
        q /= np.linalg.norm(q)
        w = (rng.normal(size=3) * scale).tolist()
        freeze = k % 7 == 3
        want = _reference_moments(c, ref_ig, *q.tolist(), *w, freeze)
        got = c.moments(*q.tolist(), *w, freeze=freeze)
        assert got == want  # == on floats: bit-equal (no NaN here)
        assert c.integral_n_m == ref_ig
        clamped += any(abs(v) == lim for v, lim in zip(ref_ig, c._ilim, strict=True))
    assert clamped > 0 or scale < 20.0  # the anti-windup clamp was exercised


def test_unrolled_moments_keep_nan_like_the_loop():
    c = FC.ScalarAttitudeController(P, DT)
    ig = [0.0, 0.0, 0.0]
    want = _reference_moments(c, ig, 1.0, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0, False)
    got = c.moments(1.0, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0)
    assert [math.isnan(v) for v in got] == [math.isnan(v) for v in want]
    assert [math.isnan(v) for v in c.integral_n_m] == [math.isnan(v) for v in ig]
