"""The landing service (:mod:`companion.service`) against the scripted fake autopilot and ship,
in memory on simulated time: waiting sends nothing that flies, the request's answers, a sortie
that lands, a cancel that waves off and leaves the vehicle to the autopilot's hold."""

import dataclasses
import json
import sys
from pathlib import Path

import pytest

from companion.daemon import DaemonConfig
from companion.link import CompanionLink, LinkConfig, Transport
from companion.logs import SortieLogs
from companion.mav import mavlink2
from companion.params import load_vehicle
from companion.profile import load_profile
from companion.service import LandingService, ServiceConfig
from companion.service_request import (
    MAV_CMD_USER_1,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    REASON_BAD_ACTION,
    REASON_DECK,
    REASON_NOTHING_TO_CANCEL,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import FakeWorld, WorldConfig, paper_gains  # noqa: E402

SHORT = dict(track_duration_s=3.0, descent_duration_s=15.0, retry_track_duration_s=2.0)
GCS = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)


def build(tmp_path=None, world_kw=None, **profile_kw):
    world = FakeWorld(WorldConfig(**(world_kw or {})))
    prof = dataclasses.replace(load_profile(), **{**SHORT, **profile_kw})
    clock = lambda: world.t  # noqa: E731 - the simulated clock stands in for the wall clock
    link = CompanionLink(Transport(world.companion_conn), None, LinkConfig(), clock=clock)
    logs = SortieLogs(tmp_path / "logs", keep_sorties=2) if tmp_path is not None else None
    svc = LandingService(DaemonConfig(prof, load_vehicle(), paper_gains(), link_timeout_s=5.0), link, logs,
                         ServiceConfig(ready_period_s=5.0, check=False), clock=clock)
    acks = []
    real = link.send_command_ack

    def spy(command, result, target, result_param2=0):  # noqa: ANN001, ANN202
        acks.append((command, result, result_param2, target))
        real(command, result, target, result_param2)

    link.send_command_ack = spy
    return svc, world, acks


def gcs_command(world, param1, command=MAV_CMD_USER_1, target=(1, 191)):
    msg = mavlink2.MAVLink_command_long_message(target[0], target[1], command, 0, float(param1), 0, 0, 0, 0, 0, 0)
    world.companion_conn.inbox.append(bytes(msg.pack(GCS)))


def run(svc, world, seconds, until=None):
    dt = 1.0 / world.cfg.rate_hz
    end = world.t + seconds
    while world.t < end:
        world.send_frame()
        svc.step(wait_s=0.0)
        svc.step(wait_s=0.0)
        world.receive()
        svc.step(wait_s=0.0)
        world.receive()
        world.step(dt)
        if until is not None and until():
            return


def test_waiting_sends_no_setpoint_nor_mode_and_answers_requests():
    svc, w, acks = build()
    run(svc, w, 5.0)
    assert svc.state == "waiting" and svc.prep.setup_done
    assert w.sp_times == []  # nothing that flies while waiting
    assert not [c for c in w.commands if c[0] in (176, 400)]  # no mode change, no arming
    assert any("ready" in t for t in w.texts)
    # a bad param1, a cancel with nothing to cancel, a command the service does not know
    gcs_command(w, 7)
    gcs_command(w, 0)
    gcs_command(w, 1, command=31011)
    run(svc, w, 0.1)
    assert (MAV_CMD_USER_1, MAV_RESULT_DENIED, REASON_BAD_ACTION, (255, 190)) in acks
    assert (MAV_CMD_USER_1, MAV_RESULT_DENIED, REASON_NOTHING_TO_CANCEL, (255, 190)) in acks
    assert (31011, MAV_RESULT_UNSUPPORTED, 0, (255, 190)) in acks
    # a broadcast target is not the companion's: ignored, no answer
    n = len(acks)
    gcs_command(w, 1, target=(1, 0))
    run(svc, w, 0.1)
    assert len(acks) == n and svc.sortie is None


def test_stale_deck_is_temporarily_rejected_with_its_reason():
    svc, w, acks = build()
    run(svc, w, 3.0)
    w.cfg.deck_alive = False
    run(svc, w, 1.0)
    gcs_command(w, 1)
    run(svc, w, 0.1)
    assert acks[-1][:3] == (MAV_CMD_USER_1, MAV_RESULT_TEMPORARILY_REJECTED, REASON_DECK)
    assert svc.sortie is None and w.sp_times == []
    assert any("request not now: deck data stale" in t for t in w.texts)


@pytest.mark.slow
def test_request_lands_then_waits_again(tmp_path):
    svc, w, acks = build(tmp_path)
    run(svc, w, 3.0)
    gcs_command(w, 1)
    run(svc, w, 60.0, until=lambda: svc.sortie is None and svc.sorties)
    assert acks[-1][:2] == (MAV_CMD_USER_1, MAV_RESULT_ACCEPTED)
    assert svc.sorties[0]["outcome"] == "DONE" and not w.armed
    assert svc.state == "waiting"
    n_sp = len(w.sp_times)
    run(svc, w, 2.0)
    assert len(w.sp_times) == n_sp  # waiting again: no setpoint after the sortie
    run_json = Path(svc.sorties[0]["dir"]) / "run.json"
    assert run_json.exists() and (Path(svc.sorties[0]["dir"]) / "ticks.csv").stat().st_size > 0


@pytest.mark.slow
def test_cancel_in_descent_waves_off_then_autopilot_hold(tmp_path):
    svc, w, acks = build(tmp_path)
    run(svc, w, 3.0)
    gcs_command(w, 1)
    run(svc, w, 60.0, until=lambda: svc.sortie is not None and svc.sortie.phase.value == "DESCEND")
    run(svc, w, 9.0)  # well into the sigmoid: several metres down
    h_cancel = -w.pos[2]
    gcs_command(w, 0)
    run(svc, w, 60.0, until=lambda: svc.sortie is None)
    rec = svc.sorties[0]
    assert rec["cancelled"] and rec["outcome"] == "FAILED" and "cancelled" in rec["reason"]
    tr = json.loads((Path(rec["dir"]) / "run.json").read_text())["transitions"]
    assert ["DESCEND", "WAVE_OFF", "cancelled: ground station"] == tr[-2][1:]
    assert tr[-1][2] == "FAILED"
    assert acks[-1][:2] == (MAV_CMD_USER_1, MAV_RESULT_ACCEPTED)
    assert w.mode == "hold" and w.armed  # the autopilot's hold, in the air
    # climbed back to the safe height (10 m above the deck's mean) before the hold
    assert h_cancel < 8.0 and -w.pos[2] > 9.0, (h_cancel, -w.pos[2])
