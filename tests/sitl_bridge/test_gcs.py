"""The ground-station link (:mod:`sitl_bridge.gcs`): the routing rules and the server's link."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from companion.errors import ConfigError
from companion.mav import mavlink2
from sitl_bridge import cli
from sitl_bridge.gcs import Router
from sitl_bridge.personas import AutopilotType
from sitl_bridge.server import ServerConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from server_fakes import LoopLink, make_server  # noqa: E402

M = mavlink2
COMPANION = M.MAVLink(None, srcSystem=1, srcComponent=191)
GCS = M.MAVLink(None, srcSystem=255, srcComponent=190)


def _msg(mav, msg):
    """``msg`` as received: packed by ``mav`` and decoded (source ids, frame bytes)."""
    data = bytes(msg.pack(mav))
    return M.MAVLink(None).parse_buffer(data)[0]


def _hb(mav, mav_type=M.MAV_TYPE_ONBOARD_CONTROLLER):
    return _msg(mav, M.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))


def _text(mav, text=b"TRACK: at the tracking height"):
    return _msg(mav, M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, text))


def _cmd(mav, ts, tc):
    return _msg(mav, M.MAVLink_command_long_message(ts, tc, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                    1, 0, 0, 0, 0, 0, 0))


def test_px4_forwards_broadcasts_but_not_heartbeats_nor_what_is_for_the_autopilot():
    r = Router(AutopilotType.PX4, 1, 1)
    for m in (_hb(COMPANION), _text(COMPANION), _cmd(COMPANION, 1, 1)):
        r.learn("companion", m)
    assert r.forward_to("companion", _text(COMPANION))
    nvf = _msg(COMPANION, M.MAVLink_named_value_float_message(0, b"ell_V", 0.5))
    assert r.forward_to("companion", nvf)
    assert not r.forward_to("companion", _hb(COMPANION))  # MAV_HB_FORW_EN off
    assert not r.forward_to("companion", _cmd(COMPANION, 1, 1))  # only for us
    assert not r.forward_to("companion", _cmd(COMPANION, 7, 1))  # a target not seen on the GCS link
    r.learn("gcs", _hb(GCS, M.MAV_TYPE_GCS))
    assert r.forward_to("companion", _cmd(COMPANION, 255, 190))
    assert not r.forward_to("gcs", _hb(GCS, M.MAV_TYPE_GCS))  # the GCS heartbeat stays


def test_ardupilot_routes_by_learned_ids_and_forwards_the_gcs_heartbeat_to_the_companion():
    r = Router(AutopilotType.ARDUPILOT, 1, 1)
    r.learn("companion", _hb(COMPANION))
    # a broadcast goes only to channels with a learned route: none on the GCS link yet
    assert not r.forward_to("companion", _text(COMPANION))
    hb = _hb(GCS, M.MAV_TYPE_GCS)
    r.learn("gcs", hb)
    assert r.forward_to("companion", _text(COMPANION))
    assert r.forward_to("gcs", hb)  # handle_heartbeat: every channel that is not its source
    assert r.forward_to("companion", _hb(COMPANION))
    assert not r.forward_to("companion", _cmd(COMPANION, 1, 1))  # it can only be for us
    assert r.forward_to("gcs", _cmd(GCS, 1, 191))  # the companion's ids were seen there
    radio = _msg(COMPANION, M.MAVLink_radio_status_message(0, 0, 0, 0, 0, 0, 0))
    assert not r.forward_to("companion", radio)


def test_gcs_url_is_validated(capsys):
    with pytest.raises(ConfigError, match="link URL"):
        ServerConfig(gcs_url="sctp:127.0.0.1:14550")  # (tcp: and serial ports are links too)
    assert ServerConfig(gcs_url="udpout:127.0.0.1:14550").gcs_url == "udpout:127.0.0.1:14550"
    assert ServerConfig().gcs_url is None  # off by default
    assert cli.main(["--gcs-url", "sctp:127.0.0.1:14550", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sctp:127.0.0.1:14550" in err


def _types(link: LoopLink, src: tuple[int, int] | None = None) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in link.decoded():
        if src is None or (m.get_srcSystem(), m.get_srcComponent()) == src:
            out[m.get_type()] = out.get(m.get_type(), 0) + 1
    return out


@pytest.mark.parametrize("autopilot", [AutopilotType.PX4, AutopilotType.ARDUPILOT])
def test_server_sends_low_rate_streams_and_forwards_the_companions_statustext(autopilot):
    comp, gcs = LoopLink(answer=True), LoopLink()
    gcs.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    s = make_server(autopilot=autopilot, duration_s=5.0)
    s._links_given = {"autopilot": comp, "gcs": gcs}
    s.open()
    assert s.gcs.enabled and "gcs" not in s.links
    gcs.queue_msg(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
    s.run(max_iterations=50)
    text = comp.queue_msg(M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, b"STREAM: link up"))
    s.run()
    got = _types(gcs, (1, 1))
    assert got["HEARTBEAT"] == 5 and got["SYS_STATUS"] == 5 and got["LOCAL_POSITION_NED"] == 5
    assert 45 <= got["ATTITUDE"] <= 51 and 24 <= got["GLOBAL_POSITION_INT"] <= 26
    assert text in [d for _, d in gcs.sent]  # forwarded unchanged
    stats = s.stats
    assert stats["gcs_fwd_to_gcs_statustext"] == 1 and stats["gcs_rx_heartbeats"] == 1
    hb_to_companion = [m for m in comp.decoded() if m.get_srcSystem() == 255]
    if autopilot is AutopilotType.ARDUPILOT:
        assert [m.get_type() for m in hb_to_companion] == ["HEARTBEAT"]
    else:
        assert hb_to_companion == []
    assert not any(v for k, v in stats.items() if k.startswith("rx_bad"))
    s.close()


def test_the_gcs_link_does_not_change_what_the_companion_gets():
    def run(with_gcs: bool) -> list[bytes]:
        comp = LoopLink(answer=True)
        s = make_server(duration_s=3.0)
        s._links_given = {"autopilot": comp, **({"gcs": LoopLink()} if with_gcs else {})}
        s.run()
        s.close()
        return [d for _, d in comp.sent]

    assert run(True) == run(False)
