"""Section III.B: the noise-expanded ellipsoid, its sweep (Fig. 4), critical alpha, tight tau."""

import numpy as np
import pytest

from companion import ellipsoid as el
from gains import paper
from gains.noise import (
    critical_alpha,
    noise_expanded_ellipsoid,
    noise_sweep,
    tight_ellipsoid,
)
from gains.result import DesignInputError, InfeasibleDesign

U = paper.PAPER_U_MAX_M_S2


def test_lyapunov_solution_equals_the_sdp_of_section_iii_b(paper_design, paper_disturbances, paper_noise_bound):
    a = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    b = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0),
                                 method="sdp")
    assert a.solver == "lyapunov" and b.solver == "CLARABEL"
    np.testing.assert_allclose(a.p, b.p, rtol=1e-6)
    assert a.certificate.ok and b.certificate.ok


def test_noise_expands_the_ellipsoid(paper_design, paper_disturbances, paper_noise_bound):
    a = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    assert np.all(np.linalg.eigvalsh(a.p - paper_design.p) > 0)
    zero = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, [0.0, 0.0], (2.0, 2.0, 2.0))
    # The same analysis with E = 0 is smaller: the noise term (BKE)(BKE)^T / tau_4 expands P.
    assert np.all(np.linalg.eigvalsh(a.p - zero.p) > 0)


def test_structure_p12_is_minus_half_the_tau_sum_times_p11(paper_design, paper_disturbances, paper_noise_bound):
    """(1,1) entry of the LMI: 2 (P_12 + (sum tau / 2) P_11) = 0 at the minimal P."""
    a = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    assert a.p[0, 1] == pytest.approx(-3.0 * a.p[0, 0], rel=1e-10)
    assert paper_design.p[0, 1] == pytest.approx(-2.0 * paper_design.p[0, 0], rel=1e-5)


def test_tight_tau_beats_the_paper_tau(paper_design, paper_disturbances, paper_noise_bound):
    paper_form = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    tight = tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound)
    assert tight.certificate.ok
    assert tight.t < paper_form.t / 4.0  # several times smaller
    # tau proportional to |D_i| (|D_1|, |D_2|, |K E|), all along B
    norms = np.array([paper.PAPER_DELTA_SHIP_M_S2, paper.PAPER_DELTA_WIND_M_S2,
                      np.linalg.norm(paper_design.k_row * paper_noise_bound)])
    np.testing.assert_allclose(np.array(tight.taus) / sum(tight.taus), norms / norms.sum(), rtol=1e-6)
    # It is a minimum over tau: a grid of other tau does no better.
    rng = np.random.default_rng(5)
    limit = -2 * el.spectral_abscissa(el.closed_loop(paper_design.k))
    for _ in range(200):
        taus = tuple(rng.dirichlet([1, 1, 1]) * rng.uniform(0.05, 0.999) * limit)
        try:
            other = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, taus)
        except InfeasibleDesign:
            continue
        assert other.t >= tight.t * (1 - 1e-9)


def test_velocity_objective_gives_a_smaller_p22(paper_design, paper_disturbances, paper_noise_bound):
    lam = tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound)
    vel = tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, objective="velocity")
    assert vel.p[1, 1] <= lam.p[1, 1] * (1 + 1e-9)
    assert vel.objective == "velocity" and vel.t == pytest.approx(vel.p[1, 1])


def test_non_collinear_columns_are_refined_by_nelder_mead(paper_design):
    ds = [np.array([[0.0], [2.0]]), np.array([[0.3], [0.0]])]
    tight = tight_ellipsoid(paper_design.k, ds, None)
    assert tight.certificate.ok
    # better than the proportional split
    from gains.noise import _split
    limit = -2 * el.spectral_abscissa(el.closed_loop(paper_design.k))
    for beta in np.linspace(0.05, 0.95, 19) * limit:
        p = el.lyapunov_minimal_p(el.closed_loop(paper_design.k),
                                  el.disturbance_gramian(ds, _split(ds, beta)), beta)
        assert np.linalg.eigvalsh(p)[-1] >= tight.t * (1 - 1e-9)


def test_infeasible_analysis_is_explained(paper_design, paper_disturbances, paper_noise_bound):
    with pytest.raises(InfeasibleDesign, match="must be below"):
        noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (5.0, 5.0, 5.0))
    with pytest.raises(InfeasibleDesign, match="does not stabilise"):
        noise_expanded_ellipsoid([1.0, -2.0], paper_disturbances, paper_noise_bound, (1.0, 1.0, 1.0))
    with pytest.raises(DesignInputError, match="noise_bound"):
        noise_expanded_ellipsoid(paper_design.k, paper_disturbances, [0.1, -0.1], (1.0, 1.0, 1.0))
    with pytest.raises(DesignInputError, match="expected 3 values"):
        noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (1.0, 1.0))
    with pytest.raises(DesignInputError, match="objective"):
        tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, objective="volume")


def test_fig4_sweep_and_the_critical_alpha_is_the_papers(nominal_design, paper_disturbances, paper_noise_bound):
    """Fig. 4: the expanded ellipsoid is larger than the nominal one at every alpha and has a
    minimum; for the recovered bounds it sits at alpha = 2, the paper's choice (its "global
    minimum invariant ellipsoid")."""
    alphas = np.linspace(0.5, 5.0, 19)
    pts = noise_sweep(alphas, paper_disturbances, U, paper_noise_bound, design=nominal_design)
    lam_nom = np.array([p.lambda_nominal for p in pts])
    lam_noise = np.array([p.lambda_noise for p in pts])
    assert np.all(lam_noise > lam_nom)
    assert np.all(np.diff(lam_nom) < 0)
    i = int(np.argmin(lam_noise))
    assert 0 < i < len(alphas) - 1
    crit = critical_alpha(alphas, paper_disturbances, U, paper_noise_bound, design=nominal_design)
    assert crit.alpha == pytest.approx(2.0, abs=0.1)  # flat: lambda within 0.1 % on [1.9, 2.0]
    assert crit.noise.t <= lam_noise.min() * (1 + 1e-9)
    assert crit.nominal.alpha == crit.alpha


def test_sweep_reports_infeasible_points_without_raising(nominal_design, paper_disturbances, paper_noise_bound):
    pts = noise_sweep([1.0, 2.0], paper_disturbances, 3.0, paper_noise_bound, design=nominal_design)
    assert all(p.nominal is None and "smallest feasible" in p.error for p in pts)
    with pytest.raises(InfeasibleDesign, match="no alpha"):
        critical_alpha([1.0, 2.0], paper_disturbances, 3.0, paper_noise_bound, design=nominal_design)
