"""Beyond the paper: the outer search over K for the smallest certified noise-expanded ellipsoid."""

import numpy as np
import pytest

from companion import ellipsoid as el
from gains import paper
from gains.noise import noise_expanded_ellipsoid, tight_ellipsoid
from gains.optimize import nominal_control_certificate, optimize_gain
from gains.result import DesignInputError, InfeasibleDesign

U = paper.PAPER_U_MAX_M_S2


@pytest.fixture(scope="module")
def noise_optimal(paper_disturbances, paper_noise_bound):
    return optimize_gain(paper_disturbances, paper_noise_bound, U, objective="noise-optimal")


@pytest.fixture(scope="module")
def touchdown(paper_disturbances, paper_noise_bound):
    return optimize_gain(paper_disturbances, paper_noise_bound, U, objective="touchdown")


def test_noise_optimal_beats_the_papers_design(noise_optimal, paper_design, paper_disturbances, paper_noise_bound):
    p2 = noise_expanded_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    tight_paper_k = tight_ellipsoid(paper_design.k, paper_disturbances, paper_noise_bound)
    assert noise_optimal.value < tight_paper_k.t / 1.3  # smaller than the best certificate of the paper's K
    assert noise_optimal.value < p2.t / 6.0  # and than the paper's P2
    assert noise_optimal.noise_tight.certificate.ok


def test_noise_optimal_respects_the_papers_control_bound(noise_optimal, paper_disturbances):
    k = noise_optimal.k
    assert el.is_stabilising(k)
    nom = noise_optimal.nominal
    assert nom.u_max == U
    assert el.check_certificate(k, nom.p, paper_disturbances, nom.taus, u_max=U).ok
    assert np.sqrt(k @ nom.p @ k) <= U * (1 + 1e-6)


def test_noise_optimal_is_a_local_minimum(noise_optimal, paper_disturbances, paper_noise_bound):
    """No feasible neighbour (1 % steps in K) has a smaller certified ellipsoid."""
    k0 = noise_optimal.k
    for d in ([1.01, 1.0], [0.99, 1.0], [1.0, 1.01], [1.0, 0.99], [1.01, 1.01], [0.99, 0.99]):
        k = k0 * np.array(d)
        c = nominal_control_certificate(k, paper_disturbances)
        if np.sqrt(k @ c.p @ k) > U:
            continue
        assert tight_ellipsoid(k, paper_disturbances, paper_noise_bound).t >= noise_optimal.value * (1 - 1e-7)


def test_touchdown_objective_minimises_the_speed_bound(touchdown, noise_optimal):
    assert touchdown.noise_tight.objective == "velocity"
    assert touchdown.noise_tight.p[1, 1] <= noise_optimal.noise_tight.p[1, 1] * (1 + 1e-9)
    assert touchdown.value == pytest.approx(touchdown.noise_tight.p[1, 1])


def test_paper_form_analysis_of_the_optimized_gain(noise_optimal, paper_disturbances, paper_noise_bound):
    pf = noise_optimal.noise_paper
    assert pf.taus == (noise_optimal.alpha,) * 3
    assert pf.certificate.ok
    assert pf.t >= noise_optimal.value  # tau = alpha is never better than the tight tau


def test_no_control_bound_is_at_least_as_good(noise_optimal, paper_disturbances, paper_noise_bound):
    free = optimize_gain(paper_disturbances, paper_noise_bound, U, control_bound="none")
    assert free.value <= noise_optimal.value * (1 + 1e-6)


@pytest.mark.slow
def test_errors(paper_disturbances, paper_noise_bound):
    with pytest.raises(DesignInputError, match="objective"):
        optimize_gain(paper_disturbances, paper_noise_bound, U, objective="fastest")
    with pytest.raises(DesignInputError, match="control_bound"):
        optimize_gain(paper_disturbances, paper_noise_bound, U, control_bound="soft")
    with pytest.raises(DesignInputError, match="k0"):
        optimize_gain(paper_disturbances, paper_noise_bound, U, k0=[1.0, -1.0])
    # The search finds no gain that meets the measured-error control bound with the paper's u_max.
    with pytest.raises(InfeasibleDesign, match="noise control bound"):
        optimize_gain(paper_disturbances, paper_noise_bound, U, control_bound="noise")
