"""The simulator's knob for ``companion --check``'s deck-noise case: ``--deck-noise
HEIGHT_M,SPEED_M_S`` sets the world's noise bound E (slow tier: the first world ``build`` takes
some 5 s; no socket is opened by ``build``). The wrong hover thrust uses ``--hover-thrust-error``."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_bridge.cli import build, build_parser

pytestmark = pytest.mark.slow


def test_deck_noise_sets_the_bound_and_sigma():
    _, world = build(build_parser().parse_args(["--deck-noise", "0.3,0.2"]))
    assert np.allclose(world.noise.bound, [0.3, 0.2])
    assert np.allclose(world.noise.sigma, [0.1, 0.2 / 3])
    _, default = build(build_parser().parse_args([]))
    assert np.allclose(default.noise.bound, [0.141, 0.141])


@pytest.mark.parametrize("text", ["0.1", "0.1,0", "a,b", "0.1,0.2,0.3"])
def test_deck_noise_rejects_a_bad_pair(text):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--deck-noise", text])
