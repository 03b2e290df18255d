"""The disarm task against a fake link: when a stack reports landed, and when it never does."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from companion.autopilot import ARDUPILOT_PROFILE, PX4_PROFILE, AutopilotProfile
from companion.link import MAV_CMD_COMPONENT_ARM_DISARM
from companion.profile import LandingProfile, load_profile
from companion.tasks.disarm import FORCE_DISARM_MAGIC, disarm_task

MAV_LANDED_STATE_IN_AIR = 2


@dataclass
class _Tx:
    done: bool = True
    ok: bool = True


@dataclass
class _Hb:
    armed: bool = True


@dataclass
class _Link:
    landed_state: int | None = MAV_LANDED_STATE_IN_AIR
    heartbeat: _Hb = field(default_factory=_Hb)
    telemetry_s: float = 0.0
    sent: list[tuple[int, tuple[float, ...], float]] = field(default_factory=list)
    now: float = 0.0

    def command(self, command: int, params: Any, label: str = "") -> _Tx:
        self.sent.append((command, tuple(params), self.now))
        return _Tx()


@dataclass
class _Host:
    ap_profile: AutopilotProfile | None
    link: _Link = field(default_factory=_Link)
    profile: LandingProfile = field(default_factory=load_profile)
    disarm_error: str = ""

    def clock(self) -> float:
        return self.link.now

    def elapsed(self, wall0: float, tel0: float, now: float | None = None) -> float:
        return self.link.now - wall0


def _run(host: _Host, seconds: float, dt: float = 0.02) -> None:
    task = disarm_task(host)  # type: ignore[arg-type]  # a structural fake of the daemon
    while host.link.now < seconds:
        try:
            next(task)
        except StopIteration:
            return
        host.link.now += dt


def test_a_stack_that_never_reports_landed_is_disarmed_by_force_right_after_the_idle() -> None:
    host = _Host(ARDUPILOT_PROFILE)
    _run(host, 3.0)
    assert host.link.sent, "no disarm sent"
    cmd, params, t = host.link.sent[0]
    assert cmd == MAV_CMD_COMPONENT_ARM_DISARM and params[:2] == (0.0, float(FORCE_DISARM_MAGIC))
    idle = host.profile.touchdown_idle_s
    assert idle <= t < idle + 0.1, t  # not after disarm_timeout_s
    assert t < host.profile.disarm_timeout_s


def test_a_stack_that_reports_landed_waits_for_it_before_forcing() -> None:
    host = _Host(PX4_PROFILE)  # PX4: the land detector reports; here it never does
    _run(host, host.profile.disarm_timeout_s + 1.0)
    assert host.link.sent
    _, params, t = host.link.sent[0]
    assert params[1] == float(FORCE_DISARM_MAGIC)
    assert t > host.profile.disarm_timeout_s  # the fallback, after the timeout


def test_the_profiles_say_which_stack_reports_landed() -> None:
    assert PX4_PROFILE.reports_landed and not ARDUPILOT_PROFILE.reports_landed
    assert PX4_PROFILE.type_mask == 3  # attitude with the yaw-rate feed-forward only
    assert ARDUPILOT_PROFILE.type_mask in (0, 7)  # ArduPilot accepts only these
