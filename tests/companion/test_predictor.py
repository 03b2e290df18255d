"""The deck heave predictor (companion/control/predictor.py): exact on a pure sine (and on a sum
of two), its error on a seeded sea within the bound stated in docs/control.md."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control.predictor import DeckPredictor

DT = 0.02


def _feed(pred, t, heave):
    for k, tk in enumerate(t):
        pred.add(float(tk), heave[k], np.ones(pred.b, dtype=bool))


def _bin_means(t, x, s):
    k = np.floor(t / s + 1e-6).astype(int)
    return {int(b): float(np.mean(x[k == b])) for b in np.unique(k)}


@pytest.mark.parametrize("waves", [[(1.3, 0.7, 0.4)], [(0.8, 0.6, 0.1), (0.8, 0.8, 2.0)]])
def test_forecast_of_sines_is_exact(waves):
    t = np.arange(0.0, 80.0, DT)
    x = 1.0 + sum(a * np.sin(w * t + p) for a, w, p in waves)
    n_hist = int(60.0 / DT)
    pred = DeckPredictor(1, 0.2, 40.0, 8)
    _feed(pred, t[:n_hist], x[:n_hist, None])
    pred.fit(float(t[n_hist - 1]))
    steps = 50  # 10 s ahead
    fc = pred.forecast(steps)[0]
    means = _bin_means(t, x, 0.2)
    last = int(pred.bin[0]) - 1  # the newest closed bin
    truth = np.array([means[last - 1 + j] for j in range(steps + 2)])
    np.testing.assert_allclose(fc, truth, atol=1e-6)


@pytest.mark.slow
def test_forecast_error_on_a_seeded_sea_within_the_stated_bound():
    """Sea state 6 (the world's deck of eq. 32), 20 seeded decks, the deck's white noise (sigma
    0.047 m): rms error 0.5 s ahead <= 0.12, 1 s ahead <= 0.3 of the heave's sigma (measured
    0.08 and 0.21, docs/control.md)."""
    from sitl_bridge.deck import DeckHeave
    from sitl_bridge.sea import sea_state

    b = 20
    deck = DeckHeave.from_sea(sea_state(6), np.random.default_rng(11), batch=b)
    t = np.arange(0.0, 160.0, DT)
    heave = deck.evaluate(t)[0]
    noisy = heave + np.clip(np.random.default_rng(5).normal(0.0, 0.047, heave.shape), -0.141, 0.141)
    pred = DeckPredictor(b, 0.2, 40.0, 8)
    errs: dict[float, list[np.ndarray]] = {0.5: [], 1.0: []}
    for k, tk in enumerate(t):
        pred.add(float(tk), noisy[k], np.ones(b, dtype=bool))
        if tk > 60.0 and k % 250 == 0:
            pred.fit(float(tk))
            fc = pred.forecast(8)
            tl = pred.last_sample_time_s()
            for h in errs:
                j = int(round(h / 0.2)) + 1
                truth = np.array([np.interp(tl[i] + (j - 1) * 0.2, t, heave[:, i]) for i in range(b)])
                errs[h].append(fc[:, j] - truth)
    sigma = float(heave.std())
    rms = {h: float(np.sqrt(np.mean(np.square(v)))) / sigma for h, v in errs.items()}
    assert rms[0.5] <= 0.12
    assert rms[1.0] <= 0.3


def test_a_gap_restarts_the_buffer():
    pred = DeckPredictor(2, 0.2, 40.0, 4)
    t = np.arange(0.0, 10.0, DT)
    _feed(pred, t, np.stack([np.sin(t), np.cos(t)], axis=1))
    n0 = pred.count.copy()
    assert (n0 > 40).all()
    pred.add(12.0, np.array([0.0, 0.0]), np.array([True, True]))  # 2 s without data
    pred.add(12.3, np.array([0.0, 0.0]), np.array([True, True]))
    assert (pred.count <= 2).all()
    assert not pred.ready().any()


def test_stated_error_is_zero_on_a_sine():
    t = np.arange(0.0, 60.0, DT)
    pred = DeckPredictor(1, 0.2, 40.0, 8)
    _feed(pred, t, (1.0 + 1.3 * np.sin(0.7 * t + 0.4))[:, None])
    pred.fit(float(t[-1]))
    assert np.all(pred.forecast_sigma(50) < 1e-6)


def test_stated_error_on_a_seeded_stochastic_deck():
    """The stochastic deck of Section IV.D at sea state 6 (heave sigma 1.6 m, sitl_bridge's own
    model, not the predictor's), 20 seeded decks, the deck noise (sigma 0.047 m): the error the
    predictor states (forecast_sigma) against the measured rms error of its bin-mean forecasts,
    0.4 / 1 / 2 s ahead: measured 1.02 / 1.08 / 1.14 of the stated (the fit's own uncertainty is not
    in it: 1.19 at 3 s), and the truth within 2 stated sigmas 95 / 93 / 91 % of the time
    (docs/control.md section 10)."""
    from sitl_bridge.deck_stochastic import StochasticDeck
    from sitl_bridge.sea import sea_state

    dt, b = 0.05, 20
    deck = StochasticDeck.from_sea(sea_state(6), np.random.default_rng(7011), batch=b)
    t = np.arange(0.0, 200.0, dt)
    heave = deck.evaluate(t)[0]
    noisy = heave + np.clip(np.random.default_rng(7012).normal(0.0, 0.047, heave.shape), -0.141, 0.141)
    kb = np.floor(t / 0.2 + 1e-6).astype(int)
    nb = int(kb.max()) + 1
    cnt = np.bincount(kb, minlength=nb)
    means = np.stack([np.bincount(kb, weights=heave[:, i], minlength=nb) / cnt for i in range(b)], axis=1)
    pred = DeckPredictor(b, 0.2, 40.0, 8)
    ahead = {0.4: 2, 1.0: 5, 2.0: 10}
    err: dict[float, list[np.ndarray]] = {h: [] for h in ahead}
    sig: dict[float, list[np.ndarray]] = {h: [] for h in ahead}
    for k, tk in enumerate(t):
        pred.add(float(tk), noisy[k], np.ones(b, dtype=bool))
        if tk > 45.0 and k % 40 == 0:
            pred.fit(float(tk))
            fc, sg = pred.forecast(10), pred.forecast_sigma(10)
            last = pred.bin - 1  # the newest closed bin: forecast column 1
            for h, m in ahead.items():
                idx = last + m
                ok = idx < nb
                truth = means[np.minimum(idx, nb - 1), np.arange(b)]
                err[h].append((fc[:, 1 + m] - truth)[ok])
                sig[h].append(sg[:, m - 1][ok])
    for h in ahead:
        e, s = np.concatenate(err[h]), np.concatenate(sig[h])
        ratio = float(np.sqrt(np.mean(e * e)) / np.sqrt(np.mean(s * s)))
        assert 0.85 <= ratio <= 1.25, (h, ratio)
        assert float(np.mean(np.abs(e) <= 2.0 * s)) >= 0.88, h
