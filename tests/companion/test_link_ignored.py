"""Traffic the companion ignores vs bad input (issue 12, item 3): the real stacks' traffic as it is.

Flights against real firmware showed PX4 sending message ids the companion's dialect does not
know (8, 380, 410, 411, 436) and ArduPilot forwarding a ground station's HEARTBEAT (system 255)
onto the companion's link. Such well-formed traffic is *ignored* (``rx_ignored`` by kind): never
in ``rx_bad``, never a WARNING STATUSTEXT. Malformed (bad CRC, an id no dialect assigns), unsafe
(NaN telemetry, MAVLink 1 telemetry) and forged (signature) input stays bad and is warned about.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import struct
import sys
from pathlib import Path

import pytest

from companion.daemon import Daemon, DaemonConfig
from companion.daemon_record import HealthReport
from companion.link import MAV_SEVERITY_WARNING, CompanionLink, LinkConfig, Transport, TxState
from companion.logs import RunLogs
from companion.mav import mavlink2
from companion.params import load_vehicle
from companion.profile import load_profile
from companion.signing import signing_timestamp

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the fakes beside us
from companion_fakes import FakeWorld, WorldConfig, paper_gains, pipe, run_lockstep  # noqa: E402

M = mavlink2
KEY = bytes(range(32))

PX4_UNKNOWN_IDS = {
    8: bytes(range(1, 37)),                        # 36 bytes (LINK_NODE_STATUS upstream)
    380: bytes(range(40, 60)),                     # 20 bytes (TIME_ESTIMATE_TO_TARGET upstream)
    410: bytes(range(100, 153)),                   # 53 bytes (EVENT upstream)
    411: b"\x07\x00\x01",                          # 3 bytes (CURRENT_EVENT_SEQUENCE upstream)
    436: struct.pack("<IIB", 6 << 16, 6 << 16, 1),  # CURRENT_MODE: 9 bytes (development.xml)
}
"""The ids PX4 sent in the real flights, none of them in the companion's dialect (ardupilotmega)."""

CRC_EXTRA = {436: 193}
"""CURRENT_MODE's CRC_EXTRA (development.xml); for the others any: the receiver cannot check it."""


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def fake_link() -> tuple[CompanionLink, object, Clock]:
    comp, peer = pipe(1, 191, 1, 1)
    clock = Clock()
    return CompanionLink(Transport(comp), None, LinkConfig(), clock=clock), peer, clock


def raw_frame(msg_id: int, payload: bytes, sysid: int = 1, compid: int = 1, seq: int = 0,
              key: bytes | None = None, timestamp: int | None = None, link_id: int = 0) -> bytes:
    """A MAVLink 2 frame built by hand with a valid header and CRC (signed with ``key``)."""
    flags = 0x01 if key is not None else 0
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), flags, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    crc = M.x25crc(head[1:] + payload)
    crc.accumulate(bytes([CRC_EXTRA.get(msg_id, 0)]))
    frame = head + payload + struct.pack("<H", crc.crc)
    if key is None:
        return frame
    ts = signing_timestamp() if timestamp is None else timestamp
    frame += bytes([link_id]) + struct.pack("<IH", ts & 0xFFFFFFFF, ts >> 32)
    return frame + hashlib.sha256(key + frame).digest()[:6]


def sent(peer) -> list:  # noqa: ANN001
    out = []
    while (m := peer.recv_match()) is not None:
        out.append(m)
    return out


def real_stack_traffic(peer, rounds: int = 3) -> None:  # noqa: ANN001
    """What PX4 and ArduPilot put on the companion's link besides its telemetry."""
    gcs = M.MAVLink(peer, srcSystem=255, srcComponent=190)
    camera = M.MAVLink(peer, srcSystem=1, srcComponent=100)
    for r in range(rounds):
        for msg_id, payload in PX4_UNKNOWN_IDS.items():
            peer.write(raw_frame(msg_id, payload, seq=r))
        gcs.heartbeat_send(6, 8, 0, 0, 4)                 # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        camera.heartbeat_send(30, 8, 0, 0, 4)             # another component of the vehicle
        peer.mav.attitude_send(100 + r, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # known, not used
        peer.mav.local_position_ned_send(100 + 20 * r, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)


def health(link: CompanionLink, peer, tmp_path: Path) -> tuple[list, list, dict]:  # noqa: ANN001
    """One periodic health report: the NAMED_VALUE_INT rx_bad values, the STATUSTEXTs, run.json."""
    sent(peer)  # what the link sent before
    logs = RunLogs(tmp_path / "logs").open()
    try:
        HealthReport().send(link, logs, {})
    finally:
        logs.close()
    msgs = sent(peer)
    nvi = [m.value for m in msgs if m.get_type() == "NAMED_VALUE_INT" and m.name == "rx_bad"]
    texts = [(m.severity, m.text) for m in msgs if m.get_type() == "STATUSTEXT"]
    return nvi, texts, json.loads((tmp_path / "logs" / "run.json").read_text())


def test_px4_unknown_ids_and_a_forwarded_gcs_heartbeat_are_ignored_not_bad(tmp_path):
    link, peer, _ = fake_link()
    real_stack_traffic(peer, rounds=3)
    events = link.poll()
    assert [e.kind for e in events] == ["position"] and link.position.time_boot_ms == 140
    assert link.rx_bad() == 0, link.rejections()
    nvi, texts, run = health(link, peer, tmp_path)
    assert nvi == [0] and texts == []  # rx_bad 0 on the wire, and no WARNING
    assert link.ignored_input() == {"unknown_id": 15, "foreign": 6, "unhandled": 3}
    assert link.health()["unknown_ids"] == {"8": 3, "380": 3, "410": 3, "411": 3, "436": 3}
    assert run["health"]["rx_bad"] == 0 and run["health"]["rejections"] == {}
    assert run["health"]["rx_ignored"] == {"unknown_id": 15, "foreign": 6, "unhandled": 3}


def test_a_bad_crc_and_a_nan_position_among_them_still_count_as_bad_and_warn(tmp_path):
    link, peer, _ = fake_link()
    real_stack_traffic(peer, rounds=2)
    good = bytearray(peer.mav.local_position_ned_encode(300, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0).pack(peer.mav))
    good[-1] ^= 0x5A
    peer.write(bytes(good))                                                   # bad CRC
    peer.mav.local_position_ned_send(320, math.nan, 2.0, -10.0, 0.0, 0.0, 0.0)  # NaN
    link.poll()
    assert link.rejections() == {"bad_crc": 1, "LOCAL_POSITION_NED:not_finite": 1}
    nvi, texts, run = health(link, peer, tmp_path)
    assert nvi == [2]
    # only the bad input is reported (the text is cut at 50 characters): the ignored traffic is not named
    assert texts == [(MAV_SEVERITY_WARNING, "rx_bad +2: LOCAL_POSITION_NED:not_finite 1 bad_crc")]
    assert run["health"]["rejections"] == {"bad_crc": 1, "LOCAL_POSITION_NED:not_finite": 1}
    assert run["health"]["rx_ignored"]["unknown_id"] == 10


def test_an_id_no_dialect_assigns_is_garbage_bad_not_ignored():
    link, peer, _ = fake_link()
    peer.write(raw_frame(0xABCDE, b"\x01\x02\x03\x04"))  # 24-bit id above every dialect's range
    peer.write(raw_frame(0xFFFF, b"\x01\x02\x03\x04"))   # the largest assignable id: a newer dialect's
    link.poll()
    assert link.rejections() == {"unassigned_id": 1}
    assert link.ignored_input() == {"unknown_id": 1}


def test_mavlink1_is_bad_from_the_autopilot_and_foreign_from_another_system():
    link, peer, _ = fake_link()
    v1_ap = M.MAVLink(None, srcSystem=1, srcComponent=1)
    v1_gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)
    peer.write(v1_ap.local_position_ned_encode(3, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0).pack(v1_ap, force_mavlink1=True))
    peer.write(v1_gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(v1_gcs, force_mavlink1=True))
    peer.write(v1_gcs.param_request_list_encode(1, 1).pack(v1_gcs, force_mavlink1=True))
    link.poll()
    assert link.position is None
    assert link.rejections() == {"mavlink1": 1}
    assert link.ignored_input() == {"foreign": 2}


def test_a_command_ack_for_another_system_is_ignored_and_does_not_answer_ours():
    link, peer, _ = fake_link()
    tx = link.command(176, (1, 6), "offboard")
    sent(peer)
    peer.mav.command_ack_send(176, 0, 0, 0, 255, 190)  # PX4's answer to the ground station's command
    link.poll()
    assert not tx.done and link.ignored_input() == {"not_for_us": 1}
    peer.mav.command_ack_send(176, 0, 0, 0, 1, 191)    # ours
    link.poll()
    assert tx.ok and tx.state is TxState.DONE
    assert link.rx_bad() == 0


@pytest.mark.parametrize("how", ["right_key", "unsigned", "wrong_key"])
def test_unknown_ids_on_a_signed_link_follow_the_signing_rules(how):
    link, peer, _ = fake_link()
    monitor = link.ap.enable_signing(KEY)
    key = {"right_key": KEY, "unsigned": None, "wrong_key": bytes(32)}[how]
    peer.write(raw_frame(436, PX4_UNKNOWN_IDS[436], key=key))
    link.poll()
    if how == "right_key":
        assert link.rx_bad() == 0 and link.ignored_input() == {"unknown_id": 1}
        assert monitor.counts["signed_ok"] == 1 and monitor.rejected == 0
    else:  # forged: bad input, as a known id would be
        assert link.rejections() == {"bad_signature": 1} and link.ignored_input() == {}
        assert monitor.rejected == 1


# ------------------------------------------------------------------------------------------------
# the daemon: a landing's first seconds with the real stacks' extra traffic


def _daemon(tmp_path: Path) -> tuple[Daemon, FakeWorld]:
    world = FakeWorld(WorldConfig(kind="px4"))
    prof = dataclasses.replace(load_profile(), health_period_s=1.0, track_duration_s=1000.0)
    clock = lambda: world.t  # noqa: E731 - the simulated clock stands in for the wall clock
    logs = RunLogs(tmp_path).open()
    link = CompanionLink(Transport(world.companion_conn, tlog=logs.tlog), None, LinkConfig(), clock=clock)
    d = Daemon(DaemonConfig(prof, load_vehicle(), paper_gains(), link_timeout_s=5.0), link, logs, clock=clock)
    d._start_wall = clock()
    return d, world


@pytest.mark.parametrize("with_bad", [False, True])
def test_a_landing_with_the_real_stacks_traffic_warns_only_about_bad_input(tmp_path, with_bad):
    d, world = _daemon(tmp_path)
    gcs = M.MAVLink(world.ap_conn, srcSystem=255, srcComponent=190)
    frames = [0]

    def inject(d, w) -> bool:  # noqa: ANN001 - called after every frame
        frames[0] += 1
        if frames[0] % 25 == 0:  # twice a second
            for msg_id, payload in PX4_UNKNOWN_IDS.items():
                w.ap_conn.write(raw_frame(msg_id, payload, seq=frames[0] & 0xFF))
            gcs.heartbeat_send(6, 8, 0, 0, 4)
        if with_bad and frames[0] == 300:
            w.ap_conn.mav.local_position_ned_send(1, math.nan, 0.0, -10.0, 0.0, 0.0, 0.0)
        return False

    run_lockstep(d, world, 8.0, stop_when=inject)
    d.shutdown()
    assert d.tick_errors == 0 and d.health_reports >= 5
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["rx_ignored"]["unknown_id"] >= 5 * 15 and run["rx_ignored"]["foreign"] >= 15
    warned = [t for t in world.texts if t.startswith("rx_bad")]
    if with_bad:
        assert run["rx_bad"] == 1 and run["rejections"] == {"LOCAL_POSITION_NED:not_finite": 1}
        assert warned == ["rx_bad +1: LOCAL_POSITION_NED:not_finite 1"]
    else:
        assert run["rx_bad"] == 0 and run["rejections"] == {} and warned == []


def test_the_same_frame_again_is_a_repeat_not_bad_and_an_older_one_is_stale():
    """A lockstep simulator re-sends its start instant while it holds the world (and a router may
    duplicate): the same ``time_boot_ms`` again is ignored as ``repeat`` (a ``repeat`` event, no
    new tick), an earlier one is ``stale_time``, bad."""
    link, peer, _ = fake_link()
    for tb in (0, 0, 0):
        peer.mav.local_position_ned_send(tb, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    kinds = [e.kind for e in link.poll()]
    assert kinds == ["position", "repeat", "repeat"], kinds
    assert link.rx_bad() == 0 and link.ignored["repeat"] == 2, (link.rejections(), link.ignored)
    peer.mav.local_position_ned_send(40, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)
    peer.mav.local_position_ned_send(20, 1.0, 2.0, -10.0, 0.0, 0.0, 0.0)  # older: reordered
    kinds = [e.kind for e in link.poll()]
    assert kinds == ["position"] and link.position.time_boot_ms == 40
    assert link.rx_bad() == 1 and "LOCAL_POSITION_NED:stale_time" in link.rejections(), link.rejections()
