"""The autopilot's estimator error (sitl_bridge.estimator_error) and its use in the World."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.errors import ConfigError
from sitl_bridge.estimator_error import (
    ARDUPILOT_ESTIMATOR_ERROR,
    PX4_ESTIMATOR_ERROR,
    EstimatorError,
    EstimatorErrorParams,
    estimator_error_preset,
    initial_state,
    step,
)
from sitl_bridge.flight_control import InnerSetpoint
from sitl_bridge.record import ESTIMATOR_FIELDS, GroundTruthRecorder, load_record
from sitl_bridge.world import World, WorldConfig


def _run(params: EstimatorErrorParams, batch: int, dt_s: float, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(gm (n + 1, B, 9), drift (n + 1, B)) of the process stepped n times by dt_s."""
    e = EstimatorError(params, np.random.default_rng(seed), batch)
    gm = [e.state.gm]
    dr = [e.state.drift_m]
    for _ in range(n):
        s = e.advance(dt_s)
        gm.append(s.gm)
        dr.append(s.drift_m)
    return np.array(gm), np.array(dr)


# ---------------------------------------------------------------------------------- the process
def test_gauss_markov_variance_and_correlation_time_match_the_closed_form():
    p = PX4_ESTIMATOR_ERROR
    dt, n, b = 0.5, 120, 10000
    gm, dr = _run(p, b, dt, n, seed=1)
    sig, tau = p.gm_sigma, p.gm_tau_s
    # stationary variance sigma^2 at every time (started from the stationary law)
    for k in (0, n // 2, n):
        sd = gm[k].std(axis=0)
        np.testing.assert_allclose(sd, sig, rtol=0.05)
    # autocorrelation exp(-lag / tau) at a lag of 10 s and 30 s
    for lag_s in (10.0, 30.0):
        lag = int(lag_s / dt)
        x0, x1 = gm[20], gm[20 + lag]
        rho = (x0 * x1).mean(axis=0) / (sig * sig)
        np.testing.assert_allclose(rho, np.exp(-lag_s / tau), atol=0.05)  # ~4 standard errors
    # the height drift: a random walk from 0 with variance q^2 T (far inside its bound here)
    t = n * dt
    np.testing.assert_allclose(dr[0], 0.0)
    assert dr[-1].std() == pytest.approx(p.height_drift_m_per_sqrt_s * math.sqrt(t), rel=0.05)


@pytest.mark.slow
def test_statistics_do_not_depend_on_the_step():
    p = PX4_ESTIMATOR_ERROR
    a, _ = _run(p, 8000, 0.02, 1500, seed=2)   # 30 s at 50 Hz
    b, _ = _run(p, 8000, 3.0, 10, seed=3)      # 30 s in 3 s steps
    rho_a = (a[0] * a[-1]).mean(axis=0) / p.gm_sigma**2
    rho_b = (b[0] * b[-1]).mean(axis=0) / p.gm_sigma**2
    np.testing.assert_allclose(rho_a, np.exp(-30.0 / p.gm_tau_s), atol=0.06)  # ~4 standard errors
    np.testing.assert_allclose(rho_b, np.exp(-30.0 / p.gm_tau_s), atol=0.06)


def test_step_is_pure_and_bounded():
    p = dataclasses.replace(PX4_ESTIMATOR_ERROR, clip_sigma=1.0, height_drift_bound_m=0.05)
    s0 = initial_state(p, np.full((2, 9), 5.0))
    np.testing.assert_allclose(s0.gm, np.broadcast_to(p.gm_sigma, (2, 9)))  # clipped at 1 sigma
    xi = np.full((2, 10), 10.0)
    s1 = step(p, s0, 1.0, xi)
    s1b = step(p, s0, 1.0, xi)
    np.testing.assert_array_equal(s1.gm, s1b.gm)
    np.testing.assert_array_equal(s0.gm, np.broadcast_to(p.gm_sigma, (2, 9)))  # input untouched
    assert np.all(np.abs(s1.gm) <= p.gm_sigma + 1e-15)
    np.testing.assert_allclose(s1.drift_m, 0.05)
    with pytest.raises(ConfigError):
        step(p, s0, 1.0, np.zeros((3, 10)))
    with pytest.raises(ConfigError):
        step(p, s0, -1.0, xi)


def test_velocity_error_is_not_the_derivative_of_the_position_error():
    p = PX4_ESTIMATOR_ERROR
    dt = 0.02
    gm, dr = _run(p, 200, dt, 3000, seed=4)  # one simulated minute at 50 Hz
    pos = gm[:, :, 0:3].copy()
    pos[:, :, 2] += dr
    vel = gm[:, :, 3:6]
    dpos = np.diff(pos, axis=0) / dt
    # the reported velocity error is neither the position error's rate nor correlated with it
    assert np.sqrt(np.mean((vel[1:] - dpos) ** 2)) > 0.5
    c = np.corrcoef(vel[1:, :, 2].ravel(), dpos[:, :, 2].ravel())[0, 1]
    assert abs(c) < 0.05


def test_a_minute_of_the_px4_default_shows_the_observed_vz_bias_and_z_drift():
    """PX4 SITL: vz averaged -0.19 m/s for a minute while z stood still; z drifted 0.3 m."""
    p = PX4_ESTIMATOR_ERROR
    dt, n = 0.02, 3000
    gm, dr = _run(p, 400, dt, n, seed=5)
    vz_mean = gm[1:, :, 5].mean(axis=0)                      # the minute's mean vz error
    z_err = gm[:, :, 2] + dr
    dz = z_err[-1] - z_err[0]                                 # the z error's change in the minute
    vz_rms = float(np.sqrt(np.mean(vz_mean**2)))
    dz_rms = float(np.sqrt(np.mean(dz**2)))
    assert 0.12 <= vz_rms <= 0.26          # closed form 0.18 m/s
    assert 0.2 <= dz_rms <= 0.5            # closed form 0.33 m
    # z "stands still" against the vz bias: the bias would move z by vz * 60 s, about 11 m
    assert float(np.median(np.abs(vz_mean) * 60.0 / np.maximum(np.abs(dz), 1e-9))) > 5.0
    # the height offset against the truth over the minute stays within the observed range
    assert np.percentile(np.abs(z_err), 95) < 1.0
    # station keeping over the pad: mean horizontal error 0.31 m (observed 0.30-0.35 m)
    horiz = np.hypot(gm[:, :, 0], gm[:, :, 1])
    assert 0.28 <= float(horiz.mean()) <= 0.35
    assert float(horiz.max()) <= 4.0 * p.horizontal_pos_sigma_m * math.sqrt(2.0) + 1e-12


def test_ardupilot_default_is_much_closer_to_the_truth():
    gm, _ = _run(ARDUPILOT_ESTIMATOR_ERROR, 400, 0.1, 600, seed=6)
    horiz = np.hypot(gm[:, :, 0], gm[:, :, 1])
    assert 0.015 <= float(horiz.mean()) <= 0.025   # observed 0.02 m
    assert np.all(np.abs(np.degrees(gm[:, :, 6:9])) < 1.0)


def test_presets_and_validation():
    assert estimator_error_preset("off") is None
    assert estimator_error_preset("px4") is PX4_ESTIMATOR_ERROR
    assert estimator_error_preset("ArduPilot") is ARDUPILOT_ESTIMATOR_ERROR
    for bad in ("ekf", ""):
        with pytest.raises(ConfigError, match="expected one of off, px4, ardupilot"):
            estimator_error_preset(bad)
    with pytest.raises(ConfigError, match="horizontal_pos_sigma_m"):
        EstimatorErrorParams(horizontal_pos_sigma_m=-0.1)
    with pytest.raises(ConfigError, match="vel_bias_tau_s"):
        EstimatorErrorParams(vel_bias_tau_s=0.0)
    with pytest.raises(ConfigError, match="estimator_error"):
        WorldConfig(estimator_error="px4")  # type: ignore[arg-type]
    # attitude errors are fractions of a degree
    assert max(PX4_ESTIMATOR_ERROR.tilt_sigma_rad, PX4_ESTIMATOR_ERROR.yaw_sigma_rad) < math.radians(1.0)


# ---------------------------------------------------------------------------------- in the World
def _fly(world: World, n_calls: int = 25, n_sub: int = 20) -> dict[str, np.ndarray]:
    sp = InnerSetpoint.level(world.batch, thrust_n=world.hover_thrust_n)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("pos", "vel", "q", "w", "pad_pos", "pad_vel", "state")}
    for _ in range(n_calls):
        world.step(sp, n_sub)
        m, d = world.measured_vehicle(), world.measured_deck()
        for k, v in (("pos", m.pos_ned_m), ("vel", m.vel_ned_m_s), ("q", m.q_ned_to_frd),
                     ("w", m.omega_frd_rad_s), ("pad_pos", d.pad_pos_ned_m), ("pad_vel", d.pad_vel_ned_m_s),
                     ("state", world.state)):
            out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("batch", [1, 3])
def test_off_is_bit_identical_to_a_world_without_the_option(batch):
    a = _fly(World(WorldConfig(seed=7), batch))
    w_off = World(WorldConfig(seed=7, estimator_error=estimator_error_preset("off")), batch)
    assert w_off.estimator is None and w_off.estimator_error is None
    b = _fly(w_off)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    # off: the estimate is the truth, the vertical channel and the attitude of the measurement exact
    np.testing.assert_array_equal(w_off.estimated_vehicle().pos_ned_m, w_off.truth().pos_ned_m)
    np.testing.assert_array_equal(b["pos"][..., 2], b["state"][..., 2])
    np.testing.assert_array_equal(b["q"], b["state"][..., 6:10])


@pytest.mark.parametrize("batch", [1, 3])
def test_on_leaves_the_other_streams_unchanged_and_adds_the_error(batch):
    off = _fly(World(WorldConfig(seed=7), batch))
    w = World(WorldConfig(seed=7, estimator_error=PX4_ESTIMATOR_ERROR), batch)
    on = _fly(w)
    # open loop: the physics, the deck and its noise, and the planar noise draws are the same
    for k in ("state", "pad_pos", "pad_vel", "w"):
        assert np.array_equal(off[k], on[k]), k
    e = w.estimator_error
    assert e is not None
    np.testing.assert_allclose(on["pos"][-1] - off["pos"][-1], e.pos_ned_m, atol=1e-12)
    np.testing.assert_allclose(on["vel"][-1] - off["vel"][-1], e.vel_ned_m_s, atol=1e-12)
    assert np.all(np.abs(e.pos_ned_m[:, 2]) > 0.0)  # the vertical channel now carries an error
    # the reported attitude differs from the truth by fractions of a degree
    dq = np.abs(np.sum(on["q"] * on["state"][..., 6:10], axis=-1))
    ang_deg = np.degrees(2.0 * np.arccos(np.clip(dq, -1.0, 1.0)))
    assert np.all(ang_deg > 0.0) and np.all(ang_deg < 2.0)


def test_batched_shapes_and_independent_members():
    b = 5
    w = World(WorldConfig(seed=3, estimator_error=PX4_ESTIMATOR_ERROR), b)
    _fly(w, n_calls=5)
    m, est, e = w.measured_vehicle(), w.estimated_vehicle(), w.estimator_error
    assert e is not None
    assert m.pos_ned_m.shape == (b, 3) and m.vel_ned_m_s.shape == (b, 3) and m.q_ned_to_frd.shape == (b, 4)
    assert est.pos_ned_m.shape == (b, 3) and est.q_ned_to_frd.shape == (b, 4)
    assert e.pos_ned_m.shape == (b, 3) and e.vel_ned_m_s.shape == (b, 3) and e.att_rad.shape == (b, 3)
    assert e.drift_m.shape == (b,)
    assert len(np.unique(e.pos_ned_m[:, 0])) == b
    np.testing.assert_allclose(np.linalg.norm(m.q_ned_to_frd, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(est.pos_ned_m - w.truth().pos_ned_m, e.pos_ned_m, atol=1e-12)


def test_seeded_repeatability():
    def run(seed: int) -> dict[str, np.ndarray]:
        return _fly(World(WorldConfig(seed=seed, estimator_error=PX4_ESTIMATOR_ERROR), 2), n_calls=10)

    a, b, c = run(11), run(11), run(12)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert not np.allclose(a["pos"], c["pos"])


def test_the_error_advances_with_simulated_time_not_with_queries():
    w1 = World(WorldConfig(seed=2, estimator_error=PX4_ESTIMATOR_ERROR), 1)
    w2 = World(WorldConfig(seed=2, estimator_error=PX4_ESTIMATOR_ERROR), 1)
    sp = InnerSetpoint.level(1, thrust_n=w1.hover_thrust_n)
    for _ in range(10):
        w1.step(sp, 20)
        w2.step(sp, 20)
        for _ in range(3):
            w2.estimated_vehicle()  # the record's queries draw nothing
    e1, e2 = w1.estimator_error, w2.estimator_error
    assert e1 is not None and e2 is not None
    np.testing.assert_array_equal(e1.gm, e2.gm)


def test_record_keeps_truth_estimate_and_error(tmp_path):
    w = World(WorldConfig(seed=1, estimator_error=PX4_ESTIMATOR_ERROR), 2)
    sp = InnerSetpoint.level(2, thrust_n=w.hover_thrust_n)
    with GroundTruthRecorder(tmp_path / "on", w) as rec:
        for _ in range(10):
            w.step(sp, 20)
            rec.sample()
    a = load_record(tmp_path / "on")["arrays"]
    for k in ESTIMATOR_FIELDS:
        assert k in a, k
    assert a["est_pos_ned_m"].shape == (10, 2, 3) and a["est_q_ned_to_frd"].shape == (10, 2, 4)
    np.testing.assert_allclose(a["est_pos_ned_m"] - a["pos_ned_m"], a["est_err_pos_ned_m"], atol=1e-12)
    np.testing.assert_allclose(a["est_vel_ned_m_s"] - a["vel_ned_m_s"], a["est_err_vel_ned_m_s"], atol=1e-12)
    w_off = World(WorldConfig(seed=1), 1)
    with GroundTruthRecorder(tmp_path / "off", w_off) as rec:
        w_off.step(InnerSetpoint.level(1, thrust_n=w_off.hover_thrust_n), 20)
        rec.sample()
    assert not set(ESTIMATOR_FIELDS) & set(load_record(tmp_path / "off")["arrays"])


@pytest.mark.slow
def test_cli_option_reaches_the_world():
    from sitl_bridge.cli import build_parser

    p = build_parser()
    assert p.parse_args([]).estimator_error == "off"
    assert p.parse_args(["--estimator-error", "ardupilot"]).estimator_error == "ardupilot"
    with pytest.raises(SystemExit):
        p.parse_args(["--estimator-error", "ekf"])
    from tools.campaign import BatchTask, run_batch

    task = BatchTask(seed=0, sea="6", persona="ardupilot", controller="ie", gain_file="paper", batch=2,
                     horizon_s=10.0, estimator_error="persona")
    out = run_batch(task)
    assert len(out["rows"]) == 2
