"""The landing service's soak: many sorties served by one ``companion --service`` process.

``python -m tools.soak_service --sorties 50 --cancel 2 --out runs/soak`` starts, on UDP loopback,

* this process as the ground station (:class:`tools.gcs_request.GroundStation`, bound first, so
  that it hears the simulated autopilot's first HEARTBEAT on its ground-station link),
* ``companion --service --time-source telemetry`` (logs bounded by ``--log-keep-sorties`` and
  ``--log-max-total-mb``),
* ``sitl-bridge --clock lockstep --gcs-url ...`` (the vehicle starts in the air, in the
  autopilot's hold; ``--speedup``: how fast the world runs while no setpoint locks it).

Each sortie: (after the first) the ground station sends the autopilot's hold mode, arm and
MAV_CMD_NAV_TAKEOFF and waits until the vehicle holds at ``--takeoff-height``; then the landing
request (MAV_CMD_USER_1, param1 1, to the companion) until it is ACCEPTED; then it waits for the
companion's ``DONE`` STATUSTEXT. A sortie listed in ``--cancel`` is cancelled (param1 0)
``--cancel-after-s`` simulated seconds into its descent: the companion waves off to the safe height and leaves the vehicle in
the autopilot's hold (no take-off needed for the next one). After each sortie it reads the
companion's RSS (``/proc/PID/status``) and the log directory's size.

It prints and writes ``soak.json``: the RSS after the first sortie and at the end and their
growth, the log bytes (largest seen, at the end) against the cap, the sortie directories on disk
against ``--log-keep-sorties``, the sorties ``service.json`` records with their outcomes, the
cancelled ones. Exit 0 when every sortie ended as asked (landed, or cancelled and in the
autopilot's hold), the RSS grew less than 5 %, the logs stayed within their caps and every sortie
was recorded; 1 otherwise; 2 bad option.

The landing profile is the paper's with a shorter tracking and descent (``--track-s``,
``--descent-s``; the soak tests the service, not the paper's figures).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tools.gcs_request import GroundStation
from tools.ship_landing import Children, free_udp_port

log = logging.getLogger("soak_service")

RSS_GROWTH_MAX = 0.05


def soak_profile(path: Path, track_s: float, descent_s: float) -> Path:
    """The paper's landing profile with a shorter tracking and descent."""
    import yaml

    from companion.profile import PAPER_PROFILE_PATH, load_profile

    data = yaml.safe_load(PAPER_PROFILE_PATH.read_text(encoding="utf-8"))
    data["track_duration_s"] = float(track_s)
    data["retry_track_duration_s"] = float(track_s)
    data["descent_duration_s"] = float(descent_s)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    load_profile(path)
    return path


def rss_kb(pid: int) -> int:
    """VmRSS of a process (kB), 0 if it cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


class Soak:
    """One soak run (module docstring)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.out = Path(args.out)
        self.kids = Children()
        self.gs: GroundStation | None = None
        self.sorties: list[dict[str, Any]] = []
        self.rss: list[int] = []
        self.log_bytes: list[int] = []

    def companion_texts(self, since: int = 0) -> list[str]:
        assert self.gs is not None
        return [t for _w, src, t in self.gs.seen.texts[since:] if src == (1, 191)]

    def wait_text(self, prefixes: tuple[str, ...], since: int, timeout_s: float) -> str | None:
        """Until a companion STATUSTEXT starting with one of ``prefixes`` arrives after index ``since``."""
        assert self.gs is not None
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.gs.spin(0.05)
            for t in self.companion_texts(since):
                if t.startswith(prefixes):
                    return t
            if any(p.poll() is not None for p in self.kids.procs.values()):
                return None
        return None

    def request_until_accepted(self, action: str, timeout_s: float) -> Any | None:
        """The request, again every 0.5 s while TEMPORARILY_REJECTED: the last COMMAND_ACK."""
        assert self.gs is not None
        end = time.monotonic() + timeout_s
        ack = None
        while time.monotonic() < end:
            ack = self.gs.request(action, timeout_s=5.0) or ack
            if ack is not None and int(ack.result) in (0, 2):
                return ack  # ACCEPTED, or DENIED: not in this state, asking again does not help
            self.gs.spin(0.5)
        return ack

    def cancelled_in(self) -> tuple[str | None, float | None, float | None]:
        """The phase the latest sortie was cancelled in (its run.json) and its height above the
        deck's heave surface at its last tick (ticks.csv: ``h_m - deck_m``, the wave-off's
        height) and the descent's reference height when the cancel came, read before a later sortie's pruning can delete them."""
        from companion.logs import read_ticks

        service = self.out / "companion-logs" / "service.json"
        try:
            last = json.loads(service.read_text())["sorties"][-1]
            tr = json.loads((Path(last["dir"]) / "run.json").read_text()).get("transitions", [])
            cols = read_ticks(Path(last["dir"]) / "ticks.csv")
            h, deck = cols["h_m"][-1], cols["deck_m"][-1]
            refs = [r for r, ph in zip(cols["ref_h_m"], cols["phase"], strict=True) if ph == "DESCEND"]
        except (OSError, ValueError, KeyError, IndexError, TypeError):
            return None, None, None
        phase = next((old for _t, old, new, why in tr if new == "WAVE_OFF" and why.startswith("cancelled")), None)
        above = round(float(h) - float(deck), 2) if isinstance(h, float) and isinstance(deck, float) else None
        ref = round(float(refs[-1]), 2) if refs and isinstance(refs[-1], float) else None
        return phase, above, ref

    def start(self) -> int:
        a = self.args
        self.out.mkdir(parents=True, exist_ok=True)
        gport, port = free_udp_port(), free_udp_port()
        self.gs = GroundStation(gport).open()
        prof = soak_profile(self.out / "profile_soak.yaml", a.track_s, a.descent_s)
        comp = [sys.executable, "-m", "companion", "--service", "--autopilot", f"udpin:127.0.0.1:{port}",
                "--autopilot-type", a.autopilot_type, "--profile", str(prof), "--time-source", "telemetry",
                "--log", str(self.out / "companion-logs"), "--log-keep-sorties", str(a.log_keep_sorties),
                "--log-max-total-mb", f"{a.log_max_total_mb:g}", "--log-max-file-mb", "1", "--link-timeout", "30",
                "-v"]
        sim = [sys.executable, "-m", "sitl_bridge.cli", "--clock", "lockstep", "--url", f"udpout:127.0.0.1:{port}",
               "--gcs-url", f"udpout:127.0.0.1:{gport}", "--autopilot-type", a.autopilot_type,
               "--seed", str(a.seed), "--speedup", f"{a.speedup:g}", "--lockstep-timeout", "0.5",
               "--log-level", "warning"]
        self.kids.start("companion", comp, self.out / "companion.out")
        time.sleep(0.5)  # the companion binds its port first
        self.kids.start("sitl-bridge", sim, self.out / "sitl-bridge.log")
        if not self.gs.wait_peer(30.0):
            log.error("no autopilot HEARTBEAT on the ground-station link")
            return 1
        return self.kids.procs["companion"].pid

    def sortie(self, n: int) -> dict[str, Any]:
        a = self.args
        gs = self.gs
        assert gs is not None
        rec: dict[str, Any] = {"n": n, "cancel": n in a.cancel}
        t0 = time.monotonic()
        since = len(gs.seen.texts)
        gs.spin(0.2)
        on_ground = gs.seen.landed_state == 1 or not (gs.seen.modes and gs.seen.modes[-1][2])
        if on_ground:  # landed (and disarmed) by the last sortie: under the autopilot again first
            why = gs.takeoff(a.takeoff_height, timeout_s=120.0)
            if why:
                rec["error"] = why
                return rec
        ack = self.request_until_accepted("land", 60.0)
        if ack is None or int(ack.result) != 0:
            rec["error"] = ("landing request: no answer" if ack is None else
                            f"landing request: result {ack.result}, reason {ack.result_param2}")
            return rec
        if rec["cancel"]:
            if self.wait_text(("DESCEND",), since, a.sortie_timeout) is None:
                rec["error"] = "no DESCEND"
                return rec
            n0 = gs.seen.positions  # the autopilot's LOCAL_POSITION_NED at 1 Hz of simulated time
            end_wait = time.monotonic() + a.sortie_timeout
            while gs.seen.positions - n0 < a.cancel_after_s and time.monotonic() < end_wait:
                gs.spin(0.02)
            cack = self.request_until_accepted("cancel", 20.0)
            rec["cancel_ack"] = None if cack is None else int(cack.result)
            end = self.wait_text(("FAILED", "DONE"), since, a.sortie_timeout)
        else:
            end = self.wait_text(("DONE", "FAILED"), since, a.sortie_timeout)
        rec["end"] = end
        rec["wall_s"] = round(time.monotonic() - t0, 2)
        ready = self.wait_text(("companion: ready", "companion: waiting"), since, 30.0)
        rec["ready_after"] = ready is not None
        if rec["cancel"]:
            # the hold mode shows in the autopilot's next HEARTBEATs (1 Hz of simulated time; the
            # world runs on by itself once no setpoint comes: lockstep's timeouts first)
            end_wait = time.monotonic() + 20.0
            mode = None
            while time.monotonic() < end_wait:
                gs.spin(0.1)
                mode = gs.seen.modes[-1] if gs.seen.modes else None
                if mode and not gs.autopilot_mode_is_companions(mode[1]):
                    break
            rec["autopilot_mode_after"] = mode[1] if mode else None
            rec["in_autopilot_hold"] = bool(mode and gs.autopilot_mode_is_hold(mode[1]) and mode[2])
            rec["cancelled_in"], rec["above_deck_at_end_m"], rec["descent_ref_at_cancel_m"] = self.cancelled_in()
        return rec

    def run(self) -> dict[str, Any]:
        a = self.args
        pid = self.start()
        if pid <= 1:
            return {"error": "start failed"}
        for n in range(1, a.sorties + 1):
            rec = self.sortie(n)
            time.sleep(0.2)
            rec["rss_kb"] = rss_kb(pid)
            rec["log_bytes"] = dir_bytes(self.out / "companion-logs")
            self.rss.append(rec["rss_kb"])
            self.log_bytes.append(rec["log_bytes"])
            self.sorties.append(rec)
            log.info("sortie %d: %s", n, json.dumps(rec))
            print(f"sortie {n}: {rec.get('end') or rec.get('error')} ({rec.get('wall_s')} s wall, RSS {rec['rss_kb']} kB, "
                  f"logs {rec['log_bytes'] / 1e6:.2f} MB)", flush=True)
            if "error" in rec or self.kids.procs["companion"].poll() is not None:
                break
        return self.summary()

    def summary(self) -> dict[str, Any]:
        a = self.args
        self.kids.stop("companion", grace_s=10.0)
        self.kids.stop_all(grace_s=5.0)
        if self.gs is not None:
            self.gs.close()
        logs = self.out / "companion-logs"
        service = json.loads((logs / "service.json").read_text()) if (logs / "service.json").exists() else {}
        recorded = service.get("sorties", [])
        dirs = sorted(p.name for p in logs.glob("sortie-*")) if logs.exists() else []
        ok_sorties = [s for s in self.sorties if "error" not in s and (
            (s["cancel"] and s.get("in_autopilot_hold") and s.get("cancelled_in") == "DESCEND"
             and (s.get("end") or "").startswith("FAILED: cancelled"))
            or (not s["cancel"] and (s.get("end") or "").startswith("DONE")))]
        rss0 = self.rss[0] if self.rss else 0
        rss1 = self.rss[-1] if self.rss else 0
        growth = (rss1 - rss0) / rss0 if rss0 else float("nan")
        cap = a.log_max_total_mb * 1e6
        out = {
            "sorties_asked": a.sorties, "sorties_flown": len(self.sorties), "sorties_as_asked": len(ok_sorties),
            "sorties_recorded": len(recorded), "recorded_outcomes": [s.get("outcome") for s in recorded],
            "cancelled": [s["n"] for s in recorded if s.get("cancelled")],
            "rss_kb_after_first": rss0, "rss_kb_end": rss1, "rss_growth": growth,
            "log_bytes_max": max(self.log_bytes, default=0), "log_bytes_end": dir_bytes(logs),
            "log_cap_bytes": cap, "sortie_dirs_on_disk": len(dirs), "log_keep_sorties": a.log_keep_sorties,
            "logs_deleted": service.get("logs_deleted"), "per_sortie": self.sorties,
        }
        out["pass"] = bool(
            len(ok_sorties) == a.sorties and len(recorded) == a.sorties and growth < RSS_GROWTH_MAX
            and out["log_bytes_max"] <= cap and len(dirs) <= a.log_keep_sorties
            and sorted(out["cancelled"]) == sorted(c for c in a.cancel if c <= a.sorties))
        return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="soak_service", description=__doc__.split("\n\n")[0])
    p.add_argument("--sorties", type=int, default=50)
    p.add_argument("--cancel", type=lambda s: [int(v) for v in s.split(",") if v], default=[2],
                   help="sorties to cancel mid-descent, e.g. 2,17 [2]")
    p.add_argument("--cancel-after-s", type=int, default=6,
                   help="simulated seconds into the descent before the cancel (counted in the autopilot's 1 Hz positions)")
    p.add_argument("--autopilot-type", choices=("px4", "ardupilot"), default="px4")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--speedup", type=float, default=20.0, help="the world's pace while no setpoint locks it")
    p.add_argument("--track-s", type=float, default=15.0)
    p.add_argument("--descent-s", type=float, default=15.0)
    p.add_argument("--takeoff-height", type=float, default=9.0, help="m above the deck (the tracking height is 10 m above it)")
    p.add_argument("--log-keep-sorties", type=int, default=10)
    p.add_argument("--log-max-total-mb", type=float, default=15.0)
    p.add_argument("--sortie-timeout", type=float, default=300.0, help="wall seconds per sortie at most")
    p.add_argument("--out", default=None, help="run directory [runs/soak-<time>]")
    p.add_argument("-v", "--verbose", action="count", default=0)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.sorties < 1 or args.log_keep_sorties < 1 or args.log_max_total_mb <= 0:
        print("soak_service: error: --sorties, --log-keep-sorties and --log-max-total-mb must be > 0", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr)
    args.out = args.out or f"runs/soak-{time.strftime('%Y%m%d-%H%M%S')}"
    soak = Soak(args)

    def _term(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    try:
        result = soak.run()
    except KeyboardInterrupt:
        result = soak.summary()
        result["interrupted"] = True
    finally:
        soak.kids.stop_all(grace_s=5.0)
    (Path(args.out) / "soak.json").write_text(json.dumps(result, indent=2, default=str))
    print(json.dumps({k: v for k, v in result.items() if k != "per_sortie"}, indent=2, default=str))
    return 0 if result.get("pass") else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
