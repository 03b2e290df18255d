"""InnerSetpoint's one-vehicle paths: make() builds the arrays the broadcast would (values,
shapes, dtypes, independence from the inputs), and validate() accepts and rejects exactly what
the numpy check does, near the norm threshold included."""

import math

import numpy as np
import pytest

from sitl_bridge.inner_setpoint import FlightControlError, InnerSetpoint


def _reference_make(b, q, w, t, a):
    return InnerSetpoint(
        np.array(np.broadcast_to(np.asarray(q, float), (b, 4))),
        np.array(np.broadcast_to(np.asarray(w, float), (b, 3))),
        np.array(np.broadcast_to(np.asarray(t, float), (b,))),
        np.array(np.broadcast_to(np.asarray(a, bool), (b,))),
    )


FIELDS = ("q_sp_ned_to_frd", "body_rate_ff_frd_rad_s", "thrust_n", "angle_boost")


@pytest.mark.parametrize("args", [
    ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, False),
    (np.array([0.5, 0.5, 0.5, 0.5]), np.array([0.1, -0.2, 0.3]), np.float64(12.5), np.bool_(True)),
    ([[0.0, 1.0, 0.0, 0.0]], [[1.0, 2.0, 3.0]], [4.0], [True]),  # (1, k) shapes: the broadcast path
    ((1, 0, 0, 0), (0, 0, 1), 3, 1),  # integers
])
def test_make_equals_the_broadcast(args):
    sp = InnerSetpoint.make(1, *args)
    ref = _reference_make(1, *args)
    for name in FIELDS:
        x, y = getattr(sp, name), getattr(ref, name)
        assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
        assert x.flags.writeable and x.flags.c_contiguous
    q_in = args[0]
    if isinstance(q_in, np.ndarray):
        sp.q_sp_ned_to_frd[0, 0] = 7.0
        assert q_in.flat[0] != 7.0  # a copy, not a view of the caller's array


def _numpy_verdict(sp):
    q = sp.q_sp_ned_to_frd
    n = np.sqrt(np.einsum("ij,ij->i", q, q))
    if np.any(np.abs(n - 1.0) > 1e-3):
        return "norm"
    if np.any(sp.thrust_n < 0.0):
        return "thrust"
    return None


def test_validate_agrees_with_the_numpy_check():
    rng = np.random.default_rng(6)
    seen = set()
    for k in range(4000):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        # norms around the tolerance: well inside, well outside and within rounding of 1 +- 1e-3
        q *= 1.0 + rng.choice([0.0, 5e-4, -5e-4, 2e-3, -2e-3, 1e-3, -1e-3]) + rng.normal() * 1e-12
        t = -1.0 if k % 9 == 0 else 5.0
        sp = InnerSetpoint(q[None, :], np.zeros((1, 3)), np.array([t]), np.zeros(1, bool))
        want = _numpy_verdict(sp)
        seen.add(want)
        if want is None:
            sp.validate(1)
        else:
            with pytest.raises(FlightControlError, match="norm" if want == "norm" else "negative"):
                sp.validate(1)
    assert seen == {None, "norm", "thrust"}


def test_validate_still_rejects_non_finite_and_shapes():
    with pytest.raises(FlightControlError, match="non-finite"):
        InnerSetpoint.make(1, (math.nan, 0.0, 0.0, 0.0))
    with pytest.raises(FlightControlError, match="shape"):
        InnerSetpoint(np.ones((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1, bool)).validate(1)
