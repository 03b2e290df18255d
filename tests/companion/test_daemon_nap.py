"""The receive loop's nap (companion.daemon_nap) on a fake clock: the loop of Daemon.step (wait,
poll, after_poll) against a scripted arrival of datagrams, time advanced only by the fakes."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pytest

from companion.daemon import Daemon, DaemonConfig
from companion.daemon_nap import (
    NAP_FRACTION,
    NAP_HOLDOFF_FRAMES,
    NAP_MAX_S,
    NAP_MIN_INTERVAL_S,
    NAP_WINDOW,
    RxNap,
)
from companion.link import CompanionLink, LinkConfig, Transport
from companion.params import load_vehicle
from companion.profile import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import FakeWorld, WorldConfig, paper_gains  # noqa: E402


class Source:
    """Datagrams at scripted times: ``(t, is_frame)``; the clock moves only by the waits."""

    def __init__(self, arrivals: list[tuple[float, bool]]):
        self.arrivals = sorted(arrivals)
        self.t = 0.0
        self.selects = 0  # the wake-ups a select returned for (datagrams, not timeouts)
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.t

    def sleep(self, d: float) -> None:
        assert 0.0 < d <= NAP_MAX_S
        self.sleeps.append(d)
        self.t += d

    def wait_readable(self, timeout_s: float) -> bool:
        if self.arrivals and self.arrivals[0][0] <= self.t:
            self.selects += 1
            return True
        nxt = self.arrivals[0][0] if self.arrivals else float("inf")
        if nxt <= self.t + timeout_s:
            self.t = nxt
            self.selects += 1
            return True
        self.t += timeout_s
        return False

    def poll(self) -> list[tuple[float, bool]]:
        out = []
        while self.arrivals and self.arrivals[0][0] <= self.t:
            out.append(self.arrivals.pop(0))
        return out


def run(src: Source, nap: RxNap, until_s: float, tick_s: float = 0.0005,
        armed: list[bool] | None = None) -> list[tuple[float, float]]:
    """Daemon.step's use of the nap; returns (arrival, served) of every frame (``armed``: whether
    a nap was armed after each frame)."""
    served = []
    while src.t < until_s:
        nap.wait(src, 0.05)
        got = [a for a in src.poll() if a[1]]
        rx = None
        if got:
            served.append((got[-1][0], src.t))
            rx = src.t  # the frame's rx_wall_s: when the poll read it
            src.t += tick_s  # the tick
        nap.after_poll(rx)
        if got and armed is not None:
            armed.append(nap.armed)
    return served


def frames(period_s: float, n: int, t0: float = 0.01) -> list[tuple[float, bool]]:
    return [(t0 + k * period_s, True) for k in range(n)]


@pytest.mark.parametrize("period_s", [0.0005, 0.002, 0.005, NAP_MIN_INTERVAL_S * 0.95])
def test_no_nap_when_frames_come_faster_than_the_threshold(period_s):
    """Lockstep / faster than real time: the frames back to back, never a nap, each served at once."""
    src = Source(frames(period_s, 400))
    nap = RxNap(True, src.clock, src.sleep)
    served = run(src, nap, 400 * period_s + 0.1, tick_s=0.0)
    assert not src.sleeps and nap.naps == 0
    assert len(served) == 400 and all(s == a for a, s in served)


def test_a_single_fast_interval_in_the_window_keeps_it_off():
    arr = frames(0.02, 40)
    arr[4] = (arr[3][0] + 0.002, True)  # one frame close behind the one before (no nap yet)
    src = Source(arr)
    nap = RxNap(True, src.clock, src.sleep)
    naps: list[bool] = []
    served = run(src, nap, 1.0, armed=naps)
    assert len(naps) == 40 and all(s == a for a, s in served)
    assert not any(naps[:4 + NAP_WINDOW])  # off while the short interval is in the window
    assert all(naps[4 + NAP_WINDOW:])  # on once it has left it


def test_real_time_frames_nap_and_other_streams_stop_waking_the_loop():
    """50 Hz frames with a 100 Hz stream and a 30 Hz one in between: after the window fills, one
    nap per frame, every frame served on arrival, far fewer wake-ups than datagrams."""
    def arrivals():
        out = frames(0.02, 250)
        out += [(0.01 + 0.002 + k * 0.01, False) for k in range(500)]  # ATTITUDE-like, 100 Hz
        out += [(0.013 + k / 30.0, False) for k in range(150)]
        return out

    base = Source(arrivals())
    run(base, RxNap(False, base.clock, base.sleep), 5.0)
    src = Source(arrivals())
    nap = RxNap(True, src.clock, src.sleep)
    served = run(src, nap, 5.0)
    assert len(served) == 250 and all(s == a for a, s in served)  # never a frame late
    assert nap.naps >= 250 - NAP_WINDOW - 2 and nap.early == 0
    assert all(d <= NAP_FRACTION * 0.02 + 1e-12 for d in src.sleeps)
    assert src.selects < 0.6 * base.selects  # the other streams read in the nap's drain


def test_a_frame_early_during_a_nap_is_served_at_its_end_then_no_nap_for_a_while():
    arr = frames(0.02, 400)
    early_at = arr[100][0] - 0.015  # 15 ms early: inside the nap after frame 99
    arr[100] = (early_at, True)
    src = Source(arr)
    nap = RxNap(True, src.clock, src.sleep)
    armed: list[bool] = []
    served = run(src, nap, 9.0, armed=armed)
    lat = {a: s - a for a, s in served}
    assert lat[early_at] > 0.0  # it waited for the nap's end ...
    assert lat[early_at] <= min(NAP_FRACTION * 0.02, NAP_MAX_S) + 1e-12  # ... and no longer than the nap
    assert all(v == 0.0 for a, v in lat.items() if a != early_at)  # every other frame on arrival
    assert nap.early == 1
    # then no nap for the hold-off (and the window to fill again), then naps again
    k = [a for a, _s in served].index(early_at)
    assert all(armed[NAP_WINDOW:k])  # napping before it
    assert not any(armed[k:k + NAP_WINDOW])  # the early frame, the hold-off (2) and the window again
    assert all(armed[k + NAP_WINDOW:])  # then again


def test_every_nap_is_bounded_by_the_loops_wait():
    src = Source(frames(0.2, 30))  # 5 Hz: 60 % would be 120 ms
    nap = RxNap(True, src.clock, src.sleep)
    run(src, nap, 6.0)
    assert src.sleeps and max(src.sleeps) <= NAP_MAX_S
    src2 = Source(frames(0.02, 30))
    nap2 = RxNap(True, src2.clock, src2.sleep)
    for _ in range(400):
        nap2.wait(src2, 0.004)  # a wait shorter than the nap: the nap is cut to it
        got = [a for a in src2.poll() if a[1]]
        nap2.after_poll(src2.t if got else None)
    assert src2.sleeps and max(src2.sleeps) <= 0.004


def _daemon(time_source: str, rx_nap: bool = True) -> Daemon:
    world = FakeWorld(WorldConfig())
    clock = lambda: world.t  # noqa: E731
    link = CompanionLink(Transport(world.companion_conn), None, LinkConfig(), clock=clock)
    prof = dataclasses.replace(load_profile())
    return Daemon(DaemonConfig(prof, load_vehicle(), paper_gains(), time_source=time_source, rx_nap=rx_nap),
                  link, None, clock=clock)


def test_on_by_default_with_the_wall_clock_never_frame_driven():
    assert DaemonConfig(load_profile(), load_vehicle(), paper_gains()).rx_nap is True
    assert _daemon("wall")._nap.enabled
    assert not _daemon("wall", rx_nap=False)._nap.enabled
    assert not _daemon("telemetry")._nap.enabled  # lockstep decisions stay bit for bit
    nap = _daemon("telemetry")._nap
    for k in range(50):
        nap.after_poll(0.02 * k)  # real-time-paced frames: still never armed
    assert not nap.armed


def test_a_frame_read_late_does_not_move_the_nap_towards_the_next_one():
    arr = frames(0.02, 60)
    arr[30] = (arr[30][0] + 0.008, True)  # 8 ms late (the next ones on their time again)
    src = Source(arr)
    nap = RxNap(True, src.clock, src.sleep)
    served = run(src, nap, 2.0)
    assert all(s == a for a, s in served) and nap.early == 0  # the frame after it not caught in a nap


def test_a_source_whose_frames_keep_coming_during_the_naps_soon_gets_none():
    """Each frame found waiting at a nap's end (a source not paced as measured): the hold-off
    doubles, so that of 3000 frames only a few dozen wait for a nap."""
    t = [0.0]
    slept: list[float] = []
    nap = RxNap(True, lambda: t[0], lambda d: (slept.append(d), t.__setitem__(0, t[0] + d)))

    class Link:
        def wait_readable(self, timeout_s: float) -> bool:
            t[0] += 0.02  # the next frame, 20 ms on
            return True

    for _ in range(3000):
        nap.wait(Link(), 0.05)  # napped: the frame came during the nap, read at its end
        nap.after_poll(t[0])
    assert nap.early == nap.naps and 0 < nap.naps <= 30
    assert nap.holdoff <= NAP_HOLDOFF_FRAMES
