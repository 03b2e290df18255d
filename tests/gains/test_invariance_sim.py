"""The invariant set is really invariant: simulate eq. 12 (and eq. 30) from the boundary.

The disturbance is held constant over each step (an admissible bounded signal) and the step is
the exact zero-order-hold discretisation ``e+ = Phi e + Gamma w`` of the linear error system,
so the simulation has no integration error: ``V = e^T P^-1 e`` may exceed 1 only by the
certificate's numerical tolerance (the LMI is solved to about 1e-8). The worst case picks each
``w`` at the start of the step to maximise ``dV/dt = 2 e^T P^-1 (A_cl e + sum D_i w_i)``:
``w_i = sign(D_i^T P^-1 e)`` for the scalar ship and wind disturbances and
``w_n = G^T P^-1 e / |G^T P^-1 e|`` on the unit disc for the noise (``G = B K E``).
"""

import numpy as np
import pytest
from scipy.linalg import expm

from companion import ellipsoid as el
from gains.noise import noise_expanded_ellipsoid, tight_ellipsoid
from gains.optimize import optimize_gain

TOL = 1e-6
DT = 1e-3
HORIZON_S = 3.0


def _zoh(a_cl, cols, dt):
    """Exact discretisation: Phi = e^{A dt}, Gamma_i = int_0^dt e^{A s} ds D_i."""
    n = a_cl.shape[0]
    g = np.hstack(cols)
    big = np.zeros((n + g.shape[1], n + g.shape[1]))
    big[:n, :n] = a_cl * dt
    big[:n, n:] = g * dt
    ex = expm(big)
    phi, gam = ex[:n, :n], ex[:n, n:]
    out, j = [], 0
    for c in cols:
        out.append(gam[:, j:j + c.shape[1]])
        j += c.shape[1]
    return phi, out


def _boundary_points(p, count):
    th = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    return np.stack([np.cos(th), np.sin(th)], -1) @ np.linalg.cholesky(p).T


def simulate(k, p, cols, *, worst=True, rng=None, count=48, p_check=None):
    """Largest V along the trajectories from ``count`` boundary points (batch, no Python loop
    over the batch). ``cols``: disturbance blocks; a block with 2 columns is the noise (disc)."""
    a_cl = el.closed_loop(k)
    phi, gams = _zoh(a_cl, cols, DT)
    q = np.linalg.inv(p if p_check is None else p_check)
    e = _boundary_points(p, count)
    v_max = el.lyapunov_value(p if p_check is None else p_check, e).max()
    hold = np.zeros(count, dtype=int)
    ws = [np.zeros((count, c.shape[1])) for c in cols]
    for _ in range(int(HORIZON_S / DT)):
        qe = e @ q  # (B, n): rows P^-1 e
        if worst:
            for i, c in enumerate(cols):
                s = qe @ c  # (B, k_i) = (D_i^T P^-1 e)^T
                if c.shape[1] == 1:
                    ws[i] = np.where(s >= 0, 1.0, -1.0)
                else:
                    nrm = np.linalg.norm(s, axis=1, keepdims=True)
                    ws[i] = s / np.where(nrm > 0, nrm, 1.0)
        else:
            renew = hold <= 0
            for i, c in enumerate(cols):
                if c.shape[1] == 1:
                    new = rng.uniform(-1.0, 1.0, size=(count, 1))
                    new = np.where(rng.random((count, 1)) < 0.5, np.sign(new), new)  # often at the bound
                else:
                    ang = rng.uniform(0, 2 * np.pi, count)
                    rad = np.sqrt(rng.uniform(0, 1, count))
                    new = np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1)
                ws[i] = np.where(renew[:, None], new, ws[i])
            hold = np.where(renew, rng.integers(1, 200, count), hold - 1)
        e = e @ phi.T + sum(w @ g.T for w, g in zip(ws, gams, strict=True))
        v_max = max(v_max, float(np.max(np.einsum("bi,ij,bj->b", e, q, e))))
    return v_max


def test_nominal_ellipsoid_eq_12_is_invariant_under_worst_case(paper_design, paper_disturbances):
    v = simulate(paper_design.k, paper_design.p, paper_disturbances)
    assert v <= 1.0 + TOL
    assert v >= 1.0 - 1e-9  # started on the boundary


def test_shrunk_ellipsoids_are_left_so_the_test_can_fail(paper_design, paper_disturbances):
    """Negative control. The design's P (at tau = alpha = 2) is conservative: the simulation stays
    inside 0.7 P, but the worst case leaves 0.5 P; the tight nominal certificate of the same K
    (minimised over tau) is left as soon as it is shrunk by 10 %."""
    v = simulate(paper_design.k, 0.5 * paper_design.p, paper_disturbances, p_check=0.5 * paper_design.p)
    assert v > 1.02
    tight = tight_ellipsoid(paper_design.k, paper_disturbances, None)
    assert simulate(paper_design.k, tight.p, paper_disturbances) <= 1.0 + TOL
    assert simulate(paper_design.k, 0.9 * tight.p, paper_disturbances, p_check=0.9 * tight.p) > 1.02


def test_nominal_ellipsoid_random_bounded_disturbances(paper_design, paper_disturbances):
    rng = np.random.default_rng(12)
    v = simulate(paper_design.k, paper_design.p, paper_disturbances, worst=False, rng=rng)
    assert v <= 1.0 + TOL


@pytest.mark.slow
@pytest.mark.parametrize("which", ["paper_form", "tight"])
def test_noise_expanded_ellipsoid_eq_30_is_invariant(which, paper_design, paper_disturbances, paper_noise_bound):
    k = paper_design.k
    if which == "paper_form":
        res = noise_expanded_ellipsoid(k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0))
    else:
        res = tight_ellipsoid(k, paper_disturbances, paper_noise_bound)
    cols = paper_disturbances + [el.noise_input_matrix(k, paper_noise_bound)]
    v = simulate(k, res.p, cols)
    assert 1.0 - 1e-9 <= v <= 1.0 + TOL
    v_rand = simulate(k, res.p, cols, worst=False, rng=np.random.default_rng(3))
    assert v_rand <= 1.0 + TOL
    if which == "tight":
        v_shrunk = simulate(k, 0.9 * res.p, cols, p_check=0.9 * res.p)
        assert v_shrunk > 1.02


@pytest.mark.slow
def test_noise_optimal_gain_certificate_is_invariant(paper_disturbances, paper_noise_bound):
    from gains import paper

    opt = optimize_gain(paper_disturbances, paper_noise_bound, paper.PAPER_U_MAX_M_S2)
    cols = paper_disturbances + [el.noise_input_matrix(opt.k, paper_noise_bound)]
    v = simulate(opt.k, opt.noise_tight.p, cols)
    assert v <= 1.0 + TOL
