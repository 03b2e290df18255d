"""The daemon's modules on their own: the exit status, the health report's period, the
touchdown record, the hold-mode request and the link-loss rules without a link."""

import math
from types import SimpleNamespace

import numpy as np

from companion.daemon import Daemon, DaemonConfig, ExitCode
from companion.daemon_config import outcome_of
from companion.daemon_record import HealthReport, touchdown_record
from companion.statemachine import Phase
from companion.tasks import Task, wait_tx
from companion.tasks.linkloss import link_down, request_hold_mode, return_failsafe_in_place


def test_the_daemon_module_still_exports_its_api():
    assert Daemon.__name__ == "Daemon" and DaemonConfig.__name__ == "DaemonConfig"
    assert int(ExitCode.LINK) == 3


def test_outcome_of_the_final_phase():
    assert outcome_of(Phase.DONE, []) is ExitCode.LANDED
    assert outcome_of(Phase.FAILED, []) is ExitCode.LINK
    assert outcome_of(Phase.FAILED, [(0.0, "WAIT_LINK", "FAILED", "no HEARTBEAT")]) is ExitCode.LINK
    assert outcome_of(Phase.FAILED, [(9.0, "TRACK", "FAILED", "x")]) is ExitCode.ABORTED
    assert outcome_of(Phase.HOLD, []) is ExitCode.ABORTED


def test_health_report_is_due_once_a_period_after_the_first_call():
    h = HealthReport()
    assert not h.due(0.0, 1.0) and not h.due(0.5, 1.0)
    assert h.due(1.0, 1.0) and h.reports == 1
    assert not h.due(1.5, 1.0) and h.due(2.0, 1.0) and h.reports == 2


def test_touchdown_record_only_at_the_deck():
    pos = SimpleNamespace(pos_ned_m=(0.0, 0.0, -0.30), vel_ned_m_s=(0.0, 0.0, 0.4))
    deck = SimpleNamespace(pos_ned_m=(0.0, 0.0, -0.10), vel_ned_m_s=(0.0, 0.0, 0.1))
    cmd = SimpleNamespace(e1_m=0.01, e2_m_s=-0.2, lateral_error_ned_m=np.array([0.03, 0.04]), v_noise=0.5)
    rec = touchdown_record(12.0, pos, deck, cmd, True, 0.2)
    assert rec is not None and rec["t_s"] == 12.0 and math.isclose(rec["lateral_error_m"], 0.05)
    assert math.isclose(rec["rel_speed_m_s"], -0.3)
    assert touchdown_record(12.0, pos, deck, cmd, False, 0.2) is None  # deck not live
    assert touchdown_record(12.0, pos, deck, cmd, True, 0.1) is None  # still above the feet


def test_hold_mode_needs_a_known_autopilot_and_link_down_only_in_link_lost():
    assert request_hold_mode(SimpleNamespace(), None) is None
    assert not link_down(SimpleNamespace(heartbeat_rx_telemetry_s=None), Phase.TRACK, None)
    lost = SimpleNamespace(heartbeat_rx_telemetry_s=5.0)
    assert link_down(lost, Phase.LINK_LOST, None) and link_down(lost, Phase.LINK_LOST, 6.0)
    assert not link_down(lost, Phase.LINK_LOST, 4.0)
    assert return_failsafe_in_place({"action": "return"})
    assert not return_failsafe_in_place({"action": "return (incomplete)"})


def test_wait_tx_yields_until_done():
    tx = SimpleNamespace(done=False)
    task: Task = wait_tx(tx)
    next(task)
    tx.done = True
    assert next(task, "end") == "end"
