"""The integral law's noise-optimal search (gains/integral_search.py) and the schema-2.1 files.

* the feedback bound of a fixed augmented K against the ellipsoid sampled on its boundary, and
  its certificate re-checked;
* the shipped ``ssN_beyond.yaml`` files: schema 2.1 (the command noise the beyond profile's deck
  filter leaves), load with every check, the control bound shared with ``E_c``, certified with the
  estimator in the loop, refused without it, and a rate gain well above the SDP design's;
* the loader refuses ``E_c > E`` and a thrust margin exceeded with ``E_c``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion import ellipsoid
from companion.errors import GainFileError
from companion.gain_fit import estimator_loop_refusal, limits_refusal
from companion.gainfile import load_gain_file
from companion.params import load_vehicle
from companion.profile import BEYOND_PROFILE_PATH, load_profile
from gains.integral_search import nominal_feedback_bound

ROOT = Path(__file__).resolve().parents[2]
FILES = ROOT / "gains" / "files"
BEYOND = load_profile(BEYOND_PROFILE_PATH)


def test_nominal_feedback_bound_is_the_largest_command_on_the_ellipsoid():
    k = np.array([-20.0, -12.0, -9.0])
    ds = ellipsoid.augmented_disturbances(2.4, 0.3)
    u_fb, res = nominal_feedback_bound(k, ds)
    assert res.certificate.ok
    # the boundary of {x' P^-1 x = 1}: x = L s, |s| = 1 (P = L L'); max |K x| = |L' K'|
    p = np.asarray(res.p)
    lo = np.linalg.cholesky(p)
    rng = np.random.default_rng(1)
    s = rng.normal(size=(3, 20000))
    s /= np.linalg.norm(s, axis=0)
    sampled = float(np.max(np.abs(k @ lo @ s)))
    assert sampled <= u_fb and sampled == pytest.approx(u_fb, rel=1e-3)
    # and no other tau split of the same family gives a smaller one (the search's minimum)
    a_cl = ellipsoid.closed_loop(k[None, :], ellipsoid.A_AUG, ellipsoid.B_AUG)
    beta_max = -2.0 * ellipsoid.spectral_abscissa(a_cl)
    w = np.array([2.4, 0.3]) / 2.7
    for x in (0.05, 0.2, 0.5, 0.8):
        taus = tuple(beta_max * x * w)
        pp = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(ds, taus, 3), sum(taus))
        assert math.sqrt(float(k @ pp @ k)) >= u_fb * (1 - 1e-6)


BEYOND_FILES = sorted(FILES.glob("ss*_beyond.yaml"))


def test_the_sea_state_6_beyond_file_is_shipped():
    assert FILES / "ss6_beyond.yaml" in BEYOND_FILES


@pytest.mark.parametrize("path", BEYOND_FILES, ids=[p.stem for p in BEYOND_FILES])
def test_shipped_beyond_files_load_and_are_certified_with_the_estimator_only(path):
    sea = int(path.stem[2])
    g = load_gain_file(path)
    assert g.schema == "shipdeck-gains/2.1" and g.objective == "integral-noise-optimal"
    assert g.command_noise_bound is not None and np.all(g.command_noise_bound < g.noise_bound)
    # the thrust margin shared with E_c (the loader re-checked it; here recomputed)
    u_c = math.hypot(g.k[0] * g.command_noise_bound[0], g.k[1] * g.command_noise_bound[1])
    assert g.u_feedback_m_s2 + g.integral_limit_m_s2 + u_c <= g.u_max_m_s2 * (1 + 1e-9)
    # the vehicle's limits (sampled loop, delay margin, |K E| with the raw E) hold
    assert limits_refusal(g, load_vehicle(), BEYOND.control_rate_hz) is None
    # with the beyond profile's estimator: certified (worst case inside P_noise); without: refused
    assert estimator_loop_refusal(g, BEYOND) is None
    msg = estimator_loop_refusal(g, load_profile())
    assert msg is not None and "relative_estimator off" in msg
    # the integrator is there; the search's objective (the tight noise-expanded projection) and the
    # certified rate bound are smaller than the SDP design's, with at least its rate gain
    assert g.k_integral < 0
    sdp = load_gain_file(FILES / f"ss{sea}_integral.yaml")
    assert np.linalg.eigvalsh(g.p_noise_tight)[-1] < np.linalg.eigvalsh(sdp.p_noise_tight)[-1]
    assert g.e2_max_m_s < sdp.e2_max_m_s and g.k[1] <= sdp.k[1]
    if sea >= 4:  # the rough seas: about twice the SDP design's rate gain
        assert g.k[1] < 1.5 * sdp.k[1]


def test_loader_refuses_a_command_noise_above_the_noise_bound_or_the_margin(tmp_path):
    data = yaml.safe_load((FILES / "ss6_beyond.yaml").read_text())
    bad = dict(data, design=dict(data["design"], command_noise_bound=[0.2, 0.05]))
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(bad))
    with pytest.raises(GainFileError, match="command_noise_bound.*exceeds design.noise_bound"):
        load_gain_file(p)
    # the raw E instead of E_c: the shared margin no longer holds (what a 2.0 reader would check)
    raw = dict(data, design=dict(data["design"], command_noise_bound=data["design"]["noise_bound"]))
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(GainFileError, match=r"\|K E_c\|.*exceed design.u_max_m_s2"):
        load_gain_file(p)


def test_synth_gains_estimator_profile_gives_the_filtered_noise_and_refuses_a_raw_profile():
    from companion.control.estimator import EstimatorParams
    from companion.estimator_loop import filtered_noise_3sigma
    from tools import synth_gains

    inputs = {"estimator_profile": str(BEYOND_PROFILE_PATH), "noise_bound": [0.141, 0.141], "control_rate_hz": 50.0}
    e_c, src = synth_gains.command_noise(inputs)
    want = filtered_noise_3sigma(EstimatorParams.from_profile(BEYOND), 0.02, (0.047, 0.047))
    assert e_c is not None and src is not None
    np.testing.assert_allclose(e_c, want, atol=1.01e-6)
    assert all(a >= b for a, b in zip(e_c, want, strict=True))  # rounded up: the loader's re-check passes
    assert src["estimator_deck"] == [0.047, 0.047, 1.0]
    with pytest.raises(synth_gains.InputError, match="relative_estimator is off"):
        synth_gains.command_noise(dict(inputs, estimator_profile=str(ROOT / "companion" / "data" / "profile_paper.yaml")))
    assert synth_gains.command_noise({"noise_bound": [0.141, 0.141]}) == (None, None)
