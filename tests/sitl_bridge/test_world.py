"""The composed world (sitl_bridge.world): configuration errors, batch = single runs, the two
backends agree, the deck and noise outputs, arming, the ground-truth record."""

import math

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.params import load_vehicle
from sitl_bridge.flight_control import InnerSetpoint, OuterLoops
from sitl_bridge.record import GroundTruthRecorder, load_record
from sitl_bridge.sea import sea_state
from sitl_bridge.world import World, WorldConfig

P = load_vehicle()
CALM = dict(sea=sea_state(0), wind_mean_m_s=0.0, wind_random_bound_m_s=1e-9)


def test_config_errors_are_one_line():
    for kw, key in ((dict(physics_rate_hz=10.0), "physics_rate_hz"), (dict(deck_mode="x"), "deck_mode"),
                    (dict(start="flying"), "start"), (dict(pad_radius_m=0.0), "pad_radius_m"),
                    (dict(initial_pos_ned_m=(1.0, 2.0)), "initial_pos_ned_m"), (dict(seed=-1), "seed")):
        with pytest.raises(ConfigError, match=key) as exc:
            WorldConfig(**kw)
        assert "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="batch"):
        World(WorldConfig(backend="scalar"), 2)
    w = World(WorldConfig(**CALM), 1)
    with pytest.raises(ConfigError, match="n_steps"):
        w.step(InnerSetpoint.level(1), 0)


def test_initial_state_and_clock():
    w = World(WorldConfig(), 2)
    tr = w.truth()
    np.testing.assert_allclose(tr.pos_ned_m, [[1.0, 1.0, -10.0]] * 2)
    np.testing.assert_allclose(tr.thrust_n, P.weight_n)
    assert w.time_s == 0.0 and w.armed.all()
    sp = InnerSetpoint.level(2, thrust_n=P.weight_n)
    for _ in range(7):
        w.step(sp, 3)
    assert w.steps == 21 and w.time_s == 21 * 1e-3
    d = w.deck_truth()
    h, r, a = w.deck.evaluate(w.time_s)
    np.testing.assert_allclose(d.heave_m, h, atol=1e-8)
    np.testing.assert_allclose(d.heave_rate_m_s, r, atol=1e-7)
    np.testing.assert_allclose(d.heave_accel_m_s2, a, atol=1e-5)
    np.testing.assert_allclose(d.pad_pos_ned_m[:, 2], -(1.0 + h), atol=1e-8)
    np.testing.assert_allclose(d.pad_vel_ned_m_s[:, 2], -r, atol=1e-7)
    np.testing.assert_allclose(d.pad_pos_ned_m[:, 0:2], 0.0)


def _fly(w, n_calls, targets):
    ol = OuterLoops(w.vehicle, w.batch)
    for _ in range(n_calls):
        tr = w.truth()
        w.step(ol.hold_setpoint(tr.pos_ned_m, tr.vel_ned_m_s, targets, 0.0, 0.02), 20)


@pytest.mark.slow
def test_batch_results_equal_single_runs():
    rng = np.random.default_rng(8)
    b = 3
    starts = np.array([[0.5, -0.3, -2.0], [2.0, 1.0, -1.8], [-1.0, 0.0, -3.0]])
    targets = starts + rng.normal(size=(b, 3)) * [0.5, 0.5, 0.0] + [0.0, 0.0, 1.5]  # descend onto the pad
    cfg = WorldConfig(backend="numpy", **CALM)
    wb = World(cfg, b)
    s = wb.state
    s[:, 0:3] = starts
    wb.set_state(s)
    _fly(wb, 150, targets)
    for i in range(b):
        w1 = World(WorldConfig(backend="scalar", **CALM), 1)
        s1 = w1.state
        s1[0, 0:3] = starts[i]
        w1.set_state(s1)
        _fly(w1, 150, targets[i:i + 1])
        np.testing.assert_allclose(w1.state[0], wb.state[i], rtol=1e-9, atol=1e-9)
        e1 = [(e.kind, round(e.time_s, 6)) for e in w1.finish()]
        eb = [(e.kind, round(e.time_s, 6)) for e in wb.contact_events() if e.index == i]
        assert e1 == eb
    assert any(e.kind == "touchdown" for e in wb.finish())


@pytest.mark.slow
def test_scalar_and_numpy_backends_agree_in_the_paper_sea():
    cfg = dict(seed=5)
    ws, wn = World(WorldConfig(backend="scalar", **cfg), 1), World(WorldConfig(backend="numpy", **cfg), 1)
    target = np.array([[1.0, 1.0, -10.0]])
    for w in (ws, wn):
        _fly(w, 100, target)
    np.testing.assert_allclose(ws.state, wn.state, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ws.deck_truth().heave_m, wn.deck_truth().heave_m)


def test_measurement_noise_is_bounded_by_e_and_vertical_vehicle_exact():
    w = World(WorldConfig(), 50)
    sp = InnerSetpoint.level(50, thrust_n=P.weight_n)
    dz, dvz, dxy = [], [], []
    for _ in range(20):
        w.step(sp, 5)
        tr, d = w.truth(), w.deck_truth()
        mv, md = w.measured_vehicle(), w.measured_deck()
        mv2 = w.measured_vehicle()
        np.testing.assert_array_equal(mv.pos_ned_m, mv2.pos_ned_m)  # one draw per time step
        np.testing.assert_array_equal(mv.pos_ned_m[:, 2], tr.pos_ned_m[:, 2])
        np.testing.assert_array_equal(mv.vel_ned_m_s[:, 2], tr.vel_ned_m_s[:, 2])
        np.testing.assert_array_equal(mv.q_ned_to_frd, tr.q_ned_to_frd)
        dz.append(md.pad_pos_ned_m[:, 2] - d.pad_pos_ned_m[:, 2])
        dvz.append(md.pad_vel_ned_m_s[:, 2] - d.pad_vel_ned_m_s[:, 2])
        dxy.append(mv.pos_ned_m[:, 0:2] - tr.pos_ned_m[:, 0:2])
    dz, dvz, dxy = np.array(dz), np.array(dvz), np.array(dxy)
    assert np.abs(dz).max() <= 0.141 + 1e-12 and np.abs(dvz).max() <= 0.141 + 1e-12
    assert 0.03 < dz.std() < 0.065 and 0.03 < dvz.std() < 0.065  # sigma = E / 3 = 0.047
    assert 0.03 < dxy.std() < 0.065


def test_disarm_spins_the_rotors_down():
    w = World(WorldConfig(**CALM), 1)
    w.set_armed(False)
    sp = InnerSetpoint.level(1, thrust_n=P.weight_n)
    w.step(sp, 200)
    tau = P.motor_time_constant_s
    np.testing.assert_allclose(w.truth().rotor_speed_rad_s, P.hover_rotor_speed_rad_s * math.exp(-0.2 / tau), rtol=1e-9)
    assert w.truth().accel_ned_m_s2[0, 2] > 9.0  # falling
    w.set_armed(True)
    w.step(sp, 200)
    assert w.truth().rotor_speed_rad_s.min() > 200.0


def test_stochastic_deck_mode_runs():
    w = World(WorldConfig(deck_mode="stochastic", seed=2), 2)
    sp = InnerSetpoint.level(2, thrust_n=P.weight_n)
    h = []
    for _ in range(50):
        w.step(sp, 20)
        h.append(w.deck_truth().heave_m)
    h = np.array(h)
    assert np.all(np.isfinite(h)) and h.std() > 0.05
    assert not np.allclose(h[:, 0], h[:, 1])


def test_ground_truth_record_round_trip(tmp_path):
    w = World(WorldConfig(initial_pos_ned_m=(0.0, 0.0, -1.35), **CALM), 2)
    w.set_armed([False, True])
    rec = GroundTruthRecorder(tmp_path / "run", w, chunk_samples=7, metadata={"note": "test"})
    sp = InnerSetpoint.level(2, thrust_n=P.weight_n)
    with rec:
        for _ in range(40):
            w.step(sp, 20)
            rec.sample(extra={"tick": w.steps})
        # a killed run: the chunks and events on disk can be read before close()
        partial = load_record(tmp_path / "run")
        assert partial["arrays"]["time_s"].shape == (35,)
        assert [e["kind"] for e in partial["events"]] == ["touchdown"]
    r = load_record(tmp_path / "run")
    a = r["arrays"]
    assert a["time_s"].shape == (40,)
    np.testing.assert_allclose(a["time_s"], 0.02 * np.arange(1, 41))
    assert a["pos_ned_m"].shape == (40, 2, 3) and a["q_ned_to_frd"].shape == (40, 2, 4)
    np.testing.assert_array_equal(a["extra_tick"], 20 * np.arange(1, 41))
    np.testing.assert_allclose(a["pos_ned_m"][-1], w.truth().pos_ned_m)
    assert a["landed"][-1].tolist() == [True, False]
    assert [e["kind"] for e in r["events"]] == ["touchdown"]
    assert r["metadata"]["note"] == "test" and r["metadata"]["closed"] is True
    assert r["metadata"]["world_config"]["physics_rate_hz"] == 1000.0
    assert not list((tmp_path / "run").glob("chunk_*.npz"))
