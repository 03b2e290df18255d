"""The clock: pacing maths and the lockstep state machine, with an injected wall clock."""

from __future__ import annotations

import pytest

from companion.errors import ConfigError
from sitl_bridge.clock import ClockConfig, ClockError, ClockMode, SimClock


class FakeWall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def make(mode, **kw):
    wall = FakeWall()
    clock = SimClock(ClockConfig(mode=mode, **kw), wall=wall)
    clock.start(0.0)
    return clock, wall


def test_realtime_maps_sim_time_to_wall_time_one_to_one():
    clock, wall = make(ClockMode.REALTIME)
    assert clock.wall_deadline(0.5) == pytest.approx(100.5)
    wall.t = 100.4
    assert clock.wall_deadline(1.0) == pytest.approx(101.0)


def test_speedup_divides_by_the_factor():
    clock, _ = make(ClockMode.SPEEDUP, speedup=4.0)
    assert clock.wall_deadline(2.0) == pytest.approx(100.5)


def test_selfstep_never_paces_and_never_waits():
    clock, _ = make(ClockMode.SELFSTEP)
    assert clock.wall_deadline(10.0) is None
    clock.on_setpoint(0, 0.0)
    clock.begin_frame(20)
    assert not clock.waiting


def test_a_late_paced_clock_reanchors_instead_of_bursting():
    clock, wall = make(ClockMode.REALTIME, max_lag_s=0.25)
    wall.t = 101.0  # 1 s behind for sim time 0.0
    assert clock.wall_deadline(0.0) == pytest.approx(101.0)
    assert clock.stats["pacing_overruns"] == 1
    assert clock.wall_deadline(0.1) == pytest.approx(101.1)


def test_lockstep_holds_the_world_until_the_first_setpoint():
    clock, _ = make(ClockMode.LOCKSTEP)
    assert clock.holding and not clock.locked and not clock.waiting
    assert clock.wall_deadline(0.0) is None  # not paced: the server does not advance at all
    clock.begin_frame(0)
    assert not clock.waiting                  # the start frame is not awaited
    clock.on_setpoint(0, 0.0)                 # the stream begins: the hold ends, locked
    assert not clock.holding and clock.locked and not clock.waiting
    clock.begin_frame(20)
    assert clock.waiting


def test_only_lockstep_holds():
    for mode in (ClockMode.REALTIME, ClockMode.SPEEDUP, ClockMode.SELFSTEP):
        clock, _ = make(mode)
        assert not clock.holding
    clock, _ = make(ClockMode.LOCKSTEP)
    clock.set_frames_enabled(False)  # a stream without frames (pacing) also ends the hold
    assert clock.holding
    clock.on_setpoint(0, 0.0)
    assert not clock.holding and not clock.locked and clock.wall_deadline(1.0) is not None


def test_lockstep_paces_until_a_setpoint_stream_begins_without_the_hold():
    clock, _ = make(ClockMode.LOCKSTEP, hold_at_start=False)
    assert not clock.locked and not clock.holding
    assert clock.wall_deadline(1.0) == pytest.approx(101.0)
    clock.begin_frame(1000)
    assert not clock.waiting
    clock.on_setpoint(1000, 1.0)   # the stream begins
    assert clock.locked and clock.wall_deadline(2.0) is None


def test_lockstep_waits_for_the_setpoint_answering_the_frame():
    clock, wall = make(ClockMode.LOCKSTEP, lockstep_timeout_s=0.2)
    clock.on_setpoint(0, 0.0)
    clock.begin_frame(20)
    assert clock.waiting
    assert clock.frame_deadline() == pytest.approx(100.2)
    clock.on_setpoint(0, 0.02)     # answers an older frame: still waiting
    assert clock.waiting
    clock.on_setpoint(20, 0.02)
    assert not clock.waiting
    assert clock.stats["lockstep_releases"] == 1 and clock.stats["lockstep_frames"] == 1


def test_three_timeouts_free_run_until_setpoints_resume():
    clock, wall = make(ClockMode.LOCKSTEP, lockstep_timeout_s=0.2, max_consecutive_timeouts=3)
    clock.on_setpoint(0, 0.0)
    for i in range(1, 4):
        clock.begin_frame(20 * i)
        assert clock.waiting
        wall.t += 0.2
        clock.on_timeout(0.02 * i)
    assert clock.stats["lockstep_timeouts"] == 3 and clock.stats["lockstep_freerun_entries"] == 1
    assert not clock.locked
    # free-running is paced again, anchored where it stopped waiting
    assert clock.wall_deadline(0.06) == pytest.approx(wall.t)
    assert clock.wall_deadline(0.56) == pytest.approx(wall.t + 0.5)
    clock.begin_frame(80)
    assert not clock.waiting
    clock.on_setpoint(80, 0.08)     # resumed
    assert clock.locked and clock.consecutive_timeouts == 0
    clock.begin_frame(100)
    assert clock.waiting


def test_a_release_resets_the_consecutive_timeout_count():
    clock, wall = make(ClockMode.LOCKSTEP, max_consecutive_timeouts=3)
    clock.on_setpoint(0, 0.0)
    for i in range(1, 10):
        clock.begin_frame(20 * i)
        if i % 3 == 0:
            clock.on_setpoint(20 * i, 0.02 * i)
        else:
            clock.on_timeout(0.02 * i)
    assert clock.locked and clock.stats["lockstep_freerun_entries"] == 0


def test_no_frames_no_lock():
    clock, _ = make(ClockMode.LOCKSTEP)
    clock.on_setpoint(0, 0.0)
    clock.set_frames_enabled(False)
    assert not clock.locked and clock.wall_deadline(1.0) is not None
    clock.set_frames_enabled(True)
    assert clock.locked


def test_duration_and_option_validation():
    clock, _ = make(ClockMode.REALTIME, duration_s=2.0)
    assert not clock.finished(1.999) and clock.finished(2.0)
    with pytest.raises(ClockError, match="speedup"):
        ClockConfig(speedup=0.0)
    with pytest.raises(ConfigError, match="lockstep timeout"):
        ClockConfig(lockstep_timeout_s=-1)
    with pytest.raises(ConfigError, match="duration"):
        ClockConfig(duration_s=float("nan"))
    with pytest.raises(ConfigError, match="realtime, speedup, lockstep, selfstep"):
        ClockMode.parse("warp")
    assert ClockMode.parse("LOCKSTEP") is ClockMode.LOCKSTEP
