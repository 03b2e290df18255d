"""The paper's Section IV.B numbers: K, P1 and P2 reproduced, and the recovery of its inputs."""

import math

import numpy as np
import pytest

from gains import paper
from gains.noise import noise_expanded_ellipsoid, tight_ellipsoid


def third_figure_unit(x: float) -> float:
    """One unit in the third significant figure of ``x`` (0.001 for 0.5296, 0.1 for -22.3)."""
    return 10.0 ** (math.floor(math.log10(abs(x))) - 2)


def _assert_three_figures(ours, printed):
    """Each value within one unit of the third significant figure of the printed value.

    (No single pair (Delta, u_max) rounds every one of the eight printed numbers exactly: the
    printed K, P1 and P2 disagree with each other by about 0.1 %, see docs/reproduction.md.)
    """
    for o, p in zip(np.ravel(ours), np.ravel(printed), strict=True):
        assert abs(o - p) <= third_figure_unit(p), (o, p)


def test_k_and_p1_reproduced(paper_design):
    _assert_three_figures(paper_design.k_row, paper.PAPER_K)
    _assert_three_figures(paper_design.p, paper.PAPER_P1)
    assert paper_design.k_row == pytest.approx(paper.PAPER_K, rel=2e-3)
    np.testing.assert_allclose(paper_design.p, paper.PAPER_P1, rtol=2e-3)


def test_p2_reproduced(paper_design, paper_disturbances, paper_noise_bound):
    p2 = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    _assert_three_figures(p2.p, paper.PAPER_P2)
    np.testing.assert_allclose(p2.p, paper.PAPER_P2, rtol=2e-3)


def test_printed_matrices_are_p_not_its_inverse(paper_design):
    """Structure of every optimum (P_12 = -alpha P_11, P2_12 = -(3 alpha / 2) P2_11), the
    noise expansion P2 > P1, and the paper's 3 N s all hold for the printed numbers read as P."""
    p1, p2 = np.array(paper.PAPER_P1), np.array(paper.PAPER_P2)
    assert p1[0, 1] == pytest.approx(-2.0 * p1[0, 0], rel=2e-3)
    assert p2[0, 1] == pytest.approx(-3.0 * p2[0, 0], rel=1e-4)
    q1, q2 = np.linalg.inv(p1), np.linalg.inv(p2)
    assert abs(q1[0, 1] / q1[0, 0] + 2.0) > 0.5 and abs(q2[0, 1] / q2[0, 0] + 3.0) > 0.5
    assert np.all(np.linalg.eigvalsh(p2 - p1) > 0)
    assert paper.PAPER_MASS_KG * math.sqrt(p2[1, 1]) == pytest.approx(3.0, abs=0.15)
    assert paper.PAPER_MASS_KG * math.sqrt(q2[1, 1]) < 1.1


def test_touchdown_impulse_bounds(paper_design, paper_disturbances, paper_noise_bound):
    p2 = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    impulse_paper_form = paper.PAPER_MASS_KG * math.sqrt(p2.p[1, 1])
    assert impulse_paper_form == pytest.approx(3.12, abs=0.01)  # the paper's "about 3 N s"
    tight = tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, objective="velocity")
    assert paper.PAPER_MASS_KG * math.sqrt(tight.p[1, 1]) < 0.5 * impulse_paper_form


@pytest.mark.slow
def test_recovery_of_delta_and_u_max():
    rec = paper.recover_paper_bounds()
    assert rec.delta_m_s2 == pytest.approx(paper.PAPER_DELTA_M_S2, rel=2e-4)
    assert rec.u_max_m_s2 == pytest.approx(paper.PAPER_U_MAX_M_S2, rel=2e-4)
    assert rec.delta_ship_m_s2 == pytest.approx(paper.PAPER_DELTA_SHIP_M_S2, rel=2e-4)
    assert rec.delta_wind_m_s2 == pytest.approx(0.084)
    assert rec.ratio == pytest.approx(2.0422, abs=2e-4)
    assert rec.max_relative_deviation < 2e-3
    # The two-stage estimate (K -> ratio, P1 -> scale) is already close.
    assert rec.stage1_ratio == pytest.approx(rec.ratio, abs=5e-4)
    assert rec.stage2_delta_m_s2 == pytest.approx(rec.delta_m_s2, rel=1e-3)


def test_recovery_finds_known_inputs_of_a_synthetic_design(nominal_design, monkeypatch):
    """Oracle: print a design of known inputs to 4 digits and recover them."""
    truth_ratio, truth_delta = 2.3, 1.7
    vals = paper.reproduce(truth_ratio, truth_delta**2, design=nominal_design)
    k = tuple(np.round(vals[:2], 2))
    p1 = ((vals[2], vals[3]), (vals[3], vals[4]))
    monkeypatch.setattr(paper, "PAPER_K", k)
    monkeypatch.setattr(paper, "PAPER_P1", tuple(tuple(float(f"{x:.4g}") for x in r) for r in p1))
    rec = paper.recover_paper_bounds(joint=False)
    assert rec.ratio == pytest.approx(truth_ratio, rel=1e-3)
    assert rec.delta_m_s2 == pytest.approx(truth_delta, rel=1e-3)
