"""companion.check: the noise estimate, the collector, the report and the items' rules (fast tier).

The end-to-end check against ``sitl-bridge`` is tests/integration/test_check.py (slow)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from companion.autopilot import AutopilotKind
from companion.check import (
    CHECK_FAILED_EXIT,
    ITEM_NAMES,
    CheckItem,
    CheckOptions,
    CheckReport,
    Status,
    run_check,
)
from companion.check import items as it
from companion.check.collect import Collector, Stream, decode_version
from companion.check.noise import local_fit_noise
from companion.check.run import planned_params
from companion.cli import build_parser
from companion.gain_fit import gain_fit
from companion.gainfile import default_gain_file_path, load_gain_file
from companion.link import CompanionLink, LinkConfig, Transport
from companion.mav import connect
from companion.params import load_vehicle
from companion.profile import PAPER_PROFILE_PATH, load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: the helpers beside us
from udp_peer import ScriptedAutopilot, free_udp_port  # noqa: E402


@pytest.fixture(scope="module")
def paper():
    return load_gain_file(default_gain_file_path())


@pytest.fixture(scope="module")
def profile():
    return load_profile(PAPER_PROFILE_PATH)


# -- the noise estimate ------------------------------------------------------------------------

def test_noise_of_a_polynomial_is_zero():
    t = np.arange(100) * 0.02
    est = local_fit_noise(t, 1.0 + 0.5 * t - 0.3 * t**2, window=15, order=2)
    assert est.count == 100 - 14
    assert est.sigma < 1e-9


def test_noise_sigma_of_white_noise_on_a_heave():
    rng = np.random.default_rng(3)
    t = np.arange(4000) * 0.02
    sigma = 0.05
    x = 2.0 * np.sin(0.8 * t) + rng.normal(0.0, sigma, t.size)
    est = local_fit_noise(t, x, window=17)
    assert est.sigma == pytest.approx(sigma, rel=0.05)
    # uniform noise of half-width a: sigma = a / sqrt(3), on uneven sample times
    a = 0.1
    tu = np.cumsum(rng.uniform(0.015, 0.025, 4000))
    xu = np.cos(0.6 * tu) + rng.uniform(-a, a, tu.size)
    assert local_fit_noise(tu, xu, window=17).sigma == pytest.approx(a / math.sqrt(3), rel=0.05)


def test_noise_residual_is_scaled_by_the_hat_diagonal():
    # one spike of height d at the centre of a single window of 5 samples, degree 0 (the mean):
    # r = d - d/5 = 0.8 d, h_cc = 1/5, r / sqrt(1 - h) = 0.8 d / sqrt(0.8) = sqrt(0.8) d
    t = np.arange(5.0)
    est = local_fit_noise(t, [0.0, 0.0, 1.0, 0.0, 0.0], window=5, order=0)
    assert est.count == 1
    assert est.sigma == pytest.approx(math.sqrt(0.8))


def test_noise_input_errors():
    assert local_fit_noise([0.0, 1.0], [0.0, 1.0], window=5).count == 0
    with pytest.raises(ValueError):
        local_fit_noise(np.arange(10.0), np.zeros(10), window=4)
    with pytest.raises(ValueError):
        local_fit_noise(np.zeros(10), np.zeros(10), window=5)


# -- the collector -----------------------------------------------------------------------------

def test_decode_version():
    assert decode_version((1 << 24) | (14 << 16) | (2 << 8) | 255) == "1.14.2 official"
    assert decode_version((4 << 24) | (5 << 16) | (7 << 8) | 192) == "4.5.7 rc"


def test_stream_rate_repeats_and_jitter():
    s = Stream()
    for k in range(11):
        assert s.add(k * 0.02, 100.0 + k * 0.02)
    assert not s.add(0.2, 100.3)  # the same sender time again: a repeat
    assert s.repeats == 1
    assert s.rate_hz() == pytest.approx(50.0)
    std, rel = s.arrival_jitter()
    assert std == pytest.approx(0.0, abs=1e-9) and rel == pytest.approx(0.0, abs=1e-6)
    assert s.since(100.1).count == 6


class _Msg:
    def __init__(self, mtype, src, signed=False, **fields):
        self._t, self._src = mtype, src
        self._msgbuf = bytes([0xFD, 9, 1 if signed else 0]) + bytes(20)
        self.__dict__.update(fields)

    def get_type(self):
        return self._t

    def get_srcSystem(self):
        return self._src[0]

    def get_srcComponent(self):
        return self._src[1]


def test_collector_counts_sources_and_signed_frames():
    col = Collector(LinkConfig())
    for k in range(5):
        col(_Msg("LOCAL_POSITION_NED", (1, 1), signed=True, time_boot_ms=20 * k, x=0.0, y=0.0, z=-5.0,
                 vx=0.0, vy=0.0, vz=0.0), 10.0 + 0.02 * k)
    col(_Msg("LOCAL_POSITION_NED", (1, 1), time_boot_ms=200, x=math.nan, y=0, z=0, vx=0, vy=0, vz=0), 10.2)
    col(_Msg("LOCAL_POSITION_NED", (7, 1), time_boot_ms=300, x=0, y=0, z=0, vx=0, vy=0, vz=0), 10.3)
    col(_Msg("ODOMETRY", (2, 1), time_usec=1_000_000, z=-1.0, vz=0.1), 10.0)
    col(_Msg("PARAM_VALUE", (1, 1), param_id=b"MPC_THR_HOVER\x00"), 10.05)
    assert col.position.count == 5          # the NaN one and the other system's are not counted
    assert col.autopilot_frames == 7 and col.autopilot_signed == 5
    assert col.deck.count == 1 and col.deck_z_m == [-1.0]
    assert col.param_values_s == {"MPC_THR_HOVER": 10.05}


# -- the report --------------------------------------------------------------------------------

def test_report_summary_exit_code_and_json(tmp_path):
    items = (CheckItem("link", Status.PASS, "ok"), CheckItem("deck", Status.FAIL, "5 Hz", {"rate_hz": 5.0}),
             CheckItem("signing", Status.WARN, "x", {"v": math.nan}))
    rep = CheckReport(items, {"k": 1}, 2.5)
    assert not rep.ok and rep.failed == ["deck"] and rep.exit_code == CHECK_FAILED_EXIT
    assert rep.summary() == "check: FAIL (1 pass, 1 warn, 1 fail: deck) in 2.5 s"
    assert rep.lines()[1] == "FAIL  deck           5 Hz"
    data = json.loads(rep.write_json(tmp_path / "c.json").read_text())
    assert data["schema"] == "shipdeck-check/1" and data["failed"] == ["deck"]
    assert data["items"][2]["data"]["v"] is None  # NaN is not JSON
    ok = CheckReport((CheckItem("link", Status.PASS, ""), CheckItem("x", Status.WARN, "")))
    assert ok.ok and ok.exit_code == 0


def test_cli_has_the_check_options():
    args = build_parser().parse_args(["--check", "--check-json", "r.json"])
    assert args.check and args.check_json == "r.json"
    assert "5 --check" in build_parser().epilog


# -- the items' rules --------------------------------------------------------------------------

def test_planned_params_follow_the_set_up(profile):
    px4 = {name: want for name, _why, want in planned_params(AutopilotKind.PX4, profile)}
    assert px4["MPC_THR_HOVER"](0.5) is None
    assert px4["COM_OF_LOSS_T"](1.0) == pytest.approx(profile.autopilot_setpoint_timeout_s)
    assert px4["COM_OBL_RC_ACT"](0.0) == 3.0 and px4["RTL_LAND_DELAY"](0.0) == -1.0
    ap = {name: want for name, _why, want in planned_params(AutopilotKind.ARDUPILOT, profile)}
    assert ap["GUID_OPTIONS"](1.0) == 9.0 and ap["GUID_OPTIONS"](8.0) == 8.0
    assert set(ap) == {"MOT_THST_HOVER", "GUID_OPTIONS", "GUID_TIMEOUT"}


def _tx(result=None, error=""):
    return SimpleNamespace(ok=result is not None, result=result, error=error)


def test_params_item_shows_the_diff(profile):
    planned = planned_params(AutopilotKind.PX4, profile)
    values = {"MPC_THR_HOVER": 0.5, "COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 3.0, "COM_FAIL_ACT_T": 0.0,
              "RTL_CONE_ANG": 0.0, "RTL_LAND_DELAY": -1.0}
    item = it.params_item(planned, {n: _tx(v) for n, v in values.items()}, AutopilotKind.PX4)
    assert item.status is Status.PASS and "COM_OF_LOSS_T 1 -> 0.5" in item.text
    assert "COM_OBL_RC_ACT" not in item.text  # already as the companion sets it
    txs = {n: _tx(v) for n, v in values.items()}
    txs["RTL_CONE_ANG"] = _tx(None, "RTL_CONE_ANG: no PARAM_VALUE after 3 attempts")
    bad = it.params_item(planned, txs, AutopilotKind.PX4)
    assert bad.status is Status.FAIL and "1 of 6 not read (no PARAM_VALUE after 3 attempts): RTL_CONE_ANG" == bad.text


def _deck_link(rate_hz: float, n: int, profile, age_s: float = 0.02):
    col = Collector(LinkConfig())
    rng = np.random.default_rng(0)
    for k in range(n):
        t = k / rate_hz
        col(_Msg("ODOMETRY", (2, 1), time_usec=int(1e6 * t), z=-1.0 + 0.5 * math.sin(t) + rng.normal(0, 0.047),
                 vz=0.5 * math.cos(t) + rng.normal(0, 0.047)), 50.0 + t)
    link = SimpleNamespace(cfg=LinkConfig(), deck_age_s=lambda: age_s, clock=lambda: 50.0 + n / rate_hz)
    return link, col


def test_deck_item_rate_against_the_delay_margin(paper, profile):
    fit = gain_fit(paper, load_vehicle(), 0.5, 50.0, 0.005)
    link, col = _deck_link(50.0, 100, profile)
    assert it.deck_item(link, col, 0.0, profile, fit).status is Status.PASS
    link, col = _deck_link(5.0, 10, profile)
    item = it.deck_item(link, col, 0.0, profile, fit)
    assert item.status is Status.FAIL and "200 ms hold exceeds" in item.text
    link, col = _deck_link(50.0, 100, profile, age_s=1.0)
    assert it.deck_item(link, col, 0.0, profile, fit).status is Status.FAIL


def test_deck_noise_item_against_the_bound(paper, profile):
    link, col = _deck_link(50.0, 400, profile)
    item = it.deck_noise_item(col, 0.0, paper, it.NOISE_TOLERANCE)
    assert item.status is Status.PASS
    assert item.data["ratio_height"] == pytest.approx(3 * 0.047 / 0.141, rel=0.15)
    loud = SimpleNamespace(noise_bound=np.array([0.05, 0.05]))
    assert it.deck_noise_item(col, 0.0, loud, it.NOISE_TOLERANCE).status is Status.FAIL


def _sig_link(monitor, counts):
    return SimpleNamespace(ap=SimpleNamespace(signing=monitor, signing_counters=lambda: counts))


def test_signing_item_states():
    col = Collector(LinkConfig())
    col.autopilot_frames, col.autopilot_signed = 100, 0
    assert it.signing_item(_sig_link(None, {}), col, None).status is Status.PASS
    col.autopilot_signed = 100
    item = it.signing_item(_sig_link(None, {}), col, None)
    assert item.status is Status.FAIL and "no key, but the autopilot signs" in item.text
    assert it.signing_item(_sig_link(None, {}), col, "k.hex").status is Status.FAIL  # given, not loaded
    good = {"signed_ok": 90, "bad_wrong_key": 0, "unsigned_rejected": 0, "bad_replay": 0}
    assert it.signing_item(_sig_link(object(), good), col, "k.hex").status is Status.PASS
    wrong = dict(good, signed_ok=0, bad_wrong_key=50)
    assert "another key" in it.signing_item(_sig_link(object(), wrong), col, "k.hex").text
    unsigned = dict(good, signed_ok=0, unsigned_rejected=80)
    assert "unsigned" in it.signing_item(_sig_link(object(), unsigned), col, "k.hex").text
    # counts are taken since the check started
    assert it.signing_item(_sig_link(object(), good), col, "k.hex", before=good).status is Status.FAIL


def test_skipped_items_do_not_pass():
    rep = CheckReport((CheckItem("link", Status.FAIL, "no HEARTBEAT"), CheckItem("deck", Status.SKIP, "not checked")))
    assert not rep.ok and rep.failed == ["link"] and rep.exit_code == CHECK_FAILED_EXIT
    assert "1 not checked" in rep.summary()
    assert not CheckReport((CheckItem("deck", Status.SKIP, "not checked"),)).ok
    col = Collector(LinkConfig())
    assert it.signing_item(_sig_link(None, {}), col, None).status is Status.SKIP  # nothing seen


def test_run_check_on_an_open_link_is_read_only(paper, profile):
    """The whole loop against the scripted PX4 (which answers only MPC_THR_HOVER and never sends
    AUTOPILOT_VERSION): those two items fail, the rest pass, and nothing but reads was sent."""
    port = free_udp_port()
    link = CompanionLink(Transport(connect(f"udpin:127.0.0.1:{port}", 1, 191)))
    opt = CheckOptions(link_timeout_s=5.0, settle_s=0.05, rates_wait_s=0.3, window_s=0.6,
                       answer_wait_s=0.5, answer_timeout_s=0.2, answer_attempts=2)
    try:
        with ScriptedAutopilot(port) as peer:
            rep = run_check(link, load_vehicle(), profile, paper, opt)
            sent = [r.msg for r in peer.received]
    finally:
        link.ap.close()
    assert tuple(i.name for i in rep.items) == ITEM_NAMES
    status = {i.name: i.status for i in rep.items}
    assert rep.failed == ["identity", "params"], rep.lines()
    assert "accepted, never sent" in rep.item("identity").text
    assert status["hover"] is Status.PASS and rep.item("hover").data["hover_thrust"] == pytest.approx(0.5)
    assert rep.item("rate-position").data["rate_hz"] == pytest.approx(50.0, rel=0.05)
    assert rep.item("deck").status is Status.PASS
    assert rep.item("deck-noise").data["sigma_height_m"] == pytest.approx(0.0, abs=1e-9)  # a still pad
    assert math.isfinite(rep.context["delay_s"]) and rep.context["delay_answers"] >= 1
    assert link.rx_observers == []  # removed again
    types = {m.get_type() for m in sent}
    assert "PARAM_SET" not in types and "SET_ATTITUDE_TARGET" not in types
    commands = {int(m.command) for m in sent if m.get_type() == "COMMAND_LONG"}
    assert commands <= {511, 512, 520}, commands  # SET_MESSAGE_INTERVAL, REQUEST_MESSAGE (and its fallback)


def test_deck_noise_adds_the_vehicles_own_noise(paper, profile):
    _, col = _deck_link(50.0, 400, profile)
    rng = np.random.default_rng(5)
    for k in range(400):
        t = k / 50.0
        col(_Msg("LOCAL_POSITION_NED", (1, 1), time_boot_ms=round(1e3 * t), x=0.0, y=0.0,
                 z=-10.0 + 0.2 * math.sin(0.5 * t) + rng.normal(0, 0.03), vx=0.0, vy=0.0,
                 vz=0.1 * math.cos(0.5 * t) + rng.normal(0, 0.03)), 50.0 + t)
    item = it.deck_noise_item(col, 0.0, paper, it.NOISE_TOLERANCE)
    d = item.data
    assert d["vehicle_sigma_height_m"] == pytest.approx(0.03, rel=0.15)
    assert d["sigma_height_m"] == pytest.approx(math.hypot(d["deck_sigma_height_m"], d["vehicle_sigma_height_m"]))
    assert d["ratio_height"] == pytest.approx(3 * d["sigma_height_m"] / 0.141)
