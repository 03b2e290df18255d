"""``python -m tools.campaign``: the options, the run and the one-table report on stdout.

Exit status 0: done (every landing a success), 1: some landing failed (or interrupted), 2: bad input.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.errors import ConfigError
from tools.campaign.results import write_outputs, write_summary_json
from tools.campaign.runner import run_tasks
from tools.campaign.ship import WAVE_HEADINGS
from tools.campaign.spec import ESTIMATOR_ERROR_CHOICES, MAX_WORKERS, PROG, CampaignSpec

REPORT_COLUMNS = ("sea_state", "persona", "controller", "gain_file", "integral", "hover_thrust_error", "landings",
                  "success_rate", "impulse_median_n_s", "impulse_p99_n_s", "impulse_max_n_s", "impulse_bound_n_s",
                  "landings_with_wave_off", "deck_strikes", "share_inside_p_noise_mean", "thrust_saturation_share_mean",
                  "track_height_offset_median_m", "track_height_offset_max_m")
"""The summary columns printed at the end of a run."""
SHIP_REPORT_COLUMNS = ("persona", "ship", "ship_speed_kn", "wave_heading", "landings", "success_rate",
                       "impulse_median_n_s", "impulse_p99_n_s", "impulse_bound_n_s", "lateral_error_at_touchdown_p99_m",
                       "lateral_error_p99_max_m", "deck_roll_at_touchdown_max_deg", "deck_pitch_at_touchdown_max_deg",
                       "touchdowns_over_deck_limits", "wave_offs_deck_limits", "wave_offs_ellipsoid", "wave_offs_no_contact")
"""With a ship underway: the columns of the table per ship cell over the sea states (``ship_summary.csv``)."""


def _float_lists(spec: Any, a: argparse.Namespace) -> str | None:
    """The options that are comma lists of numbers, onto ``spec``; the first bad one's message."""
    for attr, option, value, what in (("hover_thrust_errors", "--hover-thrust-error", a.hover_thrust_error, "fractions"),
                                      ("ship_speeds_kn", "--ship-speeds-kn", a.ship_speeds_kn, "speeds in kn")):
        try:
            setattr(spec, attr, [float(x) for x in _csv_list(value)])
        except ValueError:
            return f"{option} {value!r}: expected comma-separated {what}"
    return None


def _csv_list(text: str) -> list[str]:
    return [x.strip() for x in str(text).split(",") if x.strip()]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m tools.campaign", description="Monte Carlo landing campaigns (in-process, vectorised).")
    p.add_argument("--n", type=int, default=100, help="landings per cell (sea state x persona x controller x gain file)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (the seas, winds and noise)")
    p.add_argument("--sea-states", default="paper",
                   help="comma list of 'paper' (the fully developed 30 kt sea, the paper's SS6) and WMO codes 3-7")
    p.add_argument("--personas", default="px4", help="comma list of px4, ardupilot")
    p.add_argument("--controllers", default="ie", help="comma list of ie (invariant ellipsoid), pid (baseline)")
    p.add_argument("--gains", default="paper",
                   help="comma list of gain files: 'paper' (gains/paper_ss6.yaml), 'matched' (gains/files/ssN.yaml), "
                        "'integral' (gains/files/ssN_integral.yaml, schema 2), or paths")
    p.add_argument("--batch", type=int, default=125, help="landings per vectorised batch")
    p.add_argument("--workers", type=int, default=MAX_WORKERS, help=f"worker processes (at most {MAX_WORKERS}; 1: in this process)")
    p.add_argument("--dask", default=None, metavar="tcp://HOST:PORT", help="run the batches on this Dask scheduler")
    p.add_argument("--horizon", type=float, default=130.0, help="simulated time per landing at most (s)")
    p.add_argument("--full-horizon", action="store_true", help="simulate the whole horizon even after every landing ended")
    p.add_argument("--deck", choices=("sines", "stochastic"), default="sines")
    p.add_argument("--wind-kt", type=float, default=None, help="mean wind (kt) (default: 15.4 m/s for 'paper', the sea state's own otherwise)")
    p.add_argument("--out", default=None, help="output directory (default ./runs/campaign-<time>)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--estimator-error", choices=ESTIMATOR_ERROR_CHOICES, default="off",
                   help="the autopilot's estimator error (sitl_bridge.estimator_error): off, the px4 or "
                        "ardupilot defaults, or persona (each cell's persona's own)")
    p.add_argument("--hover-thrust-error", default="0", metavar="F[,F...]",
                   help="comma list of fractions: the persona's hover parameter is the true hover thrust times 1 + F")
    p.add_argument("--profile", default=None, metavar="F",
                   help="landing profile (default: the paper's; e.g. relative_estimator: true, touchdown_rule: predicted)")
    p.add_argument("--integral", default="on", metavar="on[,off]",
                   help="fly schema-2 gain files with (on) and/or without (off) their integrator, same seeds")
    g = p.add_argument_group("the ship underway (issue 13; default: the paper's heave-only deck at rest)")
    g.add_argument("--ships", default="paper", metavar="P[,P...]",
                   help="comma list of ship presets (sitl_bridge.ship: paper, frigate, patrol, workboat, barge)")
    g.add_argument("--ship-speeds-kn", default="0", metavar="U[,U...]", help="comma list of ship speeds, 0-15 kn")
    g.add_argument("--wave-headings", default="head", metavar="H[,H...]",
                   help=f"comma list of where the waves come from relative to the ship's course: "
                        f"{', '.join(WAVE_HEADINGS)}, or degrees off the bow (starboard positive)")
    g.add_argument("--ship-course-deg", type=float, default=0.0, help="the ship's heading at t = 0 (compass, deg)")
    g.add_argument("--ship-turn-rate-deg-s", type=float, default=0.0,
                   help="the ship's rate of turn (deg/s, clockwise positive; 0: straight)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """0: done (every landing a success), 1: some landing failed, 2: bad input."""
    try:
        a = build_parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if a.workers < 1 or a.workers > MAX_WORKERS:
        print(f"{PROG}: error: --workers {a.workers}: expected 1..{MAX_WORKERS}", file=sys.stderr)
        return 2
    spec = CampaignSpec(n=a.n, seed=a.seed, seas=_csv_list(a.sea_states), personas=_csv_list(a.personas),
                        controllers=_csv_list(a.controllers), gain_files=_csv_list(a.gains), batch=a.batch,
                        horizon_s=a.horizon, full_horizon=a.full_horizon, deck=a.deck, wind_kt=a.wind_kt,
                        estimator_error=a.estimator_error, integral=_csv_list(a.integral), profile=a.profile)
    errors = _float_lists(spec, a)
    if errors:
        print(f"{PROG}: error: {errors}", file=sys.stderr)
        return 2
    spec.ships = _csv_list(a.ships)
    spec.wave_headings = _csv_list(a.wave_headings)
    spec.ship_course_deg, spec.ship_turn_rate_deg_s = a.ship_course_deg, a.ship_turn_rate_deg_s
    try:
        tasks = spec.tasks()
    except (ConfigError, OSError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else Path("runs") / time.strftime("campaign-%Y%m%d-%H%M%S")
    t0 = time.perf_counter()
    try:
        results = run_tasks(tasks, a.workers, a.dask, progress=not a.quiet)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    doc = write_outputs(results, out, plots=not a.no_plots)
    doc["wall_s"] = wall
    doc["estimator_error"] = a.estimator_error
    write_summary_json(doc, out)
    n_land = sum(len(r["rows"]) for r in results)
    print(f"{n_land} landings in {wall:.1f} s ({n_land / wall:.2f} landings/s) -> {out}")
    cols, table = (SHIP_REPORT_COLUMNS, doc["ship_summary"]) if doc.get("ship_summary") else (REPORT_COLUMNS, doc["summary"])
    print("  ".join(cols))
    for s in table:
        print("  ".join(f"{s[c]:.4g}" if isinstance(s[c], float) else str(s[c]) for c in cols))
    all_ok = all(s["success_rate"] >= 1.0 for s in doc["summary"])
    return 0 if all_ok else 1
