"""The fast MAVLink 2 packer: the same bytes as pymavlink's ``pack()`` and ``MAVLink.send``."""

from __future__ import annotations

import math
import random

import pytest

from companion.mav import mavlink2
from sitl_bridge import fastpack as FP
from sitl_bridge import inputs as inputs_mod
from sitl_bridge import lockstep as lockstep_mod
from sitl_bridge import telemetry as telemetry_mod
from sitl_bridge.cli import build, build_parser
from sitl_bridge.links import Link

M = mavlink2

PACKERS = [FP.ATTITUDE, FP.ATTITUDE_QUATERNION, FP.LOCAL_POSITION_NED, FP.ODOMETRY,
           FP.HEARTBEAT, FP.TIMESYNC, FP.ATTITUDE_TARGET, FP.EXTENDED_SYS_STATE, FP.SYS_STATUS,
           FP.GLOBAL_POSITION_INT]

INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
              "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}


def _class_of(packer: FP.FramePacker):
    return M.mavlink_map[packer.msg_id]


def _value(rng: random.Random, ftype: str, zero: bool):
    if zero:
        return 0.0 if ftype in ("float", "double") else 0
    if ftype in ("float", "double"):
        r = rng.random()
        if r < 0.05:
            return math.nan
        if r < 0.08:
            return rng.choice((math.inf, -math.inf, -0.0, 1e-40))
        return rng.uniform(-1e3, 1e3) * 10.0 ** rng.randint(-6, 4)
    lo, hi = INT_RANGES[ftype]
    return rng.randint(lo, hi)


def _random_fields(rng: random.Random, cls, trailing_zeros: int) -> tuple[dict, list]:
    """Random values by field name (constructor form) and the same values in wire order; the
    last ``trailing_zeros`` wire values are zero (MAVLink 2 truncation)."""
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    n_wire = sum(max(1, lengths[name]) for name in cls.ordered_fieldnames)
    by_name: dict = {}
    wire: list = []
    for name in cls.ordered_fieldnames:
        count = lengths[name]
        vals = [_value(rng, types[name], len(wire) + i >= n_wire - trailing_zeros)
                for i in range(max(1, count))]
        wire.extend(vals)
        by_name[name] = vals if count else vals[0]
    return by_name, wire


def _reference_frame(cls, by_name: dict, seq: int, sysid: int, compid: int) -> bytes:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    msg = cls(*[by_name[name] for name in cls.fieldnames])
    return bytes(msg.pack(mav))


@pytest.mark.parametrize("packer", PACKERS, ids=lambda p: _class_of(p).msgname)
def test_frame_equals_pymavlink_pack_for_random_values(packer):
    cls = _class_of(packer)
    rng = random.Random(packer.msg_id)
    n_wire = len(cls.unpacker.unpack(bytes(cls.unpacker.size)))
    truncated = 0
    for i in range(400):
        zeros = rng.choice((0, 0, 1, 2, rng.randint(0, n_wire)))
        if i == 0:
            zeros = n_wire  # all zero: one payload byte is kept
        by_name, wire = _random_fields(rng, cls, zeros)
        seq, sysid, compid = rng.randint(0, 255), rng.randint(1, 255), rng.randint(0, 255)
        ref = _reference_frame(cls, by_name, seq, sysid, compid)
        got = FP.FramePacker(cls).frame(seq, sysid, compid, *wire)
        assert got == packer.frame(seq, sysid, compid, *wire)
        assert got == ref, (cls.msgname, i, by_name)
        truncated += ref[1] < cls.unpacker.size
    assert truncated > 50  # the truncation of trailing zeros was exercised


def test_frame_round_trips_through_pymavlink_parser():
    rng = random.Random(7)
    parser = M.MAVLink(None)
    for packer in PACKERS:
        cls = _class_of(packer)
        _by_name, wire = _random_fields(rng, cls, 3)
        msg = parser.decode(bytearray(packer.frame(rng.randint(0, 255), 9, 8, *wire)))
        assert msg.get_msgId() == cls.id
        assert msg.get_srcSystem() == 9 and msg.get_srcComponent() == 8


def test_pure_python_crc_fallback_is_the_same(monkeypatch):
    frame = FP.ODOMETRY.frame(3, 1, 1, 123456, *([0.5] * 55), 1, 12, 0, 1, 100)
    monkeypatch.setattr(FP, "_mcrf4xx", None)
    assert FP.ODOMETRY.frame(3, 1, 1, 123456, *([0.5] * 55), 1, 12, 0, 1, 100) == frame


class _Sink:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data) -> None:
        self.frames.append(bytes(data))


def test_send_fast_is_mavlink_send_with_sequence_wrap_and_totals():
    slow, fast = M.MAVLink(_Sink(), 7, 3), M.MAVLink(_Sink(), 7, 3)
    for mav in (slow, fast):
        mav.seq = 200
    for i in range(300):
        t = 0.001 * i
        slow.send(M.MAVLink_local_position_ned_message(i, t, -t, 2 * t, 0.0, 0.0, 0.0))
        assert FP.fast_ok(fast)
        FP.send_fast(fast, FP.LOCAL_POSITION_NED, i, t, -t, 2 * t, 0.0, 0.0, 0.0)
    assert fast.file.frames == slow.file.frames
    assert (fast.seq, fast.total_packets_sent, fast.total_bytes_sent) == \
        (slow.seq, slow.total_packets_sent, slow.total_bytes_sent)


def test_fast_path_is_off_when_signing_or_a_send_callback():
    mav = M.MAVLink(_Sink(), 1, 1)
    assert FP.fast_ok(mav)
    mav.send_callback = lambda *a, **k: None
    assert not FP.fast_ok(mav)
    mav.send_callback = None
    mav.signing.secret_key = bytes(32)
    mav.signing.sign_outgoing = True
    assert not FP.fast_ok(mav)


class _CaptureEcho(Link):
    """Every frame the server sends, answered like the benchmark's ideal companion."""

    name = "capture"

    def __init__(self) -> None:
        from tools.bench_sitl import EchoLink

        self.echo = EchoLink()
        self.sent: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.sent.append(bytes(data))
        self.echo.send(data)

    def recv(self, max_datagrams: int = 256) -> list[bytes]:
        return self.echo.recv(max_datagrams)


def _wire(argv: list[str], signing: bool = False) -> list[bytes]:
    link = _CaptureEcho()
    server, _world = build(build_parser().parse_args(argv), links={"autopilot": link})
    if signing:
        server.setup_signing(bytes(range(32)), allow_unsigned=lambda mav, mid: True)
    server.run()
    server.close()
    return link.sent


@pytest.mark.parametrize("argv", [
    ["--clock", "lockstep", "--duration", "2.5"],
    ["--clock", "selfstep", "--duration", "1.2", "--autopilot-type", "ardupilot"],
], ids=["px4-lockstep", "ardupilot-selfstep"])
def test_server_wire_bytes_equal_with_and_without_the_fast_path(argv, monkeypatch):
    # Lockstep's hold at the start re-sends the t = 0 telemetry on the wall clock (every 10 ms
    # at the most, until the first setpoint): by design, for a peer that takes its time to
    # start. On a loaded machine a turn of the hold took over 10 ms now and then, one re-send
    # more (and every later sequence number one up) in one of the two runs: the failure 1 in 3
    # under load. The world and the telemetry after the hold do not depend on it (the hold
    # re-sends with advance=False); here no re-send is due within a minute, and no frame's
    # wait times out within 30 s, so the wire depends on the code paths only.
    monkeypatch.setattr(lockstep_mod, "HOLD_MIN_INTERVAL_S", 60.0)
    # Selfstep reads the echo's answers in polls of at most RX_POLL_BUDGET_S of wall time (a
    # flood must not delay telemetry): on a loaded machine a poll ran out of it now and then and
    # left a datagram to the next instant, one frame more in one of the two runs. No poll runs
    # out of a minute here, so again the wire depends on the code paths only.
    monkeypatch.setattr(inputs_mod, "RX_POLL_BUDGET_S", 60.0)
    argv = argv + ["--log-level", "warning", "--lockstep-timeout", "30"]
    fast = _wire(argv)
    monkeypatch.setattr(telemetry_mod, "fast_ok", lambda mav: False)
    slow = _wire(argv)
    assert len(fast) > 100
    assert fast == slow
    ids = {d[7] | (d[8] << 8) | (d[9] << 16) for d in fast}
    if "lockstep" in argv:
        assert {M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ODOMETRY,
                M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_TIMESYNC,
                M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT} <= ids


def test_signed_server_takes_pymavlink_path():
    frames = _wire(["--clock", "selfstep", "--duration", "0.3", "--log-level", "warning"],
                   signing=True)
    assert frames and all(d[2] & M.MAVLINK_IFLAG_SIGNED for d in frames)
    assert all(len(d) == 12 + d[1] + 13 for d in frames)


def _after_the_hold(frames: list[bytes]) -> list[tuple[int, int, bytes]]:
    """(sysid, msgid, payload) of every frame, the start instant's repetitions dropped (before
    the first LOCAL_POSITION_NED after t = 0, a message of a system sent before; a repetition
    carries the values at its turn of the hold: ATTITUDE_TARGET changes when a command is
    handled there): what the world sends, without the hold's re-sends or the sequence numbers
    they shift."""
    out: list[tuple[int, int, bytes]] = []
    seen: set[tuple[int, int]] = set()
    held = True
    for d in frames:
        key = (d[5], d[7] | (d[8] << 8) | (d[9] << 16), bytes(d[10:10 + d[1]]))
        if held and key[1] == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED and \
                int.from_bytes(key[2][:4].ljust(4, b"\x00"), "little") > 0:
            held = False
        if held and key[:2] in seen:
            continue
        seen.add(key[:2])
        out.append(key)
    return out


def test_lockstep_wire_after_the_hold_does_not_depend_on_its_re_sends(monkeypatch):
    """Lockstep's hold re-sends the t = 0 telemetry on the wall clock (a slow machine: more
    re-sends); what follows the hold is the same, whatever the machine's speed."""
    argv = ["--clock", "lockstep", "--duration", "1.5", "--log-level", "warning",
            "--lockstep-timeout", "30"]
    monkeypatch.setattr(lockstep_mod, "HOLD_MIN_INTERVAL_S", 60.0)
    quiet = _wire(argv)  # no re-send: every turn of the hold within a minute
    monkeypatch.setattr(lockstep_mod, "HOLD_MIN_INTERVAL_S", 0.0)
    busy = _wire(argv + ["--speedup", "10000"])  # a re-send at every turn after the first
    assert len(busy) > len(quiet)  # the hold did re-send
    assert _after_the_hold(busy) == _after_the_hold(quiet)
