"""Deck heave realisation (eq. 32) and the stochastic deck (Section IV.D) against oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg, special

from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.sea import (
    SeaModelError,
    SeaState,
    paper_sea,
    pm_spectrum,
    sea_state,
    spectral_moments,
)

SEA = paper_sea()


def _deck(seed: int = 7, **kw: object) -> DeckHeave:
    return DeckHeave.from_sea(SEA, np.random.default_rng(seed), **kw)  # type: ignore[arg-type]


def _estimator_std(spec: np.ndarray, w: np.ndarray, horizon_s: float) -> float:
    """Std of the time-average of x^2 over T for a Gaussian process of one-sided spectrum spec:
    Var ~ (2/T) int R(tau)^2 dtau = (2 pi / T) int spec(w)^2 dw (Parseval)."""
    return math.sqrt(2.0 * math.pi * np.trapezoid(spec**2, w) / horizon_s)


def test_realised_moments_match_the_band() -> None:
    d = _deck()
    band = spectral_moments(SEA.hs_m, SEA.t1_s, d.band_rad_s)
    real = d.realised_moments()
    assert real["m0"] == pytest.approx(band["m0"], rel=1e-12)  # exact bin energies
    # in-bin jitter moves w_j by < dw: |dm4/m4| <= 4 dw / w_lo-ish, far less on average
    assert real["m4"] == pytest.approx(band["m4"], rel=0.01)
    assert real["m2"] == pytest.approx(band["m2"], rel=0.005)
    assert d.n_waves == 500 and d.batch is None


def test_long_realisation_variance_matches_m0_and_m4() -> None:
    """A 4 h record: sample variance of heave vs m0 and of acceleration vs m4, within 4 standard
    deviations of the sample-variance estimator (derived from the spectrum, see _estimator_std)."""
    d = _deck(seed=11)
    horizon, dt = 4 * 3600.0, 0.2
    n = int(horizon / dt)
    h, v, a = d.evaluate_block(0.0, dt, n)
    lo, hi = d.band_rad_s
    w = np.linspace(lo, hi, 20_001)
    s = pm_spectrum(w, SEA.hs_m, SEA.t1_s)
    m = spectral_moments(SEA.hs_m, SEA.t1_s, d.band_rad_s)
    tol_h = 4.0 * _estimator_std(s, w, horizon)
    tol_v = 4.0 * _estimator_std(w**2 * s, w, horizon)
    tol_a = 4.0 * _estimator_std(w**4 * s, w, horizon)
    assert tol_h < 0.15 * m["m0"] and tol_a < 0.15 * m["m4"]  # the test is informative
    assert np.mean(h**2) == pytest.approx(m["m0"], abs=tol_h)
    assert np.mean(v**2) == pytest.approx(m["m2"], abs=tol_v)
    assert np.mean(a**2) == pytest.approx(m["m4"], abs=tol_a)
    # mean of n samples of a_j sin(w_j k dt + e_j): at most a_j / (n |sin(w_j dt / 2)|) in size
    assert (
        abs(np.mean(h))
        <= float(np.sum(d.amplitude_m / np.abs(np.sin(d.omega_rad_s * dt / 2)))) / n + 1e-12
    )


def test_analytic_derivatives_agree_with_finite_differences() -> None:
    d = _deck(seed=3)
    t = np.linspace(0.0, 600.0, 97) + 0.123
    eps = 1e-4
    h, v, a = d.evaluate(t)
    hp, vp, _ = d.evaluate(t + eps)
    hm, vm, _ = d.evaluate(t - eps)
    # central differences: error <= eps^2/6 max|d'''| ~ 1e-8 * sum a w^3
    bound3 = float(d.amplitude_m @ d.omega_rad_s**3)
    bound4 = float(d.amplitude_m @ d.omega_rad_s**4)
    assert np.max(np.abs((hp - hm) / (2 * eps) - v)) <= eps**2 / 6 * bound3 + 1e-9
    assert np.max(np.abs((vp - vm) / (2 * eps) - a)) <= eps**2 / 6 * bound4 + 1e-9
    assert np.std(v) > 0.5 and np.std(a) > 0.5  # not trivially zero


def _direct(d: DeckHeave, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Oracle: eq. 32 and its derivatives summed term by term (scalar sea)."""
    ph = np.multiply.outer(t, d.omega_rad_s) + d.phase_rad
    a, w = d.amplitude_m, d.omega_rad_s
    return np.sin(ph) @ a, np.cos(ph) @ (a * w), -np.sin(ph) @ (a * w**2)


def test_block_and_evaluate_equal_the_direct_sum_and_shapes() -> None:
    d = _deck(seed=5)
    t0, dt, n = 12.345, 1e-3, 2500
    t = t0 + dt * np.arange(n)
    hb, vb, ab = d.evaluate_block(t0, dt, n)
    hp, vp, ap = d.evaluate(t)  # evenly spaced: block path
    hr, vr, ar = d.evaluate(t[::-1])  # uneven order: the pointwise path
    hd, vd, ad = _direct(d, t)
    assert hb.shape == (n,)
    for x, y in (
        (hb, hd),
        (vb, vd),
        (ab, ad),
        (hp, hd),
        (ap, ad),
        (hr[::-1], hd),
        (vr[::-1], vd),
        (ar[::-1], ad),
    ):
        assert np.max(np.abs(x - y)) < 1e-11
    h0, v0, a0 = d.evaluate(t0)
    assert np.ndim(h0) == 0 and float(h0) == pytest.approx(float(hb[0]), abs=1e-12)
    assert d.evaluate(np.zeros((3, 4)))[0].shape == (3, 4)
    assert np.allclose(d.pad_height_m(t0 + dt * np.arange(n)), 1.0 + hb, atol=1e-11)


def test_batch_of_independent_seas() -> None:
    b = 6
    d = _deck(seed=9, batch=b)
    assert d.amplitude_m.shape == (b, 500) and d.phase_rad.shape == (b, 500)
    t0, dt, n = 100.0, 0.01, 1500
    hb, vb, ab = d.evaluate_block(t0, dt, n)
    assert hb.shape == (n, b) and ab.shape == (n, b)
    tt = t0 + dt * np.arange(n)
    hp, vp, ap = d.evaluate(tt[::-1])  # pointwise path
    assert (
        hp.shape == (n, b)
        and np.max(np.abs(hb - hp[::-1])) < 1e-11
        and np.max(np.abs(ab - ap[::-1])) < 1e-11
    )
    assert d.evaluate(3.0)[0].shape == (b,)
    assert np.allclose(d.evaluate(t0)[2], ab[0], atol=1e-12)
    assert d.evaluate(np.zeros((2, 3)))[2].shape == (2, 3, b)
    # members differ and are nearly uncorrelated
    c = np.corrcoef(d.evaluate_block(0.0, 0.5, 20_000)[0].T)
    off = c[~np.eye(b, dtype=bool)]
    assert np.max(np.abs(off)) < 0.2
    # each member is the realisation its own phases define
    one = DeckHeave(d.omega_rad_s, d.amplitude_m[2], d.phase_rad[2])
    assert np.max(np.abs(one.evaluate_block(t0, dt, n)[0] - hb[:, 2])) < 1e-11


def test_seed_reproduces_the_sea_and_another_seed_differs() -> None:
    a1, a2, b1 = _deck(seed=42), _deck(seed=42), _deck(seed=43)
    assert np.array_equal(a1.omega_rad_s, a2.omega_rad_s) and np.array_equal(
        a1.phase_rad, a2.phase_rad
    )
    t = np.linspace(0, 130, 1301)
    assert np.array_equal(a1.evaluate(t)[0], a2.evaluate(t)[0])
    assert np.max(np.abs(a1.evaluate(t)[0] - b1.evaluate(t)[0])) > 0.5
    assert not np.array_equal(a1.omega_rad_s, b1.omega_rad_s)


def test_realisation_does_not_repeat_within_an_hour() -> None:
    """Time-averaged autocorrelation R(tau)/R(0) = sum a^2 cos(w tau) / sum a^2. The equal grid
    repeats at 2 pi/dw (21 min, R = 1); the jittered grid stays far from 1 up to an hour."""
    d = _deck(seed=1)
    a2 = d.amplitude_m**2
    tau = np.arange(60.0, 3600.0, 0.25)
    r = np.cos(np.multiply.outer(tau, d.omega_rad_s)) @ a2 / a2.sum()
    assert np.max(np.abs(r)) < 0.4
    lo, hi = d.band_rad_s
    dw = (hi - lo) / d.n_waves
    grid = lo + dw * (np.arange(d.n_waves) + 0.5)
    r_grid = np.cos(np.multiply.outer(tau, grid)) @ a2 / a2.sum()
    assert np.max(r_grid) > 0.99  # the check above would catch a periodic discretisation
    assert tau[np.argmax(r_grid)] == pytest.approx(2 * math.pi / dw, abs=1.0)


def test_hard_bound_holds_and_is_loose() -> None:
    d = _deck(seed=2)
    _, _, a = d.evaluate_block(0.0, 0.05, 40_000)
    hard = d.hard_accel_bound_m_s2()
    assert np.max(np.abs(a)) <= hard
    assert 20.0 < hard < 45.0  # science.md: 27-37 m/s^2 for 500 sines
    assert np.max(np.abs(a)) < 0.25 * hard


def test_rao_hook() -> None:
    base = _deck(seed=4)
    half = _deck(seed=4, rao=lambda w: 0.5 * np.ones_like(w))
    shifted = _deck(seed=4, rao=lambda w: np.exp(1j * math.pi) * np.ones_like(w))
    t = np.linspace(0, 50, 501)
    assert np.allclose(half.evaluate(t)[0], 0.5 * base.evaluate(t)[0], atol=1e-12)
    assert np.allclose(shifted.evaluate(t)[2], -base.evaluate(t)[2], atol=1e-10)
    with pytest.raises(SeaModelError, match="rao"):
        _deck(rao=lambda w: np.ones(3))


def test_stepper_serves_the_block_values() -> None:
    d = _deck(seed=6, batch=2)
    st = d.stepper(5.0, 0.001, block_steps=300)
    got = np.array([st.step() for _ in range(1000)])  # (1000, 3, 2)
    h, v, a = d.evaluate_block(5.0, 0.001, 1000)
    assert np.allclose(got[:, 0], h, atol=1e-12) and np.allclose(got[:, 2], a, atol=1e-12)
    assert st.time_s == pytest.approx(6.0)


def test_deck_bad_inputs() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(SeaModelError, match=r"n_waves=0 .*>= 1"):
        DeckHeave.from_sea(SEA, rng, n_waves=0)
    with pytest.raises(SeaModelError, match=r"empty"):
        DeckHeave.from_sea(SEA, rng, band_rad_s=(1.0, 0.5))
    with pytest.raises(SeaModelError, match=r"finite upper edge"):
        DeckHeave.from_sea(SEA, rng, band_rad_s=(0.1, np.inf))
    with pytest.raises(SeaModelError, match=r"batch=0"):
        DeckHeave.from_sea(SEA, rng, batch=0)
    with pytest.raises(SeaModelError, match=r"Generator"):
        DeckHeave.from_sea(SEA, 3)  # type: ignore[arg-type]
    d = DeckHeave.from_sea(SEA, rng, n_waves=1)
    with pytest.raises(SeaModelError, match=r"dt_s=0\.0 s .*> 0"):
        d.evaluate_block(0.0, 0.0, 10)
    with pytest.raises(SeaModelError, match=r"n_steps=0"):
        d.evaluate_block(0.0, 0.1, 0)
    with pytest.raises(SeaModelError, match=r"non-finite"):
        d.evaluate([0.0, np.nan])
    # a single wave is a pure sinusoid: its realised m0 is the band's m0
    assert d.realised_moments()["m0"] == pytest.approx(spectral_moments(SEA.hs_m, SEA.t1_s)["m0"])


def test_other_sea_states_scale() -> None:
    """Heave RMS follows Hs/4 for every tabulated sea (realised m0 = band m0)."""
    for code in range(1, 9):
        s = sea_state(code)
        d = DeckHeave.from_sea(s, np.random.default_rng(code))
        assert math.sqrt(d.realised_moments()["m0"]) == pytest.approx(s.hs_m / 4, rel=2e-3)
    calm = DeckHeave.from_sea(sea_state(0), np.random.default_rng(0))
    assert np.all(calm.evaluate_block(0.0, 0.1, 100)[0] == 0.0)


# ----------------------------------------------------------------------------- stochastic deck
def _sdeck(seed: int = 1, **kw: object) -> StochasticDeck:
    return StochasticDeck.from_sea(SEA, np.random.default_rng(seed), **kw)  # type: ignore[arg-type]


def test_stochastic_deck_seeds_and_split_blocks() -> None:
    a, b, c = _sdeck(5), _sdeck(5), _sdeck(6)
    ha = a.evaluate_block(0.0, 0.01, 2000)[0]
    hb1 = b.evaluate_block(0.0, 0.01, 1000)[0]
    hb2 = b.evaluate_block(10.0, 0.01, 1000)[0]
    assert np.allclose(ha, np.concatenate([hb1, hb2]), atol=1e-9)
    assert np.max(np.abs(ha - c.evaluate_block(0.0, 0.01, 2000)[0])) > 0.5
    # stepping one time at a time draws the same noise as the block path
    d = _sdeck(5)
    pts = np.array([d.evaluate(t)[0] for t in 0.01 * np.arange(300)])
    assert np.allclose(pts, ha[:300], atol=1e-9)
    # the parent generator is not consumed by the deck
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    StochasticDeck.from_sea(SEA, r1).evaluate_block(0.0, 0.1, 100)
    r2.spawn(1)
    assert r1.random() == r2.random()


def test_stochastic_deck_statistics_and_exceedance() -> None:
    """Stationary covariance (Lyapunov) vs a long record, within 4 estimator std derived from
    the process's autocorrelation; acceleration above the bound about 2 Phi(-2.5) = 1.24 %."""
    d = _sdeck(3)
    horizon, dt = 20_000.0, 0.05
    h, v, a = d.evaluate_block(0.0, dt, int(horizon / dt))
    # autocorrelation R(tau) = C e^{A tau} P C^T on a grid, for the estimator std
    tau = np.arange(0.0, 200.0, 0.05)
    phi = linalg.expm(d._a_mat * 0.05)  # noqa: SLF001 (white-box oracle)
    rows = []
    m = d.stationary_cov.copy()
    for _ in tau:
        rows.append(d._c_out @ m @ d._c_out.T)  # noqa: SLF001
        m = phi @ m
    r = np.array(rows)  # (len(tau), 3, 3): R_ij(tau)
    for q, x in enumerate((h, v, a)):
        rq = r[:, q, q]
        var_est = 2.0 / horizon * 2.0 * np.trapezoid(rq**2, tau)
        assert np.mean(x**2) == pytest.approx(rq[0], abs=4.0 * math.sqrt(var_est))
    assert d.accel_rms_m_s2 == pytest.approx(d.accel_bound_m_s2 / 2.5, rel=1e-9)
    frac = np.mean(np.abs(a) > d.accel_bound_m_s2)
    expect = 2.0 * special.ndtr(-2.5)
    assert frac == pytest.approx(expect, abs=0.006)
    rep = d.report()
    assert rep["max_abs_accel_m_s2"] == pytest.approx(np.max(np.abs(a)))
    assert rep["max_over_bound"] > 1.0  # it does exceed the bound now and then
    assert rep["exceed_fraction"] == pytest.approx(frac)
    d.reset_report()
    d.evaluate_block(d.time_s, dt, 100)
    rep2 = d.report()
    assert rep2["n_samples"] == 100 and rep2["window_start_s"] == pytest.approx(horizon - dt)


def test_stochastic_deck_derivatives_are_consistent() -> None:
    """Rate integrates to heave (trapezoid error O(dt^3)) and acceleration to rate: the forcing f
    in the acceleration is an Ornstein-Uhlenbeck process with diffusion q = g w_c, whose
    trapezoid error over one step has std q sqrt(dt^3 / 12) (Brownian bridge); allow 6 std."""
    d = _sdeck(8)
    dt = 1e-3
    h, v, a = d.evaluate_block(0.0, dt, 20_000)
    dh = np.diff(h) - 0.5 * dt * (v[1:] + v[:-1])
    dv = np.diff(v) - 0.5 * dt * (a[1:] + a[:-1])
    assert np.max(np.abs(dh)) < 1e-3 * dt * np.std(v)
    q = float(d._g[2])  # noqa: SLF001 (white-box oracle)
    sd = q * math.sqrt(dt**3 / 12.0)
    assert np.max(np.abs(dv)) < 6.0 * sd
    assert np.std(dv) == pytest.approx(sd, rel=0.1)  # the forcing is rough, as designed


def test_stochastic_deck_batch_and_time_rules() -> None:
    d = _sdeck(2, batch=4)
    h, v, a = d.evaluate_block(0.0, 0.01, 500)
    assert h.shape == (500, 4) and np.std(h[:, 0] - h[:, 1]) > 0.1
    assert d.evaluate(5.0)[0].shape == (4,)
    assert d.evaluate(np.array([5.0, 5.5, 7.0]))[1].shape == (3, 4)  # uneven times
    with pytest.raises(SeaModelError, match=r"before the deck's current time"):
        d.evaluate(1.0)
    with pytest.raises(SeaModelError, match=r"non-decreasing"):
        d.evaluate(np.array([8.0, 7.9]))
    assert float(d.pad_height_m(7.0)[0]) == pytest.approx(1.0 + float(d.evaluate(7.0)[0][0]))


def test_stochastic_deck_bad_inputs() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(SeaModelError, match=r"accel_bound_m_s2=-1\.0 .*> 0"):
        StochasticDeck(rng, -1.0, peak_rad_s=0.5)
    with pytest.raises(SeaModelError, match=r"damping=1\.5 .*0 < damping < 1"):
        StochasticDeck(rng, 3.0, peak_rad_s=0.5, damping=1.5)
    with pytest.raises(SeaModelError, match=r"k_sigma=0\.0"):
        StochasticDeck.from_sea(SEA, rng, k_sigma=0.0)
    with pytest.raises(SeaModelError, match=r"peak_rad_s=0\.0"):
        StochasticDeck(rng, 3.0, peak_rad_s=0.0)
    assert isinstance(
        StochasticDeck(rng, 3.0, peak_rad_s=SeaState(1, 5, 0).peak_rad_s), StochasticDeck
    )
