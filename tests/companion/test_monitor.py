"""The ellipsoid monitor against companion.ellipsoid (oracle) and eq. 28."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from companion import ellipsoid
from companion.control.monitor import EllipsoidMonitor
from companion.gainfile import default_gain_file_path, load_gain_file

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import PAPER_P1, PAPER_P2  # noqa: E402


def test_v_matches_oracle_for_both_ellipsoids():
    mon = EllipsoidMonitor(PAPER_P1, PAPER_P2, 2.0)
    e = np.random.default_rng(0).normal(size=(100, 2)) * [0.5, 1.5]
    s = mon.evaluate(e[:, 0], e[:, 1])
    np.testing.assert_allclose(s.v_nominal, ellipsoid.lyapunov_value(PAPER_P1, e), rtol=1e-12)
    np.testing.assert_allclose(s.v_noise, ellipsoid.lyapunov_value(PAPER_P2, e), rtol=1e-12)
    np.testing.assert_array_equal(s.inside_noise, s.v_noise <= 1.0)


def test_boundary_points_have_v_one():
    mon = EllipsoidMonitor(PAPER_P1, PAPER_P2, 2.0)
    # e = P^(1/2) (cos a, sin a) lies on {e^T P^-1 e = 1}
    w, v = np.linalg.eigh(PAPER_P2)
    a = np.linspace(0, 2 * np.pi, 37)
    pts = (v @ np.diag(np.sqrt(w)) @ np.stack([np.cos(a), np.sin(a)])).T
    s = mon.evaluate(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(s.v_noise, 1.0, rtol=1e-10)
    # the largest |e2| on the ellipsoid is sqrt(P[1, 1]): the touchdown-speed bound
    assert np.max(np.abs(pts[:, 1])) <= math.sqrt(PAPER_P2[1, 1]) + 1e-9


def test_attraction_time_eq28():
    mon = EllipsoidMonitor(PAPER_P1, PAPER_P2, 2.0, sigma=1.05)
    e0 = np.array([1.0, 0.0])
    v0 = float(ellipsoid.lyapunov_value(PAPER_P2, e0))
    assert v0 > 1.05
    assert float(mon.attraction_time_s(e0)) == pytest.approx(math.log((v0 - 1) / 0.05) / 2.0)
    assert float(mon.attraction_time_s(np.array([0.0, 0.0]))) == 0.0
    t = mon.attraction_time_s(np.array([[2.0, 0.0], [0.1, 0.1]]))
    assert t.shape == (2,) and t[0] > 0 and t[1] == 0


def test_from_the_paper_gain_file():
    g = load_gain_file(default_gain_file_path())
    mon = EllipsoidMonitor.from_gains(g)
    assert mon.rate_1_s == pytest.approx(2.0)
    assert float(mon.evaluate(0.0, 0.0).v_noise) == 0.0
    with pytest.raises(ValueError):
        EllipsoidMonitor(PAPER_P1, PAPER_P2, 0.0)
