"""Shared fixtures of the gain-synthesis tests: the paper's recovered inputs and one design."""

import numpy as np
import pytest

pytest.importorskip("cvxpy")

from gains import paper  # noqa: E402
from gains.design import NominalDesign, heave_disturbances  # noqa: E402


@pytest.fixture(scope="session")
def paper_disturbances():
    return heave_disturbances(paper.PAPER_DELTA_SHIP_M_S2, paper.PAPER_DELTA_WIND_M_S2)


@pytest.fixture(scope="session")
def nominal_design():
    return NominalDesign()


@pytest.fixture(scope="session")
def paper_design(nominal_design, paper_disturbances):
    """The Section IV.B design: alpha = tau_2 = tau_3 = 2 with the recovered bounds."""
    return nominal_design.solve(paper_disturbances, (2.0, 2.0), paper.PAPER_U_MAX_M_S2, alpha=2.0)


@pytest.fixture(scope="session")
def paper_noise_bound():
    return np.array(paper.PAPER_NOISE_BOUND)

