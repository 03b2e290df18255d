"""companion.signing: the key file, PX4's unsigned rule and the signature checks, between two
pymavlink MAVLink objects in the test process (no sockets)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import pytest

from companion.errors import ConfigError
from companion.mav import mavlink2
from companion.signing import (
    PX4_UNSIGNED_ALLOWED,
    SigningKeyError,
    load_signing_key,
    make_allow_unsigned_callback,
    parse_signing_key,
    setup_signing,
    signing_timestamp,
)

M = mavlink2
KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def write_key(tmp_path, data: bytes, mode: int = 0o600, name: str = "key"):
    p = tmp_path / name
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


# ---------------------------------------------------------------------------------------------
# key files


def test_raw_and_hex_keys_load(tmp_path):
    assert load_signing_key(write_key(tmp_path, KEY)) == KEY
    assert load_signing_key(write_key(tmp_path, KEY.hex().encode() + b"\n", name="h")) == KEY
    assert load_signing_key(write_key(tmp_path, b"  " + KEY.hex().upper().encode() + b"\r\n",
                                      mode=0o400, name="u")) == KEY


@pytest.mark.parametrize("data, needle", [
    (bytes(31), "31 bytes"),
    (bytes(33), "33 bytes"),
    (KEY.hex()[:-1].encode(), "63 bytes"),
    (b"z" * 64, "64 bytes"),
    (b"", "0 bytes"),
])
def test_wrong_length_or_not_hex_is_refused(tmp_path, data, needle):
    p = write_key(tmp_path, data)
    with pytest.raises(SigningKeyError) as exc:
        load_signing_key(p)
    msg = str(exc.value)
    assert needle in msg and "32 raw bytes" in msg and "64 hex digits" in msg
    assert str(p) in msg and "\n" not in msg and isinstance(exc.value, ConfigError)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o601, 0o610])
def test_group_or_other_permissions_are_refused(tmp_path, mode):
    p = write_key(tmp_path, KEY, mode=mode)
    with pytest.raises(SigningKeyError, match=f"mode {mode:04o}.*expected 0600"):
        load_signing_key(p)


def test_missing_file_and_directory_are_refused(tmp_path):
    with pytest.raises(SigningKeyError, match="not found"):
        load_signing_key(tmp_path / "nope")
    d = tmp_path / "dir"
    d.mkdir(mode=0o700)
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_signing_key(d)


def test_parse_signing_key_direct():
    assert parse_signing_key(KEY) == KEY
    with pytest.raises(SigningKeyError, match="neither"):
        parse_signing_key(b"abc", "inline")


# ---------------------------------------------------------------------------------------------
# PX4's rule


def test_px4_unsigned_allowed_ids():
    assert PX4_UNSIGNED_ALLOWED == {M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS,
                                    M.MAVLINK_MSG_ID_ADSB_VEHICLE, M.MAVLINK_MSG_ID_COLLISION}
    allow = make_allow_unsigned_callback()
    assert all(allow(None, i) for i in PX4_UNSIGNED_ALLOWED)
    assert not allow(None, M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)
    assert not allow(None, M.MAVLINK_MSG_ID_COMMAND_LONG)
    none = make_allow_unsigned_callback(None)
    assert not any(none(None, i) for i in PX4_UNSIGNED_ALLOWED)


# ---------------------------------------------------------------------------------------------
# signatures between two MAVLink objects


def pair(tx_key=KEY, rx_key=KEY, link_id=3):
    tx = M.MAVLink(None, srcSystem=1, srcComponent=191)
    rx = M.MAVLink(None, srcSystem=1, srcComponent=1)
    setup_signing(tx, tx_key, link_id)
    mon = setup_signing(rx, rx_key, 0, sign_outgoing=False)
    return tx, rx, mon


def pack(mav, msg) -> bytes:
    data = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return data


def setpoint(mav) -> bytes:
    return pack(mav, mav.set_attitude_target_encode(10, 1, 1, 7, (1.0, 0, 0, 0), 0, 0, 0, 0.5))


def types(rx, data: bytes) -> list[str]:
    rx.robust_parsing = True  # rejections come back as BAD_DATA instead of raising
    return [m.get_type() for m in rx.parse_buffer(data) or []]


def test_signed_frames_are_accepted_with_the_right_key():
    tx, rx, mon = pair()
    data = setpoint(tx)
    assert data[2] & M.MAVLINK_IFLAG_SIGNED and data[-13] == 3  # signed, our link id
    assert types(rx, data) == ["SET_ATTITUDE_TARGET"]
    assert types(rx, setpoint(tx)) == ["SET_ATTITUDE_TARGET"]
    assert mon.counts["signed_ok"] == 2 and mon.rejected == 0


def test_wrong_key_is_rejected_and_counted():
    tx, rx, mon = pair(tx_key=OTHER)
    assert types(rx, setpoint(tx)) == ["BAD_DATA"]
    assert mon.counts["bad_wrong_key"] == 1 and mon.rejected == 1


def test_replay_is_rejected_and_counted():
    tx, rx, mon = pair()
    data = setpoint(tx)
    assert types(rx, data) == ["SET_ATTITUDE_TARGET"]
    assert types(rx, data) == ["BAD_DATA"]
    later = setpoint(tx)
    old = setpoint(tx)
    assert types(rx, setpoint(tx)) == ["SET_ATTITUDE_TARGET"]
    assert types(rx, later) == ["BAD_DATA"] and types(rx, old) == ["BAD_DATA"]  # older timestamps
    assert mon.counts["bad_replay"] == 3 and mon.counts["signed_ok"] == 2


def test_a_recording_older_than_a_minute_is_stale():
    tx = M.MAVLink(None, srcSystem=1, srcComponent=191)
    setup_signing(tx, KEY, 0, initial_timestamp=signing_timestamp() - 120 * 100_000)
    rx = M.MAVLink(None)
    mon = setup_signing(rx, KEY, 0, sign_outgoing=False)
    assert types(rx, setpoint(tx)) == ["BAD_DATA"]
    assert mon.counts["bad_stale"] == 1


def test_unsigned_follows_px4s_rule():
    tx, rx, mon = pair()
    plain = M.MAVLink(None, srcSystem=1, srcComponent=191)
    hb = pack(plain, plain.heartbeat_encode(18, 8, 0, 0, 4))
    radio = pack(plain, plain.radio_status_encode(1, 2, 3, 4, 5, 6, 7))
    assert types(rx, hb) == ["HEARTBEAT"] and types(rx, radio) == ["RADIO_STATUS"]
    assert types(rx, setpoint(plain)) == ["BAD_DATA"]
    assert mon.counts["unsigned_accepted"] == 2 and mon.counts["unsigned_rejected"] == 1


def test_a_wrongly_signed_heartbeat_is_accepted_like_the_c_library_does():
    tx, rx, mon = pair(tx_key=OTHER)
    assert types(rx, pack(tx, tx.heartbeat_encode(18, 8, 0, 0, 4))) == ["HEARTBEAT"]
    assert mon.counts["bad_wrong_key"] == 1 and mon.counts["badsig_accepted"] == 1
    assert mon.rejected == 0


def test_a_forged_future_timestamp_does_not_lock_out_the_genuine_stream():
    """pymavlink's own check records the timestamp before comparing the signature."""
    tx, rx, mon = pair(link_id=0)
    forger = M.MAVLink(None, srcSystem=1, srcComponent=191)
    setup_signing(forger, OTHER, 0, initial_timestamp=signing_timestamp() + 10**9)
    assert types(rx, setpoint(tx)) == ["SET_ATTITUDE_TARGET"]
    assert types(rx, setpoint(forger)) == ["BAD_DATA"]
    assert types(rx, setpoint(tx)) == ["SET_ATTITUDE_TARGET"]
    assert mon.counts["signed_ok"] == 2 and mon.counts["bad_wrong_key"] == 1


def test_tampered_payload_fails_the_signature():
    tx, rx, mon = pair()
    data = bytearray(setpoint(tx))
    data[12] ^= 0x01  # inside time_boot_ms; fix the CRC so that only the signature can catch it
    body = bytes(data[1:-15])
    crc = M.x25crc(body)
    crc.accumulate(bytes([M.mavlink_map[M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET].crc_extra]))
    data[-15:-13] = struct.pack("<H", crc.crc)
    assert types(rx, bytes(data)) == ["BAD_DATA"]
    assert mon.counts["bad_wrong_key"] == 1


def test_custom_callback_and_mavutil_like_objects():
    class Conn:  # a mavutil connection: the MAVLink object is .mav
        def __init__(self):
            self.mav = M.MAVLink(None)

    c = Conn()
    mon = setup_signing(c, KEY, 7, allow_unsigned=lambda _m, mid: mid == M.MAVLINK_MSG_ID_COMMAND_LONG)
    assert c.mav.signing.secret_key == KEY and c.mav.signing.link_id == 7
    plain = M.MAVLink(None, srcSystem=1, srcComponent=191)
    cmd = pack(plain, plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert types(c.mav, cmd) == ["COMMAND_LONG"]
    assert types(c.mav, pack(plain, plain.heartbeat_encode(18, 8, 0, 0, 4))) == ["BAD_DATA"]
    assert mon.counts["unsigned_accepted"] == 1 and mon.counts["unsigned_rejected"] == 1
    with pytest.raises(SigningKeyError, match="32 bytes"):
        setup_signing(M.MAVLink(None), b"short")
    with pytest.raises(TypeError):
        setup_signing(object(), KEY)


def test_the_module_needs_no_simulator_and_no_pymavlink_import():
    code = ("import sys, companion.signing; "
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('sitl_bridge', 'pymavlink')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
