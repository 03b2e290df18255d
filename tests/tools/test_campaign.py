"""The in-process Monte Carlo campaign (tools/campaign/): persona mapping, determinism, Dask."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.params import load_vehicle
from tools import campaign as cp


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def test_persona_thrust_is_the_firmware_mapping(vehicle):
    from sitl_bridge.personas import AttitudeSetpoint, VehicleView, make_persona

    px4 = cp.PersonaThrust("px4", vehicle)
    ap = cp.PersonaThrust("ardupilot", vehicle)
    assert px4.thrust0_n == 0.0 and px4.thrust_span_n == pytest.approx(vehicle.max_thrust_n)
    assert not px4.angle_boost and ap.angle_boost
    assert px4.rate_mask.tolist() == [0.0, 0.0, 1.0]  # PX4 attitude mode: yaw-rate feed-forward only
    assert ap.rate_mask.tolist() == [1.0, 1.0, 1.0]  # ArduPilot type_mask 0: all rates
    assert int(ap.persona.params["GUID_OPTIONS"]) & 8  # thrust as throttle, as the companion sets it
    assert px4.hover == pytest.approx(vehicle.hover_thrust_norm)
    # a batch of commands maps as the persona maps each one
    persona = make_persona("ardupilot", vehicle)
    persona.params.set("GUID_OPTIONS", 8.0)

    class Cmd:
        q_ned_to_frd = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
        body_rates_frd_rad_s = np.array([[0.1, 0.2, 0.3]] * 3)
        thrust = np.array([-0.2, 0.37, 1.4])

    sp = ap.inner_setpoint(Cmd, np.ones(3, dtype=bool))
    import dataclasses

    vv = VehicleView(**{f.name: (np.array([1.0, 0, 0, 0]) if f.name.startswith("q") else
                                 0.5 if f.name == "thrust_norm" else np.zeros(3)) for f in dataclasses.fields(VehicleView)})
    for i, th in enumerate(Cmd.thrust):
        d = persona.demand_from_setpoint(AttitudeSetpoint(0, 1, 1, 0, (1.0, 0, 0, 0), 0.1, 0.2, 0.3, float(th)), vv)
        assert sp.thrust_n[i] == pytest.approx(d.thrust_n)
        assert bool(sp.angle_boost[i]) == d.angle_boost
    off = ap.inner_setpoint(Cmd, np.array([True, False, True]))
    assert off.thrust_n[1] == 0.0 and off.body_rate_ff_frd_rad_s[1].tolist() == [0.0, 0.0, 0.0]


def _task(**kw):
    base = dict(seed=3, sea="paper", persona="px4", controller="ie", gain_file="paper", batch=3,
                horizon_s=12.0, keep_series=True)
    base.update(kw)
    return cp.BatchTask(**base)


@pytest.mark.slow
def test_a_batch_is_deterministic_for_its_seed():
    a, b = cp.run_batch(_task(horizon_s=10.0)), cp.run_batch(_task(horizon_s=10.0))
    c = cp.run_batch(_task(seed=4, horizon_s=10.0))
    assert np.array_equal(a["series"]["e1_m"], b["series"]["e1_m"])
    assert np.array_equal(a["series"]["heave_m"], b["series"]["heave_m"])
    assert not np.allclose(a["series"]["heave_m"], c["series"]["heave_m"])
    # members differ from each other (independent seas), the same seed gives the same rows
    assert not np.allclose(a["series"]["heave_m"][:, 0], a["series"]["heave_m"][:, 1])
    for ra, rb in zip(a["rows"], b["rows"], strict=True):
        assert {k: v for k, v in ra.items() if not (isinstance(v, float) and math.isnan(v))} == \
               {k: v for k, v in rb.items() if not (isinstance(v, float) and math.isnan(v))}


@pytest.mark.slow
def test_pid_and_ie_meet_the_same_sea():
    ie = cp.run_batch(_task(horizon_s=10.0))
    pid = cp.run_batch(_task(horizon_s=10.0, controller="pid"))
    assert np.array_equal(ie["series"]["heave_m"], pid["series"]["heave_m"])
    assert not np.allclose(ie["series"]["e1_m"][-50:], pid["series"]["e1_m"][-50:])


@pytest.mark.slow
def test_full_landings_in_process_touch_down_within_the_bound():
    out = cp.run_batch(cp.BatchTask(seed=0, sea="paper", persona="ardupilot", controller="ie", gain_file="paper",
                                    batch=2, horizon_s=130.0))
    for r in out["rows"]:
        assert r["touched_down"] and not r["deck_strike"] and r["final_phase"] == "DONE"
        assert 0.0 < r["touchdown_impulse_n_s"] < r["impulse_bound_n_s"]
        assert r["share_inside_p_noise"] == 1.0
        assert 10.0 < abs(r["mean_pitch_deg"]) < 20.0  # the 15.4 m/s wind's lean
        assert r["lateral_error_at_touchdown_m"] < 0.3
        assert r["success"]
    assert out["stats"]["simulated_s"] < 130.0  # the batch ended when every landing was done


@pytest.mark.slow
def test_dask_local_cluster_gives_the_in_process_results():
    distributed = pytest.importorskip("distributed")
    tasks = [_task(horizon_s=10.0, batch=2, batch_index=j, keep_series=False) for j in range(2)]
    local = cp.run_tasks(tasks, workers=1, progress=False)
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1, protocol="tcp://",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cl:
        assert cl.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = cp.run_tasks(tasks, dask_address=cl.scheduler_address, progress=False)  # as --dask tcp://...
    for a, b in zip(local, remote, strict=True):
        for ra, rb in zip(a["rows"], b["rows"], strict=True):
            assert ra["max_abs_e1_m"] == rb["max_abs_e1_m"] and ra["world_seed"] == rb["world_seed"]
    assert local[0]["rows"][0]["world_seed"] != local[1]["rows"][0]["world_seed"]


@pytest.mark.slow
def test_outputs_csv_summary_and_plots(tmp_path):
    res = cp.run_tasks([_task(horizon_s=10.0, batch=2, keep_series=False)], workers=1, progress=False)
    doc = cp.write_outputs(res, tmp_path, plots=True)
    rows = cp.read_csv(tmp_path / "landings.csv")
    assert len(rows) == 2 and rows[0]["persona"] == "px4"
    assert doc["summary"][0]["landings"] == 2 and doc["summary"][0]["touched_down"] == 0
    for name in ("impulse_per_sea_state.png", "success_rate.png", "wave_offs.png", "share_inside_ellipsoid.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_bad_specs_are_rejected():
    for kw, text in ((dict(seas=["9"]), "sea state"), (dict(personas=["betaflight"]), "persona"),
                     (dict(controllers=["mpc"]), "controller"), (dict(n=0), "--n"),
                     (dict(gain_files=["/nonexistent.yaml"]), "nonexistent")):
        with pytest.raises((cp.CampaignError, ValueError, OSError), match=text):
            cp.CampaignSpec(**kw).tasks()
    assert cp.main(["--sea-states", "9", "--quiet"]) == 2
    assert cp.main(["--workers", "3"]) == 2


@pytest.mark.slow
def test_tasks_split_cells_into_batches():
    t = cp.CampaignSpec(n=5, batch=2, personas=["px4", "ardupilot"], controllers=["ie", "pid"]).tasks()
    assert len(t) == 2 * 2 * 3 and sum(x.batch for x in t) == 20
    pid = [x for x in t if x.controller == "pid"]
    assert pid[0].pid is not None and pid[0].pid["kp"] > 0
    # same seed, sea and batch index -> same world for every persona and controller
    assert len({x.world_seed for x in t if x.batch_index == 0}) == 1
