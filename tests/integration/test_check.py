"""``companion --check`` against ``sitl-bridge`` over UDP loopback (issue 16, item 2, acceptance).

One simulator process per case (real-time clock, airborne in the hold mode), the companion as a
process with ``--check --check-json``: it passes on a good setup with each persona, and fails,
naming the item, with a wrong hover thrust (``--hover-thrust-error 0.2``: MPC_THR_HOVER says
0.6, the simulated vehicle hovers at 0.5), a deck source at 5 Hz (``--ship-rate-hz 5``), a deck
noise twice the gain file's bound (``--deck-noise 0.282,0.282``) and a missing signing key (the
simulator signs, the companion has no key). Every wait has a timeout; both processes are stopped
at the end whatever happens. What the check grades on the wall clock is the machine's: a case
whose measured command delay says the simulator was starved is run again (:data:`STARVED_DELAY_S`),
and an arrival-jitter warning alone does not count against an item the case expects to pass.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from companion.check import CHECK_FAILED_EXIT, ITEM_NAMES
from companion.check.items import JITTER_WARN

pytestmark = [pytest.mark.integration, pytest.mark.slow]

sys.path.insert(0, str(Path(__file__).resolve().parent))  # --import-mode=importlib: helpers beside us
from procs import exe as _exe  # noqa: E402
from procs import free_udp_port as _free_udp_port  # noqa: E402
from procs import kill as _kill  # noqa: E402

CHECK_TIMEOUT_S = 300.0  # wall: the check itself takes ~3 s, the two start-ups a few more;
# generous, a guard against a hang (a loaded machine took over 90 s)


STARVED_DELAY_S = 0.04
"""A measured command delay above this (two periods; some 5-10 ms on an idle machine) says the
simulator was starved of the CPU when it answered: the gain-fit item then grades the machine's load
(124 ms seen with two spinners: the loop is unstable at that delay, and the deck's hold exceeds
the margin left), so the check is run again, up to ATTEMPTS times in all."""
ATTEMPTS = 3


def _check(tmp: Path, persona: str, sim_args: list[str], comp_args: list[str] | None = None) -> dict:
    """:func:`_check_once`, again (in a fresh directory) while the measured delay says the
    simulator was starved (:data:`STARVED_DELAY_S`); the last attempt is returned whatever it
    measured, and asserted on like the others."""
    for attempt in range(ATTEMPTS):
        r = _check_once(tmp / f"attempt{attempt}", persona, sim_args, comp_args)
        delay = _items(r).get("gain-fit", {}).get("data", {}).get("delay_s")
        if not (isinstance(delay, float) and delay > STARVED_DELAY_S):
            break
    return r


def _check_once(tmp: Path, persona: str, sim_args: list[str], comp_args: list[str] | None = None) -> dict:
    tmp.mkdir(parents=True, exist_ok=True)
    port = _free_udp_port()
    report = tmp / "check.json"
    sim = comp = None
    try:
        sim = subprocess.Popen(
            _exe("sitl-bridge") + ["--url", f"udpout:127.0.0.1:{port}", "--autopilot-type", persona,
                                   "--clock", "realtime", "--duration", "120", "--log-level", "warning",
                                   *sim_args],
            stdout=subprocess.DEVNULL, stderr=open(tmp / "sim.err", "w"))
        comp = subprocess.Popen(
            _exe("companion") + ["--autopilot", f"udpin:127.0.0.1:{port}", "--check", "--check-json", str(report),
                                 "--no-log", "--link-timeout", "60", *(comp_args or [])],
            stdout=subprocess.PIPE, stderr=open(tmp / "companion.err", "w"), text=True)
        out, _ = comp.communicate(timeout=CHECK_TIMEOUT_S)
        code = comp.returncode
    finally:
        _kill(comp)
        _kill(sim)
    data = json.loads(report.read_text()) if report.exists() else {}
    return {"code": code, "stdout": out, "report": data, "stderr": (tmp / "companion.err").read_text()}


def _items(r: dict) -> dict[str, dict]:
    return {i["name"]: i for i in r["report"].get("items", [])}


def _explain(r: dict) -> str:
    return f"exit {r['code']}\n{r['stdout']}\n{r['stderr'][-2000:]}"


@pytest.mark.parametrize("persona", ["px4", "ardupilot"])
def test_check_passes_on_a_good_setup(persona, tmp_path):
    r = _check(tmp_path, persona, [])
    assert r["code"] == 0, _explain(r)
    items = _items(r)
    assert tuple(items) == ITEM_NAMES
    assert r["report"]["ok"] is True, _explain(r) and r["report"]["failed"] == []
    lines = r["stdout"].strip().splitlines()
    assert len(lines) == len(ITEM_NAMES) + 1 and lines[-1].startswith("check: PASS")
    assert items["identity"]["data"]["firmware"] == persona
    assert items["rate-position"]["data"]["rate_hz"] == pytest.approx(50.0, rel=0.05)
    assert items["deck"]["data"]["rate_hz"] == pytest.approx(50.0, rel=0.05)
    hover = items["hover"]["data"]
    assert hover["param"] == ("MPC_THR_HOVER" if persona == "px4" else "MOT_THST_HOVER")
    assert hover["hover_thrust"] == pytest.approx(0.5)
    # the simulator draws the deck noise at sigma = E / 3: 3 sigma close to the gain file's bound
    assert 0.7 < items["deck-noise"]["data"]["ratio_height"] < 1.35
    # read only: the parameters the companion would set are listed, none was written
    params = {p["name"]: p for p in items["params"]["data"]["params"]}
    if persona == "px4":
        assert params["COM_OF_LOSS_T"]["current"] == pytest.approx(1.0)
        assert params["COM_OF_LOSS_T"]["would_set"] == pytest.approx(0.5)
    else:
        assert params["GUID_OPTIONS"]["would_set"] == pytest.approx(8.0)
    assert items["signing"]["data"]["key_loaded"] is False


def _passes(item: dict) -> bool:
    """PASS, or WARN for the arrival jitter alone: the jitter is the wall clock's (std of the
    arrival intervals), which the test cannot hold on a shared machine (half a period of it is
    common with both cores busy); the rate, the hold and the age, on the sender's clock, passed."""
    if item["status"] == "PASS":
        return True
    return (item["status"] == "WARN" and item["data"].get("jitter_fraction", 0.0) > JITTER_WARN
            and item["text"].endswith("of the period)"))


def _assert_fails(r: dict, name: str) -> dict:
    assert r["code"] == CHECK_FAILED_EXIT, _explain(r)
    items = _items(r)
    assert items[name]["status"] == "FAIL", _explain(r)
    assert name in r["report"]["failed"]
    assert any(line.startswith(f"FAIL  {name} ") for line in r["stdout"].splitlines())
    assert r["stdout"].strip().splitlines()[-1].startswith("check: FAIL")
    return items


def test_check_fails_on_a_wrong_hover_thrust(tmp_path):
    r = _check(tmp_path, "px4", ["--hover-thrust-error", "0.2"])
    items = _assert_fails(r, "hover")
    assert items["hover"]["data"]["hover_thrust"] == pytest.approx(0.6)
    assert "+20 %" in items["hover"]["text"]
    assert _passes(items["deck"]) and items["deck-noise"]["status"] == "PASS", _explain(r)


def test_check_fails_on_a_deck_at_5_hz(tmp_path):
    r = _check(tmp_path, "ardupilot", ["--ship-rate-hz", "5"])
    items = _assert_fails(r, "deck")
    assert items["deck"]["data"]["rate_hz"] == pytest.approx(5.0, rel=0.05)
    assert "hold exceeds the loop's delay margin" in items["deck"]["text"]
    assert items["hover"]["status"] == "PASS", _explain(r)


def test_check_fails_on_deck_noise_above_the_bound(tmp_path):
    r = _check(tmp_path, "px4", ["--deck-noise", "0.282,0.282"])
    items = _assert_fails(r, "deck-noise")
    assert items["deck-noise"]["data"]["ratio_height"] > 1.6
    assert items["deck-noise"]["data"]["ratio_vertical_speed"] > 1.6
    assert _passes(items["deck"]), _explain(r)


def test_check_fails_without_the_signing_key(tmp_path):
    key = tmp_path / "key.hex"
    key.write_text(bytes(range(1, 33)).hex() + "\n")
    os.chmod(key, 0o600)
    r = _check(tmp_path, "px4", ["--signing-key", str(key)])
    items = _assert_fails(r, "signing")
    assert "no key, but the autopilot signs its frames" in items["signing"]["text"]
    assert items["signing"]["data"]["autopilot_signed"] > 0
