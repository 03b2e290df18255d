"""The augmented (integral-action) design of gains/integral.py against independent oracles.

* the SDP's ellipsoid for its own K against scipy's Lyapunov solver (the smallest P for a fixed K),
* the SDP's optimum against a brute-force search over K (for each K, the exact minimal P by
  scipy; keep those meeting the control bound and the disk): none beats the SDP,
* the noise input matrix against a numerical Jacobian of the loop written out by hand,
* invariance by simulation with worst-case (bang-bang) disturbances and a constant offset,
* the sampled loop's spectral radius against companion.gain_fit's independent construction.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from companion import ellipsoid
from gains import integral as gi

DS = ellipsoid.augmented_disturbances(1.2, 0.08)
E = np.array([0.141, 0.141])


@pytest.fixture(scope="module")
def design():
    return gi.IntegralDesign()


def _minimal_p(k, taus):
    """The smallest P of the invariance LMI for a fixed K (scipy; independent of companion.ellipsoid)."""
    a_cl = gi.A + gi.B @ np.atleast_2d(k)
    beta = float(sum(taus))
    w = sum(d @ d.T / t for d, t in zip(DS, taus, strict=True))
    return solve_continuous_lyapunov(a_cl + 0.5 * beta * np.eye(3), -w)


def test_sdp_ellipsoid_contains_the_lyapunov_minimal_one(design):
    res = design.solve(DS, (0.5, 0.5), 5.0, 12.0)
    p_star = _minimal_p(res.k, (0.5, 0.5))
    # P >= P* (Loewner), and at the optimum their projections nearly coincide
    assert np.min(np.linalg.eigvalsh(res.p - p_star)) >= -1e-6 * np.linalg.norm(res.p)
    assert np.linalg.eigvalsh(p_star[:2, :2])[-1] <= res.t * (1 + 1e-6)
    assert np.linalg.eigvalsh(p_star[:2, :2])[-1] >= 0.98 * res.t
    # the disk: every closed-loop eigenvalue within 12 rad/s; and the control bound of eq. 27
    assert np.max(np.abs(res.closed_loop_eigenvalues)) <= 12.0 * (1 + 1e-6)
    assert float((res.k @ res.p @ res.k.T)[0, 0]) <= 25.0 * (1 + 1e-6)


def test_sdp_optimum_is_not_beaten_by_a_brute_force_gain_search(design):
    u, r, taus = 4.0, 8.0, (0.4, 0.4)
    res = design.solve(DS, taus, u, r)
    k0 = res.k_row
    best = math.inf
    for f in itertools.product((0.6, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5), repeat=3):
        k = k0 * np.array(f)
        a_cl = gi.A + gi.B @ k[None, :]
        if np.max(np.linalg.eigvals(a_cl).real) >= -0.2 or np.max(np.abs(np.linalg.eigvals(a_cl))) > r:
            continue
        try:
            p = _minimal_p(k, taus)
        except np.linalg.LinAlgError:
            continue
        if np.min(np.linalg.eigvalsh(p)) <= 0 or float(k @ p @ k) > u**2:
            continue
        best = min(best, float(np.linalg.eigvalsh(p[:2, :2])[-1]))
    assert math.isfinite(best)  # the grid holds feasible gains (the SDP's own, f = 1)
    assert best >= res.t * (1 - 1e-3)


def test_noise_input_matrix_is_the_jacobian_of_the_loop():
    k = np.array([-9.0, -5.5, -4.0])

    def xdot(x, n):  # the loop written out: u = K1 (e1 + n1) + K2 (e2 + n2) + K3 z', z'_dot = e1 + n1
        e1, e2, z = x
        u = k[0] * (e1 + n[0] * E[0]) + k[1] * (e2 + n[1] * E[1]) + k[2] * z
        return np.array([e2, u, e1 + n[0] * E[0]])

    x0 = np.array([0.1, -0.2, 0.3])
    jac = np.column_stack([(xdot(x0, h) - xdot(x0, np.zeros(2))) for h in np.eye(2)])
    np.testing.assert_allclose(ellipsoid.augmented_noise_input_matrix(k, E), jac, atol=1e-12)
    a_cl = np.column_stack([(xdot(x0 + h, np.zeros(2)) - xdot(x0, np.zeros(2))) for h in np.eye(3)])
    np.testing.assert_allclose(ellipsoid.closed_loop(k, gi.A, gi.B), a_cl, atol=1e-12)


def test_invariance_by_simulation_and_the_offset_is_removed(design):
    res = design.solve(DS, (0.5, 0.5), 5.0, 12.0)
    k = res.k_row
    q = np.linalg.inv(res.p)
    rng = np.random.default_rng(3)
    d = 1.5  # a constant specific-force offset (m/s^2): absorbed by the integrator's shift
    z_star = -d / k[2]
    dt = 1e-3
    for _ in range(3):
        x = rng.normal(size=3)
        x /= math.sqrt(x @ q @ x)  # on the boundary of the ellipsoid (shifted coordinates)
        e1, e2, z = x[0], x[1], x[2] + z_star
        vmax = 0.0
        for i in range(20000):
            ws, ww = (1.0, -1.0) if (i // 400) % 2 else (-1.0, 1.0)  # bang-bang worst cases
            u = k[0] * e1 + k[1] * e2 + k[2] * z
            acc = u + d - 1.2 * ws + 0.08 * ww
            e1, e2, z = e1 + dt * e2, e2 + dt * acc, z + dt * e1
            xs = np.array([e1, e2, z - z_star])
            vmax = max(vmax, float(xs @ q @ xs))
        assert vmax <= 1.0 + 1e-2
    # no disturbance but the offset: e1 -> 0 (the paper's law would keep -d / K1)
    e1, e2, z = 0.0, 0.0, 0.0
    for _ in range(40000):
        u = k[0] * e1 + k[1] * e2 + k[2] * z
        e1, e2, z = e1 + dt * e2, e2 + dt * (u + d), z + dt * e1
    assert abs(e1) < 1e-3 and abs(k[2] * z + d) < 1e-2


def test_noise_ellipsoids_are_certified_and_tight_is_smaller():
    k = np.array([[-9.0, -5.5, -4.0]])
    paper = gi.noise_ellipsoid(k, DS, E, (0.3, 0.3, 0.3))
    tight = gi.tight_noise_ellipsoid(k, DS, E)
    assert paper.certificate.ok and tight.certificate.ok
    assert tight.t <= paper.t * (1 + 1e-9)


def test_sampled_spectral_radius_agrees_with_gain_fit():
    from companion.gain_fit import sampled_closed_loop, spectral_radius, with_integrator

    k = np.array([-10.9, -6.0, -6.2])
    for rate, ticks in ((50.0, 1), (50.0, 0), (20.0, 1)):
        a, b, c = np.array(ellipsoid.A_HEAVE), np.array(ellipsoid.B_HEAVE), np.eye(2)
        a3, b3, k3 = with_integrator(a, b, c, k[:2], k[2])
        ours = gi.discrete_spectral_radius(k, rate, ticks)
        # gain_fit integrates z exactly under the hold; ours sums z += e1 T: equal to first order
        theirs = spectral_radius(sampled_closed_loop(a3, b3, k3, 1.0 / rate, ticks / rate))
        assert ours == pytest.approx(theirs, abs=5e-3)
    assert gi.discrete_spectral_radius([-200.0, -54.0], 50.0, 1) > 1.0  # the 50 rad/s design at 50 Hz


def test_bandwidth_limit_and_hover_limit_formulas():
    assert gi.bandwidth_limit_rad_s(50.0, 0.02) == pytest.approx(0.35 / 0.03)
    assert gi.integral_limit_for_hover_error(0.3) == pytest.approx(9.80665 * (1 / 0.7 - 1))
    assert gi.noise_command_m_s2([-3.0, -4.0, -1.0], [1.0, 1.0]) == pytest.approx(5.0)


_DESIGN_INTEGRAL = gi.design_integral
_DESIGNS: dict[tuple, gi.IntegralResult] = {}


def _design_integral_once(*args, design=None, **kw):
    """:func:`gains.integral.design_integral`, solved once per process for the same inputs (the
    design is deterministic; each takes some 25 s of CPU): the two tests below ask for the same
    design, at sea state 4, one directly and one through synth-gains. The key is every input
    (numbers as floats, sequences as tuples, the solver names and the rate weight)."""
    d = design or gi.IntegralDesign()

    def norm(v):
        return None if v is None else tuple(float(x) for x in np.ravel(v)) if np.ndim(v) else float(v)

    key = (tuple(norm(a) for a in args), tuple(sorted((k, norm(v)) for k, v in kw.items())),
           d.solver, d.fallback, d.rate_weight)
    if key not in _DESIGNS:
        _DESIGNS[key] = _DESIGN_INTEGRAL(*args, design=d, **kw)
    return _DESIGNS[key]


def _ss4_bounds() -> dict:
    pytest.importorskip("sitl_bridge.bounds")
    from tools.synth_gains import sea_bounds

    return sea_bounds(4, None, 3.0, None)


@pytest.mark.slow
def test_design_integral_meets_every_constraint():
    b = _ss4_bounds()  # the inputs of synth-gains --sea-state 4 (the next test): one design for both
    res = _design_integral_once(b["delta_ship_m_s2"], b["delta_wind_m_s2"], [0.141, 0.141], 9.80665,
                                control_rate_hz=50.0, command_delay_s=0.02,
                                integral_limit_m_s2=gi.integral_limit_for_hover_error(0.1),
                                command_noise_bound=None, alpha=None)
    assert res.u_fb_m_s2 + res.integral_limit_m_s2 + res.noise_command_m_s2 <= 9.80665 * (1 + 1e-9)
    assert np.max(np.abs(res.nominal.closed_loop_eigenvalues)) <= res.bandwidth_rad_s * (1 + 1e-6)
    assert res.discrete_spectral_radius < 1.0 and res.k[2] < 0
    for r in (res.nominal, res.noise, res.noise_tight):
        assert r.certificate.ok


@pytest.mark.slow
def test_synth_gains_default_with_a_sea_state_is_the_integral_design(tmp_path, capsys, monkeypatch):
    import json

    from companion.gainfile import load_gain_file
    from tools.synth_gains import main

    monkeypatch.setattr(gi, "design_integral", _design_integral_once)  # synth-gains imports it at the call
    out = tmp_path / "ss4.yaml"
    assert main(["--sea-state", "4", "--output", str(out), "--json", "-q"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["objective"] == "integral" and s["K_integral"] < 0
    assert s["bandwidth_rad_s"] == pytest.approx(0.35 / 0.03)
    g = load_gain_file(out)
    assert g.schema == "shipdeck-gains/2" and g.has_integral and g.sea_state == 4
    assert g.u_feedback_m_s2 + g.integral_limit_m_s2 + gi.noise_command_m_s2(g.k, g.noise_bound) <= g.u_max_m_s2
