"""Home on the pad (companion/tasks/home.py): MAV_CMD_DO_SET_HOME at the profile's period while the
companion flies, the pad's WGS-84 position from the deck sample and GPS_GLOBAL_ORIGIN; the
simulator's PX4 / ArduPilot take it as the Return's home (sitl_bridge/dispatch.py)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sitl_bridge"))
from server_fakes import LoopLink, make_server  # noqa: E402

from companion import frames  # noqa: E402
from companion.deck_source import GlobalOrigin  # noqa: E402
from companion.link.samples import DeckSample  # noqa: E402
from companion.mav import mavlink2 as M  # noqa: E402
from companion.tasks.home import MAV_CMD_DO_SET_HOME, HomeOnPad  # noqa: E402
from sitl_bridge.personas import AutopilotType  # noqa: E402

ORIGIN = GlobalOrigin(47.397742, 8.545594, 488.0)


class FakeLink:
    def __init__(self) -> None:
        self.deck: DeckSample | None = None
        self.deck_source = SimpleNamespace(beacon=SimpleNamespace(origin=ORIGIN))
        self.telemetry_s = 0.0
        self.sent: list[tuple[int, tuple[float, ...], object]] = []

    def deck_age_s(self) -> float:
        return 0.0 if self.deck is None else self.telemetry_s - self.deck.rx_telemetry_s

    def command(self, command, params, label="", **kw):
        self.sent.append((command, tuple(params), kw["on_done"]))


def _deck(t: float) -> DeckSample:
    pos = np.array([7.7 * t + 3.0, -2.0, -6.0])
    return DeckSample(int(t * 1e6), pos, np.array([7.7, 0.0, 0.1]), frames.quat_from_euler(0.02, -0.01, 1.0),
                      100, 0.0, t)


def test_the_home_follows_the_pad_at_the_period_while_flying() -> None:
    link = FakeLink()
    flying = [False]
    h = HomeOnPad(link, 1.0, lambda: flying[0])  # type: ignore[arg-type]
    for k in range(300):  # 6 s at 50 Hz
        link.telemetry_s = 0.02 * k
        link.deck = _deck(link.telemetry_s)
        flying[0] = k >= 50  # the companion flies from t = 1 s
        h(0.0)
    assert len(link.sent) == 5 and h.sent == 5  # t = 1, 2, 3, 4, 5 s
    for cmd, p, _ in link.sent:
        assert cmd == MAV_CMD_DO_SET_HOME and p[0] == 0.0
        assert p[3] == pytest.approx(np.degrees(1.0), abs=1e-6)  # the ship's heading (deg)
    # the last one is the pad then, exactly in float64 ...
    t_last = 5.0
    ned = frames.ned_from_geodetic(link.sent[-1][1][4], link.sent[-1][1][5], link.sent[-1][1][6], *vars(ORIGIN).values())
    assert np.allclose(ned, _deck(t_last).pos_ned_m, atol=0.01)
    # ... and to 0.5 m once COMMAND_LONG's float32 params have carried it (lat/lon ulp ~ 0.4 m here)
    p32 = [float(np.float32(v)) for v in link.sent[-1][1][4:7]]
    assert np.allclose(frames.ned_from_geodetic(*p32, *vars(ORIGIN).values()), _deck(t_last).pos_ned_m, atol=0.5)


def test_a_refusal_stops_it_and_a_stale_deck_sends_nothing() -> None:
    link = FakeLink()
    h = HomeOnPad(link, 0.5, lambda: True)  # type: ignore[arg-type]
    link.deck = _deck(0.0)
    link.telemetry_s = 2.0  # the deck is 2 s old
    h(0.0)
    assert not link.sent
    link.deck = _deck(2.0)
    h(0.0)
    assert len(link.sent) == 1
    link.sent[0][2](SimpleNamespace(ok=False, result=1, error="TEMPORARILY_REJECTED"))  # PX4 without a global fix
    assert not h.stopped
    link.telemetry_s = 2.5
    link.deck = _deck(2.5)
    h(0.0)
    link.sent[1][2](SimpleNamespace(ok=False, result=3, error="home on the pad: UNSUPPORTED"))
    assert h.stopped == "home on the pad: UNSUPPORTED"
    link.telemetry_s = 5.0
    link.deck = _deck(5.0)
    h(0.0)
    assert len(link.sent) == 2


@pytest.mark.parametrize("autopilot", [AutopilotType.PX4, AutopilotType.ARDUPILOT])
def test_the_simulated_autopilot_takes_the_home(autopilot) -> None:
    link = LoopLink()
    srv = make_server(link, autopilot=autopilot)
    srv.start()
    for _ in range(5):  # past the start (the arming's home)
        srv.run(max_iterations=1)
    cfg = srv.config
    target = np.array([120.0, -40.0, -5.0])
    lat, lon, alt = frames.geodetic_from_ned(target, cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_m)
    link.queue_msg(M.MAVLink_command_long_message(1, 1, MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 57.0, float(lat),
                                                  float(lon), float(alt)))
    link.queue_msg(M.MAVLink_command_long_message(1, 1, MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, float("nan"), 0, 0))
    for _ in range(5):
        srv.run(max_iterations=1)
    acks = [m for m in link.decoded() if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_DO_SET_HOME]
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED]
    assert np.allclose(srv.persona.home_ned_m, target, atol=0.5)  # float32 params
    assert np.allclose(srv.home_ned_m, srv.persona.home_ned_m)
