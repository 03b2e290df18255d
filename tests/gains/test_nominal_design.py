"""The SDP of eqs. 24 + 27: preserved optimality, infeasibility, malformed inputs, solvers."""

import numpy as np
import pytest

from companion import ellipsoid as el
from companion.errors import ConfigError
from gains import paper
from gains.design import (
    NominalDesign,
    design_heave,
    heave_disturbances,
    parse_sweep,
    sweep_alpha,
    sweep_taus,
)
from gains.result import DesignInputError, InfeasibleDesign, SynthesisError

U = paper.PAPER_U_MAX_M_S2


def test_result_carries_a_rechecked_certificate(paper_design):
    r = paper_design
    assert r.status == "optimal" and r.solver == "CLARABEL"
    assert r.certificate.ok
    assert set(r.certificate.residuals) >= {"invariance LMI", "control bound LMI", "P positive definite"}
    assert r.taus == (2.0, 2.0) and r.alpha == 2.0 and r.u_max == U
    assert np.all(r.closed_loop_eigenvalues.real < 0)
    np.testing.assert_allclose(np.sort(r.closed_loop_eigenvalues.real),
                               np.sort(np.linalg.eigvals(el.closed_loop(r.k)).real))
    assert r.t == pytest.approx(r.lambda_max, rel=1e-6)
    # Control bound eq. 25-27: max |K e| on the ellipsoid does not exceed u_max.
    assert np.sqrt(r.k_row @ r.p @ r.k_row) <= U * (1 + 1e-6)
    # Eq. 28 at the certified rate tau_1 = tau_2 + tau_3.
    e0 = 3.0 * el.component_bounds(r.p)[0] * np.array([1.0, 0.0])
    v0 = float(el.lyapunov_value(r.p, e0))
    assert r.attraction_time_s(e0) == pytest.approx(np.log((v0 - 1) / 0.05) / 4.0)


@pytest.mark.parametrize("gamma", [0.25, 9.0])
def test_preserved_optimality_section_iii_a_1(gamma, nominal_design, paper_design, paper_disturbances):
    """D -> sqrt(gamma) D and u_max -> sqrt(gamma) u_max give the same K and gamma P."""
    s = np.sqrt(gamma)
    r = nominal_design.solve([s * d for d in paper_disturbances], (2.0, 2.0), s * U)
    np.testing.assert_allclose(r.k, paper_design.k, rtol=2e-4)
    np.testing.assert_allclose(r.p, gamma * paper_design.p, rtol=1e-3, atol=1e-6 * gamma)
    assert r.t == pytest.approx(gamma * paper_design.t, rel=1e-5)


def test_only_the_ratio_u_max_over_delta_sets_k_at_equal_tau(nominal_design):
    """With tau_2 = tau_3 only Delta_1^2 + Delta_2^2 enters eq. 24.

    The optimum of ``lambda_max`` is flat along one direction of ``P`` (perturbing the
    objective by 1e-2 P_11 moves P_11 by 3e-4 relative and t by 1e-9), so solutions of
    equivalent problems agree to about 1e-3 in P and 1e-4 in K."""
    a = nominal_design.solve(heave_disturbances(3.0, 0.0), (2.0, 2.0), 6.2)
    b = nominal_design.solve(heave_disturbances(3.0 / np.sqrt(2), 3.0 / np.sqrt(2)), (2.0, 2.0), 6.2)
    np.testing.assert_allclose(a.k, b.k, rtol=2e-4)
    np.testing.assert_allclose(a.p, b.p, rtol=1e-3, atol=1e-9)
    assert a.t == pytest.approx(b.t, rel=1e-5)


def test_larger_alpha_smaller_ellipsoid_higher_gain(nominal_design, paper_disturbances):
    """The trend of the paper's Fig. 2."""
    pts = sweep_alpha([0.5, 1.0, 2.0, 4.0], paper_disturbances, 9.0, design=nominal_design)
    lam = [pt.result.lambda_max for pt in pts]
    k1 = [pt.result.k_row[0] for pt in pts]
    assert all(x > y for x, y in zip(lam, lam[1:], strict=False))
    assert all(x > y for x, y in zip(k1, k1[1:], strict=False))  # K1 more negative


def test_infeasible_design_reports_the_smallest_feasible_u_max(nominal_design, paper_disturbances):
    with pytest.raises(InfeasibleDesign) as info:
        nominal_design.solve(paper_disturbances, (2.0, 2.0), 4.0)
    err = info.value
    assert "\n" not in str(err)
    assert "u_max_m_s2=4 is below the smallest feasible" in str(err)
    u_min = err.min_feasible_u_max_m_s2
    # At equal tau the bound is 2 sqrt(Delta_1^2 + Delta_2^2), whatever alpha.
    delta = np.hypot(paper.PAPER_DELTA_SHIP_M_S2, paper.PAPER_DELTA_WIND_M_S2)
    assert u_min == pytest.approx(2.0 * delta, rel=1e-5)
    assert nominal_design.min_feasible_u_max(paper_disturbances, (0.5, 0.5)) == pytest.approx(u_min, rel=1e-5)
    # ... and it is the boundary: just above is feasible, just below is not.
    assert nominal_design.solve(paper_disturbances, (2.0, 2.0), 1.002 * u_min).certificate.ok
    with pytest.raises(InfeasibleDesign):
        nominal_design.solve(paper_disturbances, (2.0, 2.0), 0.998 * u_min)


def test_min_feasible_u_max_scales_linearly_with_the_disturbances(nominal_design):
    a = nominal_design.min_feasible_u_max(heave_disturbances(1.0, 0.5), (1.0, 3.0))
    b = nominal_design.min_feasible_u_max(heave_disturbances(4.0, 2.0), (1.0, 3.0))
    assert b == pytest.approx(4.0 * a, rel=1e-5)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(delta_ship_m_s2=-1.0, delta_wind_m_s2=0.1, u_max_m_s2=6.0), "delta_ship_m_s2=-1.0"),
        (dict(delta_ship_m_s2=0.0, delta_wind_m_s2=0.0, u_max_m_s2=6.0), "at least one"),
        (dict(delta_ship_m_s2=float("nan"), delta_wind_m_s2=0.1, u_max_m_s2=6.0), "finite"),
        (dict(delta_ship_m_s2=1.0, delta_wind_m_s2=0.1, u_max_m_s2=0.0), "u_max_m_s2=0.0"),
        (dict(delta_ship_m_s2=1.0, delta_wind_m_s2=0.1, u_max_m_s2="fast"), "u_max_m_s2='fast'"),
    ],
)
def test_malformed_inputs_raise_typed_one_line_errors(kwargs, match):
    with pytest.raises(DesignInputError, match=match) as info:
        design_heave(2.0, **kwargs)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


def test_malformed_tau_and_disturbances(nominal_design, paper_disturbances):
    with pytest.raises(DesignInputError, match="expected 2 values"):
        nominal_design.solve(paper_disturbances, (2.0,), U)
    with pytest.raises(DesignInputError, match="finite numbers > 0"):
        nominal_design.solve(paper_disturbances, (2.0, -1.0), U)
    with pytest.raises(DesignInputError, match="shape"):
        nominal_design.solve([np.zeros((3, 1))], (2.0,), U)
    with pytest.raises(DesignInputError, match="at least one disturbance"):
        nominal_design.solve([], (), U)
    with pytest.raises(DesignInputError, match="alpha"):
        design_heave(-2.0, delta_ship_m_s2=1.0, delta_wind_m_s2=0.0, u_max_m_s2=5.0)
    with pytest.raises(DesignInputError, match="solver"):
        NominalDesign(solver="NOPE")


def test_problem_is_dpp_and_built_once(paper_disturbances):
    d = NominalDesign()
    d.solve(paper_disturbances, (1.0, 1.0), U)
    built = d._problem
    assert built.is_dpp()
    d.solve(paper_disturbances, (3.0, 3.0), U)
    assert d._problem is built


def test_scs_gives_the_same_design(paper_design, paper_disturbances):
    r = NominalDesign(solver="SCS", fallback=None).solve(paper_disturbances, (2.0, 2.0), U)
    assert r.solver == "SCS"
    np.testing.assert_allclose(r.k, paper_design.k, rtol=2e-3)


def test_non_optimal_status_raises_not_a_gain(paper_disturbances, monkeypatch):
    d = NominalDesign(fallback=None)
    monkeypatch.setattr(d, "_run", lambda problem: ("optimal_inaccurate", "CLARABEL"))
    with pytest.raises(SynthesisError, match="not solved to optimality") as info:
        d.solve(paper_disturbances, (2.0, 2.0), U)
    assert not isinstance(info.value, InfeasibleDesign)


def test_three_disturbances_with_independent_tau(nominal_design):
    """The generalisation to any number of disturbances: a third one, off the B direction."""
    ds = heave_disturbances(2.0, 0.1) + [np.array([[0.05], [0.0]])]
    r = nominal_design.solve(ds, (1.5, 0.3, 0.8), 8.0)
    assert r.certificate.ok and len(r.taus) == 3
    assert el.check_certificate(r.k, r.p, ds, r.taus, u_max=8.0).ok


def test_independent_tau_sweep_records_infeasible_points(nominal_design, paper_disturbances):
    pts = sweep_taus([(2.0, 2.0), (1.0, 3.0), (2.0, 2.0)], paper_disturbances, 6.2, design=nominal_design)
    assert pts[0].result is not None and pts[2].result is not None
    np.testing.assert_allclose(pts[0].result.k, pts[2].result.k)
    pts_bad = sweep_taus([(2.0, 2.0)], paper_disturbances, 1.0, design=nominal_design)
    assert pts_bad[0].result is None and "smallest feasible" in pts_bad[0].error


def test_parse_sweep():
    assert parse_sweep("0.5:2:4").tolist() == [0.5, 1.0, 1.5, 2.0]
    for bad in ("1:2", "a:b:c", "2:1:5", "0:1:5", "1:2:0"):
        with pytest.raises(DesignInputError, match="sweep="):
            parse_sweep(bad)
