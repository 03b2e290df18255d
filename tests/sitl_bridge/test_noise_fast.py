"""SensorNoise's fast paths give the reference values bit for bit: one draw without np.clip's
dispatch, and sample_pair's blocks drawn ahead, also when single and batched draws interleave
with it (the generator is rewound to just after the pairs handed out)."""

import numpy as np
import pytest

from sitl_bridge.noise import PAIR_BLOCK, SensorNoise


def _reference_planar(noise: SensorNoise, rng: np.random.Generator, n=None) -> np.ndarray:
    x = rng.standard_normal(noise._shape(n, 4)) * noise.planar_sigma
    return np.clip(x, -noise.planar_bound, noise.planar_bound)


def _reference_vertical(noise: SensorNoise, rng: np.random.Generator, n=None) -> np.ndarray:
    x = rng.standard_normal(noise._shape(n, 2)) * noise.sigma
    return np.clip(x, -noise.bound, noise.bound)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("batch", [None, 1, 3])
def test_single_draws_equal_the_clip_reference(batch):
    noise = SensorNoise(np.random.default_rng(7), batch=batch, planar_clip_sigma=1.5)
    ref = SensorNoise(np.random.default_rng(7), batch=batch, planar_clip_sigma=1.5)
    clipped = 0
    for _ in range(500):
        p = noise.sample_planar()
        assert _same(p, _reference_planar(ref, ref._rng))
        v = noise.sample_vertical()
        assert _same(v, _reference_vertical(ref, ref._rng))
        clipped += int(np.sum(np.abs(p) == noise.planar_bound))
    assert clipped > 0  # the clip was exercised


@pytest.mark.parametrize("batch", [None, 1, 3])
def test_pairs_equal_planar_then_vertical_draws(batch):
    noise = SensorNoise(np.random.default_rng(5), batch=batch)
    ref = SensorNoise(np.random.default_rng(5), batch=batch)
    for _ in range(3 * PAIR_BLOCK + 5):
        p, v = noise.sample_pair()
        assert _same(p, _reference_planar(ref, ref._rng))
        assert _same(v, _reference_vertical(ref, ref._rng))
        assert not p.flags.writeable and not v.flags.writeable


def test_pairs_interleaved_with_single_and_batched_draws_keep_the_stream():
    noise = SensorNoise(np.random.default_rng(9), batch=1)
    ref = SensorNoise(np.random.default_rng(9), batch=1)
    rng = np.random.default_rng(0)
    for _ in range(400):
        k = int(rng.integers(0, 5))
        if k == 0:
            assert _same(noise.sample_planar(), _reference_planar(ref, ref._rng))
        elif k == 1:
            assert _same(noise.sample_vertical(), _reference_vertical(ref, ref._rng))
        elif k == 2:
            assert _same(noise.sample_vertical(3), _reference_vertical(ref, ref._rng, 3))
        else:
            p, v = noise.sample_pair()
            assert _same(p, _reference_planar(ref, ref._rng))
            assert _same(v, _reference_vertical(ref, ref._rng))
