"""The daemon against a scripted fake autopilot and ship (in memory, simulated clock).

Every phase of the landing, each wave-off cause as the daemon meets it, bad packets, the
engage refusal, ArduPilot's GUID_OPTIONS, and the shutdown path.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.daemon import Daemon, DaemonConfig, ExitCode
from companion.link import CompanionLink, LinkConfig, Transport
from companion.logs import RunLogs, read_ticks
from companion.params import load_vehicle
from companion.profile import load_profile
from companion.statemachine import Phase

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import FakeWorld, WorldConfig, paper_gains, run_lockstep  # noqa: E402

SHORT = dict(track_duration_s=3.0, descent_duration_s=15.0, retry_track_duration_s=2.0)


def build(kind="px4", log_dir=None, link_timeout_s=5.0, world_kw=None, **profile_kw):
    world = FakeWorld(WorldConfig(kind=kind, **(world_kw or {})))
    prof = dataclasses.replace(load_profile(), **{**SHORT, **profile_kw})
    clock = lambda: world.t  # noqa: E731 - the simulated clock stands in for the wall clock
    logs = RunLogs(log_dir).open() if log_dir is not None else None
    link = CompanionLink(Transport(world.companion_conn, tlog=logs.tlog if logs else None), None, LinkConfig(),
                         clock=clock)
    d = Daemon(DaemonConfig(prof, load_vehicle(), paper_gains(), link_timeout_s=link_timeout_s), link, logs, clock=clock)
    d._start_wall = clock()
    return d, world


def phases(d):
    return [tr[2] for tr in d.transitions]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_full_landing(kind, tmp_path):
    d, w = build(kind, log_dir=tmp_path)
    run_lockstep(d, w, 60.0)
    d.shutdown()
    assert phases(d) == ["STREAM", "ENGAGE", "CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"]
    assert d.exit_code is ExitCode.LANDED
    assert abs(w.touchdown_speed) < 0.2 and w.touchdown_lateral < 0.2
    assert not w.armed
    # the wire contract: every setpoint echoes a telemetry time, the monitor is published
    assert len(w.sp_times) > 500 and all(t % 20 == 0 for t in w.sp_times)
    assert {"ell_V", "ell_e1", "ell_e2"} <= set(w.named)
    assert any("TOUCHDOWN" in t for t in w.texts)
    assert (511, 32.0, 20000.0) in [(c, p1, p2) for c, p1, p2 in w.commands]
    if kind == "ardupilot":
        assert int(w.params["GUID_OPTIONS"][0]) & 8
        assert (176, 1.0, 20.0) in w.commands
    else:
        assert (176, 1.0, 6.0) in w.commands
    assert d.thrust_map.hover_source in ("MPC_THR_HOVER", "MOT_THST_HOVER")
    cols = read_ticks(tmp_path / "ticks.csv")
    assert len(cols["t_s"]) == d.ticks and cols["phase"][-1] in ("TOUCHDOWN", "DONE")
    assert (tmp_path / "companion.tlog").stat().st_size > 10000
    assert (tmp_path / "run.json").exists()


def test_dead_link_fails_with_the_link_code():
    d, w = build(world_kw=dict(send_heartbeat=False), link_timeout_s=2.0)
    run_lockstep(d, w, 5.0)
    d.shutdown()
    assert d.phase is Phase.FAILED and "HEARTBEAT" in d.phase_reason
    assert d.exit_code is ExitCode.LINK
    assert w.t < 3.0


@pytest.mark.slow
def test_deck_outage_in_the_descent_waves_off_and_retries(tmp_path):
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.DESCEND and d.link.telemetry_s > 12.0)
    w.cfg.deck_alive = False
    run_lockstep(d, w, 3.0)
    assert d.phase is Phase.WAVE_OFF and "deck data stale" in d.phase_reason
    h_before = -w.pos[2]
    w.cfg.deck_alive = True
    run_lockstep(d, w, 60.0)
    d.shutdown()
    assert phases(d)[-5:] == ["CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"]
    assert d.attempts == 2 and h_before > 0


def test_error_leaving_the_ellipsoid_in_the_descent_waves_off():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.DESCEND and d.link.telemetry_s > 12.0)
    w.cfg.deck_offset_m = 1.5  # the deck sensor jumps: the measured e1 leaves P_noise
    run_lockstep(d, w, 2.0, stop_when=lambda d, w: d.phase is Phase.WAVE_OFF)
    assert d.phase is Phase.WAVE_OFF and "ellipsoid" in d.phase_reason


def test_stale_attitude_is_invalid_input_and_waves_off():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK)
    w.cfg.attitude_alive = False
    run_lockstep(d, w, 2.0, stop_when=lambda d, w: d.phase is Phase.WAVE_OFF)
    assert d.phase is Phase.WAVE_OFF and "invalid input" in d.phase_reason


@pytest.mark.slow
def test_no_retries_left_holds():
    d, w = build(max_retries=0)
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.DESCEND)
    w.cfg.deck_alive = False
    run_lockstep(d, w, 30.0, stop_when=lambda d, w: d.phase is Phase.HOLD)
    assert d.phase is Phase.HOLD
    w.cfg.deck_alive = True
    run_lockstep(d, w, 5.0)
    assert d.phase is Phase.HOLD  # holds: no landing attempt is left
    assert -w.pos[2] > 8.0


@pytest.mark.slow
def test_bad_packets_are_counted_and_never_stop_the_loop():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK)
    for _ in range(5):
        w.nan_next = True
        w.garbage_next = True
        run_lockstep(d, w, 0.04)
    run_lockstep(d, w, 60.0)
    d.shutdown()
    assert d.phase is Phase.DONE
    assert d.link.rejected.get("LOCAL_POSITION_NED:not_finite", 0) >= 5
    assert d.link.ap.counters["bad_data"] >= 1


def test_offboard_refused_fails_after_the_attempts():
    d, w = build(world_kw=dict(offboard_needs_stream_s=1e9))
    run_lockstep(d, w, 40.0)
    assert d.phase is Phase.FAILED and "refused" in d.phase_reason
    assert sum(1 for c in w.commands if c[0] == 176) >= d.profile.max_engage_attempts
    d.shutdown()
    assert d.exit_code is ExitCode.ABORTED


def test_ardupilot_guid_options_that_cannot_be_set_fail_the_setup():
    d, w = build("ardupilot", world_kw=dict(param_set_works=False))
    run_lockstep(d, w, 20.0)
    d.shutdown()
    assert d.phase is Phase.FAILED and "GUID_OPTIONS" in d.phase_reason
    assert d.exit_code is ExitCode.LINK
    assert w.mode == "hold"  # never engaged


@pytest.mark.slow
def test_stop_while_flying_sends_the_safe_setpoint_and_asks_for_hold(tmp_path):
    d, w = build(log_dir=tmp_path)
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 6.0)
    d.request_stop("signal SIGTERM")
    d.shutdown()
    w.receive()
    q, rates, thrust, mask = w.sp
    assert np.allclose(q, d.safe_setpoint()[0]) and thrust == pytest.approx(d.thrust_map.hover_command)
    assert w.commands[-1][0] == 176 and w.commands[-1][2] == 4.0  # PX4 AUTO (.LOITER)
    assert d.exit_code is ExitCode.ABORTED
    cols = read_ticks(tmp_path / "ticks.csv")
    assert len(cols["t_s"]) == d.ticks  # the last record is the last tick computed
    assert cols["t_s"][-1] == pytest.approx(d.link.telemetry_s)


def outage(d, world, seconds: float, failsafe_after_s: float = 1.0) -> None:
    """Nothing crosses the link for ``seconds``; the fake autopilot fails safe into its hold mode
    ``failsafe_after_s`` after the last setpoint (PX4's COM_OF_LOSS_T)."""
    dt = 1.0 / world.cfg.rate_hz
    end = world.t + seconds
    while world.t < end:
        world.ap_conn.inbox.clear()
        world.companion_conn.inbox.clear()
        d.step(wait_s=0.0)
        world.ap_conn.inbox.clear()  # what the companion sent is lost
        if world.t - world.last_sp_t > failsafe_after_s:
            world.mode = "hold"
        world.step(dt)


@pytest.mark.slow
@pytest.mark.parametrize("seconds", [2.0, 4.0])  # found on the telemetry gap / on the wall clock
def test_autopilot_link_outage_stops_commanding_then_resumes_from_a_climb(seconds, tmp_path):
    d, w = build(log_dir=tmp_path)
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.DESCEND and d.link.telemetry_s > 12.0)
    n_sp = len(w.sp_times)
    outage(d, w, seconds)
    assert len(w.sp_times) == n_sp and w.mode == "hold"
    run_lockstep(d, w, 0.1)
    assert d.phase is Phase.LINK_LOST and "link lost" in d.phase_reason
    n_sp = len(w.sp_times)
    run_lockstep(d, w, d.profile.link_settle_s - 0.3)
    assert d.phase is Phase.LINK_LOST and len(w.sp_times) == n_sp  # settling: still not commanding
    run_lockstep(d, w, 60.0)
    d.shutdown()
    assert phases(d)[-8:] == ["LINK_LOST", "STREAM", "ENGAGE", "CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "DONE"]
    assert d.exit_code is ExitCode.LANDED and d.attempts == 2 and d.link_losses == 1 and d.resumes == 1
    cols = read_ticks(tmp_path / "ticks.csv")
    assert "LINK_LOST" in cols["phase"]


@pytest.mark.slow
def test_autopilot_link_outage_with_hold_leaves_the_vehicle_in_the_autopilot_hold():
    d, w = build(on_link_loss="hold")
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 6.0)
    outage(d, w, 2.0)
    w.mode = "offboard"  # an autopilot that did not fail safe (yet): the companion asks for its hold
    run_lockstep(d, w, 5.0)
    d.shutdown()
    assert phases(d)[-2:] == ["LINK_LOST", "FAILED"] and "on_link_loss: hold" in d.phase_reason
    assert w.mode == "hold" and w.commands[-1][:2] == (176, 1.0) and d.exit_code is ExitCode.ABORTED


def test_a_mode_change_without_an_outage_is_a_takeover_not_resumed():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 6.0)
    w.mode = "hold"  # a pilot or a ground station took the vehicle
    n_cmd = len(w.commands)
    run_lockstep(d, w, 3.0)
    assert d.phase is Phase.FAILED and "left offboard" in d.phase_reason and d.link_losses == 0
    assert w.commands[n_cmd:] == []  # no mode request over the takeover: the companion never fights it


def test_giving_up_a_vehicle_still_in_offboard_asks_for_the_hold_mode():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 6.0)
    n_cmd = len(w.commands)
    d._enter(Phase.FAILED, "test: the companion gives up", None)  # noqa: SLF001 - any FAILED cause
    w.receive()
    assert (176, 1.0, 4.0) in w.commands[n_cmd:]  # PX4 AUTO (.LOITER): still ours, so handed over


@pytest.mark.parametrize("kind,param,before", [("px4", "COM_OF_LOSS_T", 1.0), ("ardupilot", "GUID_TIMEOUT", 3.0)])
def test_setup_sets_the_autopilot_setpoint_timeout(kind, param, before):
    d, w = build(kind)
    assert w.params[param][0] == before
    run_lockstep(d, w, 10.0, stop_when=lambda d, w: d.phase is Phase.CLIMB)
    assert w.params[param][0] == pytest.approx(d.profile.autopilot_setpoint_timeout_s)
    assert d.setpoint_timeout["state"] == ("verified" if before == d.profile.autopilot_setpoint_timeout_s
                                           else "set and verified")


RETURN = {"COM_OBL_RC_ACT": 3.0, "COM_FAIL_ACT_T": 0.0, "RTL_CONE_ANG": 0.0, "RTL_LAND_DELAY": -1.0}


@pytest.mark.parametrize("action", ["return", "leave"])
def test_setup_sets_px4_offboard_loss_to_return_and_never_land(action):
    d, w = build("px4", offboard_loss_action=action)
    before = {k: w.params[k][0] for k in RETURN}
    run_lockstep(d, w, 10.0, stop_when=lambda d, w: d.phase is Phase.CLIMB)
    assert d.phase is Phase.CLIMB
    now = {k: w.params[k][0] for k in RETURN}
    if action == "return":
        assert now == RETURN and d.offboard_loss["action"] == "return"
        assert [r["state"] for r in d.offboard_loss["params"]] == ["set and verified"] * 4
    else:
        assert now == before and d.offboard_loss["params"] == []


def test_offboard_loss_settings_that_cannot_be_set_are_recorded_not_fatal():
    d, w = build("px4", world_kw=dict(param_set_works=False))
    run_lockstep(d, w, 10.0, stop_when=lambda d, w: d.phase is Phase.STREAM)
    assert d.setup_done and d.offboard_loss["action"] == "return (incomplete)"
    assert all(r["state"].startswith("not set") for r in d.offboard_loss["params"])


def test_ardupilot_has_no_return_failsafe_to_set():
    d, w = build("ardupilot")
    run_lockstep(d, w, 10.0, stop_when=lambda d, w: d.phase is Phase.STREAM)
    assert d.setup_done and d.offboard_loss["params"] == [] and "none" in d.offboard_loss["action"]


@pytest.mark.slow
def test_telemetry_that_stops_while_heartbeats_go_on_is_a_link_loss():
    d, w = build()
    run_lockstep(d, w, 60.0, stop_when=lambda d, w: d.phase is Phase.TRACK and d.link.telemetry_s > 6.0)
    dt = 1.0 / w.cfg.rate_hz
    for _ in range(int(4.0 / dt)):  # HEARTBEAT only, no telemetry, for 4 s
        if w.t >= w._next_hb:
            w.ap_conn.mav.heartbeat_send(2, 12, 129, w.custom_mode(), 4)
            w._next_hb = w.t + 1.0
        d.step(wait_s=0.0)
        w.receive()
        w.step(dt)
    assert d.phase is Phase.LINK_LOST and "link lost" in d.phase_reason


@pytest.mark.slow
def test_controller_option_selects_the_pid_baseline_and_keeps_it_on_reconfigure():
    from companion.autopilot import AutopilotKind
    from companion.control.baseline import PIDLandingController
    from companion.gainfile import default_gain_file_path, load_gain_file

    world = FakeWorld(WorldConfig())
    clock = lambda: world.t  # noqa: E731
    link = CompanionLink(Transport(world.companion_conn), None, LinkConfig(), clock=clock)
    cfg = DaemonConfig(load_profile(), load_vehicle(), load_gain_file(default_gain_file_path()), controller="pid")
    d = Daemon(cfg, link, None, clock=clock)
    assert isinstance(d.controller, PIDLandingController)
    d.configure(AutopilotKind.ARDUPILOT, 0.4, "MOT_THST_HOVER")  # what setup does
    assert isinstance(d.controller, PIDLandingController) and d.thrust_map.hover_thrust == 0.4
    ie = Daemon(dataclasses.replace(cfg, controller="ie"), link, None, clock=clock)
    assert type(ie.controller).__name__ == "LandingController"


def _loaded_run(time_source: str, seed: int, seconds: float = 8.0):
    """A landing's first seconds with the wall clock decoupled from the frames, as on a loaded
    machine: between two frames the loop passes 1-4 times and the wall clock advances 0.1-1.8
    frame periods in all. Returns the transitions and, for every command or parameter message the
    daemon sent once its setpoints flow, whether it went out inside a tick before that tick's
    setpoint (before the first setpoint a lockstep simulator holds its world at t = 0, and the
    set-up runs there at every loop pass)."""
    rng = np.random.default_rng(seed)
    world = FakeWorld(WorldConfig(kind="px4"))
    wall = [100.0]
    clock = lambda: wall[0]  # noqa: E731
    link = CompanionLink(Transport(world.companion_conn), None, LinkConfig(), clock=clock)
    prof = dataclasses.replace(load_profile(), **SHORT)
    d = Daemon(DaemonConfig(prof, load_vehicle(), paper_gains(), time_source=time_source), link, None, clock=clock)
    d._start_wall = clock()
    sends: list[tuple[str, bool]] = []
    state = {"in_tick": False, "sp_sent": False, "streaming": False}
    send, tick, send_sp = link._send, d._tick, link.send_setpoint  # noqa: SLF001

    def spy_send(msg, ship_too=False):  # noqa: ANN001
        if state["streaming"] and msg.get_type() in ("COMMAND_LONG", "PARAM_REQUEST_READ", "PARAM_SET"):
            sends.append((msg.get_type(), state["in_tick"] and not state["sp_sent"]))
        send(msg, ship_too)

    def spy_tick(pos):  # noqa: ANN001
        state.update(in_tick=True, sp_sent=False)
        try:
            tick(pos)
        finally:
            state["in_tick"] = False

    def spy_sp(*a, **k):  # noqa: ANN002, ANN003
        state["sp_sent"] = state["streaming"] = True
        send_sp(*a, **k)

    link._send, d._tick, link.send_setpoint = spy_send, spy_tick, spy_sp  # noqa: SLF001
    dt = 1.0 / world.cfg.rate_hz
    while world.t < seconds and not d.phase.terminal:
        world.send_frame()
        passes = int(rng.integers(1, 5))
        for share in rng.dirichlet(np.ones(passes)):
            d.step(wait_s=0.0)
            world.receive()
            wall[0] += share * dt * rng.uniform(0.1, 1.8)
        if world.sp_times:  # as a lockstep simulator: held at t = 0 until the first setpoint
            world.step(dt)
    return d.transitions, sends


@pytest.mark.slow
def test_frame_driven_daemon_decides_at_frames_whatever_the_wall_clock():
    """time_source telemetry (lockstep): the set-up and engage requests go out only inside a tick,
    before its setpoint, and the landing's transitions are the same frame by frame for two
    different wall-clock histories."""
    tr_a, sends_a = _loaded_run("telemetry", seed=1)
    tr_b, sends_b = _loaded_run("telemetry", seed=2)
    assert [p for _, _, p, _ in tr_a][:4] == ["STREAM", "ENGAGE", "CLIMB", "TRACK"]
    assert len(sends_a) >= 1 and all(ok for _, ok in sends_a + sends_b)  # DO_SET_MODE (the fake starts armed)
    assert tr_a == tr_b and [k for k, _ in sends_a] == [k for k, _ in sends_b]
    # the default (a real autopilot): the requests also go out between ticks
    _, sends_w = _loaded_run("wall", seed=1)
    assert not all(ok for _, ok in sends_w)


def test_unknown_time_source_is_refused():
    with pytest.raises(ValueError, match="time_source 'gps'"):
        DaemonConfig(load_profile(), load_vehicle(), paper_gains(), time_source="gps")
