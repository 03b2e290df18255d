"""The heave loop with the relative estimator inside (companion/estimator_loop.py) against oracles.

* its matrices against the real thing: a pulse of each bounded input simulated through
  :class:`RelativeEstimator` (its float path) and the law, the same responses to 1e-12;
* its exact worst case (the support function with the bounded tail) against the input that
  attains it, simulated through the real estimator: the simulated error reaches the computed
  support in the worst direction; with a certified deck filter it stays in ``P_noise`` all along,
  with the default (quieter) one it leaves it, which is what the loader refuses;
* the loader's refusal (companion.gain_fit.estimator_loop_refusal) and the schema-2.1 command
  noise (the 3-sigma the deck filter leaves, against a Monte Carlo of the filter).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion import estimator_loop as el
from companion.constants import GRAVITY_M_S2
from companion.control.estimator import EstimatorParams, RelativeEstimator
from companion.gain_fit import estimator_loop_refusal, estimator_loop_worst_case
from companion.gainfile import default_gain_file_path, load_gain_file, sea_state_gain_file_path
from companion.profile import BEYOND_PROFILE_PATH, load_profile

PROF = load_profile(BEYOND_PROFILE_PATH)
T = PROF.control_period_s
CERTIFIED_DECK = (0.047, 0.3, 100.0)
PULSE = 1e-3  # small: the deck filter's restart gate (estimator_reset_m) never fires


def _prof(deck):
    return dataclasses.replace(PROF, estimator_deck=deck)


def _simulate(k, k3, prof, inputs):
    """The flown loop through the real estimator: ``inputs`` (n, 4) physical values (deck
    acceleration, vehicle acceleration, deck height noise, deck rate noise) at each tick;
    returns the true ``e`` (n, 2) at each tick before its inputs act."""
    est = RelativeEstimator(EstimatorParams.from_profile(prof), T) if prof is not None else None
    if est is not None:
        est.x[:] = 0.0
    d = r = h = v = z = 0.0
    out = np.zeros((len(inputs), 2))
    for i, (ws, wd, n1, n2) in enumerate(inputs):
        out[i] = (h - d, v - r)
        if est is None:
            e1, e2 = h - (d + n1), v - (r + n2)
        else:
            o = est.filter_one(T if i else 0.0, 0.0, 0.0, -h, 0.0, 0.0, -v, -(d + n1), -(r + n2))
            e1, e2 = -o[2] + o[6], -o[5] + o[7]
        u = k[0] * e1 + k[1] * e2 + k3 * z
        if est is not None:
            est.set_input_one(u + GRAVITY_M_S2, 1.0, 0.0, 0.0, 1.0)
        z += T * e1
        d, r = d + r * T + 0.5 * ws * T * T, r + ws * T
        h, v = h + v * T + 0.5 * (u + wd) * T * T, v + (u + wd) * T
    return out


def _gains(path):
    g = load_gain_file(path)
    bounds = (g.delta_ship_m_s2, g.delta_wind_m_s2, float(g.noise_bound[0]), float(g.noise_bound[1]))
    return g, (float(g.k[0]), float(g.k[1])), float(g.k_integral), bounds


@pytest.mark.parametrize("which", ["raw", "default", "certified"])
@pytest.mark.parametrize("path", [default_gain_file_path(), sea_state_gain_file_path(6)], ids=["paper", "ss6"])
def test_loop_matrices_equal_the_simulated_estimator_and_law(which, path):
    g, k, k3, bounds = _gains(path)
    prof = None if which == "raw" else _prof(CERTIFIED_DECK if which == "certified" else PROF.estimator_deck)
    loop = el.closed_loop(k, k3, bounds, T, None if prof is None else EstimatorParams.from_profile(prof))
    n = 400
    mat = el.impulse_responses(loop, n + 1)
    for m in range(4):
        w = np.zeros((n, 4))
        w[0, m] = PULSE
        sim = _simulate(k, k3, prof, w) / PULSE * bounds[m]
        # the filter corrects with the tick's sample: a noise sample acts one tick earlier than
        # the model's w (which enters at the next correction); the worst case is the same
        sh = 1 if (prof is not None and m >= 2) else 0
        np.testing.assert_allclose(sim, mat[m, sh:n + sh], rtol=0, atol=1e-9 * max(1.0, float(np.abs(sim).max())))


def test_the_integrator_enters_the_loop_as_the_law_flies_it():
    g, k, k3, bounds = _gains("gains/files/ss6_integral.yaml")
    assert k3 < 0
    loop = el.closed_loop(k, k3, bounds, T, EstimatorParams.from_profile(PROF))
    mat = el.impulse_responses(loop, 301)
    w = np.zeros((300, 4))
    w[0, 0] = PULSE
    np.testing.assert_allclose(_simulate(k, k3, PROF, w) / PULSE * bounds[0], mat[0, :300], atol=1e-9)


def _attaining_input(loop, bounds, c, n):
    """``w_m(i) = W_m sign(c' g_m(n - 1 - i))`` (noise one tick later in the model: see above)."""
    resp = el.impulse_responses(loop, n + 1)
    w = np.zeros((n, 4))
    for m in range(4):
        g = resp[m, 1:n + 1] @ c  # response k steps after the pulse, k = 1..n
        if m >= 2:  # the sample at tick i acts like the model's w at i - 1
            w[1:, m] = bounds[m] * np.sign(g[::-1][:n - 1] / bounds[m])
        else:
            w[:n - 1, m] = bounds[m] * np.sign(g[::-1][1:] / bounds[m])
    return w


@pytest.mark.parametrize("deck, inside", [(CERTIFIED_DECK, True), (None, False)], ids=["certified", "default"])
def test_worst_case_is_attained_by_the_simulated_estimator(deck, inside):
    g, k, k3, bounds = _gains(default_gain_file_path())
    prof = _prof(deck if deck is not None else PROF.estimator_deck)
    loop = el.closed_loop(k, k3, bounds, T, EstimatorParams.from_profile(prof))
    p = np.asarray(g.p_noise)
    wc = el.worst_case(loop, p)
    c = wc.direction
    n = 2000
    e = _simulate(k, k3, prof, _attaining_input(loop, bounds, c, n))
    attained = float(e[-1] @ c)
    h_c = wc.ratio * math.sqrt(c @ p @ c)
    # the truncated sum the input attains, to the tail (and the arc margin: < 1e-3)
    assert attained == pytest.approx(h_c, rel=2e-3)
    assert attained <= h_c * (1 + 1e-9)
    v = np.einsum("ni,ij,nj->n", e, np.linalg.inv(p), e)
    if inside:
        assert wc.ratio <= 1.0 and v.max() <= 1.0
    else:  # the default deck filter's worst case leaves P_noise: the simulation shows it
        assert wc.ratio > 1.0 and v.max() > 1.0
        assert v.max() <= wc.v_max * (1 + 1e-9)


def test_worst_case_of_the_raw_loop_is_the_papers_discretised_certificate():
    g, k, k3, bounds = _gains(default_gain_file_path())
    wc = el.worst_case(el.closed_loop(k, k3, bounds, T, None), g.p_noise)
    assert 0.9 < wc.ratio <= 1.0  # inside P_noise (the paper's loop), and not trivially


def test_loader_refuses_a_deck_filter_the_certificate_does_not_cover():
    paper = load_gain_file(default_gain_file_path())
    msg = estimator_loop_refusal(paper, PROF)
    assert msg is not None and "paper_ss6.yaml" in msg and "V = 1.8" in msg and "--accept-gains-outside-limits" in msg
    assert "\n" not in msg
    assert estimator_loop_refusal(paper, _prof(CERTIFIED_DECK)) is None
    assert estimator_loop_refusal(paper, load_profile()) is None  # estimator off: the file's own certificate
    assert estimator_loop_worst_case(paper, load_profile()) is None


@pytest.mark.slow
def test_which_shipped_gain_files_the_beyond_profile_certifies():
    """The beyond profile's own files (ssN_beyond.yaml) and the integral files are certified with its
    deck filter; the paper's and the matched schema-1 files are not (refused), and are with the
    deck filter that trusts the deck's rate less (docs/control.md section 7)."""
    files = sea_state_gain_file_path(6).parent
    beyond = sorted(files.glob("ss*_beyond.yaml"))
    assert files / "ss6_beyond.yaml" in beyond
    for path in beyond + [files / f"ss{s}_integral.yaml" for s in range(3, 8)]:
        assert estimator_loop_refusal(load_gain_file(path), PROF) is None, path
    for path in [default_gain_file_path()] + [sea_state_gain_file_path(s) for s in range(3, 8)]:
        g = load_gain_file(path)
        assert estimator_loop_refusal(g, PROF) is not None, path
        assert estimator_loop_refusal(g, _prof(CERTIFIED_DECK)) is None, path


def test_filtered_noise_3sigma_against_a_monte_carlo_of_the_deck_filter():
    rng = np.random.default_rng(5)
    params = EstimatorParams.from_profile(PROF)
    want = el.filtered_noise_3sigma(params, T, (0.047, 0.047))
    est = RelativeEstimator(params, T, (4000,))
    est.x[:] = 0.0
    from companion.control.contract import Measurement

    errs = []
    for i in range(600):
        n = rng.normal(size=(4000, 2)) * 0.047
        z = np.zeros((4000, 3))
        pad = np.zeros((4000, 3))
        pad[:, 2] = -n[:, 0]
        pv = np.zeros((4000, 3))
        pv[:, 2] = -n[:, 1]
        m = est.filter(np.full(4000, T if i else 0.0), Measurement(z, z, np.tile([1.0, 0, 0, 0], (4000, 1)), pad, pv))
        if i >= 400:
            errs.append(np.stack([-m.pad_pos_ned_m[:, 2], -m.pad_vel_ned_m_s[:, 2]], axis=1))
    sd = np.concatenate(errs).std(axis=0)
    np.testing.assert_allclose(3 * sd, want, rtol=0.03)
    assert want[0] < 0.141 / 5 and want[1] < 0.141 / 2  # the filter leaves far less than the raw E


@pytest.mark.slow
def test_companion_cli_refuses_an_uncertified_pairing_in_one_line():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    base = [sys.executable, "-m", "companion", "--profile", str(BEYOND_PROFILE_PATH), "--autopilot",
            "udpin:127.0.0.1:49991", "--max-time", "1"]
    r = subprocess.run(base, capture_output=True, text=True, timeout=120, cwd=root)
    assert r.returncode == 2 and "worst-case heave error reaches V = 1.847" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(base[:4] + ["companion/data/profile_paper.yaml", "--gains", "gains/files/ss6_beyond.yaml"]
                       + base[5:], capture_output=True, text=True, timeout=120, cwd=root)
    assert r.returncode == 2 and "relative_estimator off" in r.stderr and len(r.stderr.strip().splitlines()) == 1
