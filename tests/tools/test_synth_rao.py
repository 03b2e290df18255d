"""tools/synth_rao.py on a coarse box (only where Capytaine, the `hydro` extra, is installed)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("capytaine")

from companion.constants import GRAVITY_M_S2  # noqa: E402
from tools.synth_rao import HULLS, solve  # noqa: E402

pytestmark = pytest.mark.slow


def test_a_coarse_box_solve_has_the_closed_form_limits(tmp_path) -> None:
    h = dataclasses.replace(HULLS["barge"], n_length=8, n_depth=2, n_half_beam=2, n_omega=4,
                            omega_max_rad_s=1.0)
    data = solve(h)
    rao = data["rao_re"] + 1j * data["rao_im"]
    assert rao.shape == (6, 24, 4)
    assert np.all(np.abs(np.abs(rao[2, :, 0]) - 1.0) < 0.01)  # heave -> 1 in long waves
    k = 0.1**2 / GRAVITY_M_S2
    j = int(np.argmin(np.abs(data["beta_rad"] - math.pi)))
    assert rao[4, j, 0] == pytest.approx(1j * k, abs=0.05 * k)  # bow-up pitch = the wave slope
    assert float(data["c33_n_m"]) == pytest.approx(1025 * GRAVITY_M_S2 * 20 * 8, rel=1e-6)
