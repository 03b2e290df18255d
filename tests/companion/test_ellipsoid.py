"""companion.ellipsoid against oracles: scipy's Lyapunov solver, closed forms, shrunk ellipsoids."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from companion import ellipsoid as el

K_PAPER = np.array([-22.3, -9.5])


def test_plant_matrices_are_eq_10():
    assert el.A_HEAVE.tolist() == [[0.0, 1.0], [0.0, 0.0]]
    assert el.B_HEAVE.tolist() == [[0.0], [1.0]]
    d1, d2 = el.heave_disturbances(3.0, 0.084)
    assert d1.ravel().tolist() == [0.0, -3.0]
    assert d2.ravel().tolist() == [0.0, 0.084]


def test_noise_input_matrix_is_bke():
    g = el.noise_input_matrix(K_PAPER, [0.141, 0.2])
    assert g.shape == (2, 2)
    np.testing.assert_allclose(g, [[0.0, 0.0], [-22.3 * 0.141, -9.5 * 0.2]])


def test_closed_loop_and_stability():
    assert el.is_stabilising(K_PAPER)
    assert not el.is_stabilising([1.0, -2.0])
    assert not el.is_stabilising([-1.0, 0.0])  # marginal: eigenvalues on the axis
    np.testing.assert_allclose(el.closed_loop(K_PAPER), [[0.0, 1.0], [-22.3, -9.5]])


def test_lyapunov_value_batches():
    p = np.array([[2.0, 0.3], [0.3, 0.5]])
    e = np.random.default_rng(1).normal(size=(4, 3, 2))
    v = el.lyapunov_value(p, e)
    assert v.shape == (4, 3)
    q = np.linalg.inv(p)
    assert v[2, 1] == pytest.approx(e[2, 1] @ q @ e[2, 1])


def test_attraction_time_eq_28():
    p = np.diag([1.0, 4.0])
    e0 = np.array([[3.0, 0.0], [0.5, 0.0]])  # V0 = 9 and 0.25
    t = el.attraction_time_s(p, e0, rate_1_s=4.0, sigma=1.05)
    assert t[0] == pytest.approx(np.log((9.0 - 1.0) / 0.05) / 4.0)
    assert t[1] == 0.0
    # The bound is met by the worst case V - 1 = (V0 - 1) exp(-rate t).
    assert 1.0 + 8.0 * np.exp(-4.0 * t[0]) == pytest.approx(1.05)
    with pytest.raises(ValueError):
        el.attraction_time_s(p, e0, rate_1_s=4.0, sigma=1.0)


def test_lyapunov_minimal_p_matches_scipy_and_is_minimal():
    a_cl = el.closed_loop(K_PAPER)
    w = np.array([[0.0, 0.0], [0.0, 4.5]])
    beta = 4.0
    p = el.lyapunov_minimal_p(a_cl, w, beta)
    f = a_cl + 0.5 * beta * np.eye(2)
    np.testing.assert_allclose(p, solve_continuous_lyapunov(f, -w), rtol=1e-12, atol=1e-15)
    # The LMI holds with equality, and any larger P satisfies it while smaller ones do not.
    m = el.invariance_lmi(a_cl, p, [np.array([[0.0], [np.sqrt(4.5 * beta)]])], [beta])
    assert np.max(np.abs(m)) < 1e-12
    m_small = el.invariance_lmi(a_cl, 0.95 * p, [np.array([[0.0], [np.sqrt(4.5 * beta)]])], [beta])
    assert np.max(np.linalg.eigvalsh(m_small)) > 0


def test_lyapunov_minimal_p_rejects_too_large_beta():
    a_cl = el.closed_loop(K_PAPER)  # slowest eigenvalue about -1.9... -> bound -2 Re
    limit = -2.0 * el.spectral_abscissa(a_cl)
    with pytest.raises(ValueError, match="must be below"):
        el.lyapunov_minimal_p(a_cl, np.eye(2), limit * 1.01)


def test_check_certificate_accepts_the_minimal_p_and_rejects_a_shrunk_one():
    ds = el.heave_disturbances(3.0, 0.084)
    taus = (2.0, 2.0)
    a_cl = el.closed_loop(K_PAPER)
    p = el.lyapunov_minimal_p(a_cl, el.disturbance_gramian(ds, taus), sum(taus))
    good = el.check_certificate(K_PAPER, p, ds, taus)
    assert good.ok, good.residuals
    bad = el.check_certificate(K_PAPER, 0.99 * p, ds, taus)
    assert not bad.ok
    assert bad.failures == ["invariance LMI"]
    assert "invariance LMI residual" in bad.describe_failure()


def test_check_certificate_control_bound_eq_27():
    ds = el.heave_disturbances(3.0, 0.084)
    taus = (2.0, 2.0)
    p = el.lyapunov_minimal_p(el.closed_loop(K_PAPER), el.disturbance_gramian(ds, taus), 4.0)
    u_needed = float(np.sqrt(K_PAPER @ p @ K_PAPER))  # max |K e| on the ellipsoid
    assert el.check_certificate(K_PAPER, p, ds, taus, u_max=u_needed * 1.001).ok
    c = el.check_certificate(K_PAPER, p, ds, taus, u_max=u_needed * 0.99)
    assert c.failures == ["control bound LMI"]


def test_check_certificate_rejects_indefinite_and_asymmetric_p():
    ds = el.heave_disturbances(3.0, 0.0)
    c = el.check_certificate(K_PAPER, np.array([[1.0, 0.0], [0.0, -1.0]]), ds, (1.0, 1.0))
    assert "P positive definite" in c.failures
    c = el.check_certificate(K_PAPER, np.array([[1.0, 0.5], [0.0, 1.0]]), ds, (1.0, 1.0))
    assert "P symmetric" in c.failures


def test_component_bounds_are_the_extremes_of_the_ellipsoid():
    p = np.array([[0.5296, -1.5888], [-1.5888, 6.2453]])
    th = np.linspace(0, 2 * np.pi, 20001)
    e = np.stack([np.cos(th), np.sin(th)], -1) @ np.linalg.cholesky(p).T
    np.testing.assert_allclose(np.abs(e).max(axis=0), el.component_bounds(p), rtol=1e-6)
