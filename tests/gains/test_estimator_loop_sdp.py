"""The SDP certificate of the flown loop (gains/estimator_loop.py) against the exact worst case.

The raw-data loop of the paper's gain file in the control period's ZOH (2 states; the 9-state
loop with the estimator takes minutes and is measured in docs/gain-file.md): the invariant
ellipsoid the SDP finds passes the numpy re-check and contains the exact reachable set of the
heave error (companion.estimator_loop.worst_case, an independent computation), and is close to
it (the two-state S-procedure is nearly tight)."""

from __future__ import annotations

import numpy as np
import pytest

from companion import estimator_loop as el
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.profile import load_profile
from gains.estimator_loop import certify_loop

pytestmark = pytest.mark.slow


def test_sdp_ellipsoid_of_the_raw_loop_contains_the_exact_worst_case():
    g = load_gain_file(default_gain_file_path())
    loop = el.closed_loop(g.k, 0.0, (g.delta_ship_m_s2, g.delta_wind_m_s2, *map(float, g.noise_bound)),
                          load_profile().control_period_s, None)
    cert = certify_loop(loop, g.p_noise)
    assert el.check_loop_certificate(loop, cert.p, cert.lam, cert.taus).ok
    wc = el.worst_case(loop, cert.p_error)
    assert 0.9 <= wc.ratio <= 1.0  # inside, and not loose
    # the ellipsoid's own bound against the file's P_noise (support units: sqrt of the ratio t)
    assert np.sqrt(cert.ratio) >= el.worst_case(loop, g.p_noise).ratio - 1e-6
