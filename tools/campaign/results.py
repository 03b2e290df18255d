"""A campaign's files: ``landings.csv`` (one row per landing; a ship campaign adds the columns of
:data:`tools.campaign.ship.SHIP_KEYS`), ``summary.csv`` / ``summary.json`` (per sea state, persona,
controller and gain file, and ship cell, and the workers' time) and the plots."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tools.campaign.plots import plot_campaign
from tools.campaign.ship import SHIP_KEYS
from tools.campaign.summary import ship_table, summarize
from tools.landing_metrics import METRIC_KEYS

CSV_COLUMNS: tuple[str, ...] = (
    "landing", "seed", "world_seed", "batch_index", "member", "sea_state", "wind_kt", "persona", "controller",
    "gain_file", "deck", *METRIC_KEYS, "attempts", "sim_time_s", "track_mean_e1_m",
    "integral", "hover_thrust_error", "hover_thrust_param", "hover_thrust_true",
)
TEXT_COLUMNS = ("sea_state", "persona", "controller", "gain_file", "deck", "final_phase", "integral", "ship",
                "wave_heading")
"""Columns :func:`read_csv` keeps as text."""


def csv_columns(rows: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    """:data:`CSV_COLUMNS`, and after them :data:`tools.campaign.ship.SHIP_KEYS` when a row flew
    a ship underway (the paper's deck keeps the file as it was)."""
    if any("ship" in r for r in rows):
        return (*CSV_COLUMNS, *SHIP_KEYS)
    return CSV_COLUMNS


def _fmt_csv(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def write_csv(rows: Sequence[dict[str, Any]], path: Path, columns: Sequence[str] = CSV_COLUMNS) -> None:
    """``rows`` under a header of ``columns`` (floats to 6 significant digits, NaN and None empty)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt_csv(r.get(c)) for c in columns])


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of ``landings.csv`` with numbers as floats (empty -> NaN) and text as text."""
    out = []
    with open(path, encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            r: dict[str, Any] = {}
            for k, v in row.items():
                if k in TEXT_COLUMNS:
                    r[k] = v
                elif v == "":
                    r[k] = math.nan
                else:
                    try:
                        r[k] = float(v)
                    except ValueError:
                        r[k] = v
            out.append(r)
    return out


def write_summary_json(doc: dict[str, Any], out_dir: Path) -> None:
    """``summary.json`` of ``out_dir`` (numpy scalars as floats)."""
    (out_dir / "summary.json").write_text(json.dumps(doc, indent=2, default=float), encoding="utf-8")


def write_outputs(results: Sequence[dict[str, Any]], out_dir: Path, plots: bool = True) -> dict[str, Any]:
    """The files of :func:`tools.campaign.runner.run_tasks`'s results; returns summary.json's content."""
    rows = [r for res in results for r in res["rows"]]
    write_csv(rows, out_dir / "landings.csv", csv_columns(rows))
    summ = summarize(rows)
    if summ:
        write_csv(summ, out_dir / "summary.csv", list(summ[0].keys()))
    ships = ship_table(rows)
    if ships:  # per ship cell over the sea states
        write_csv(ships, out_dir / "ship_summary.csv", list(ships[0].keys()))
    stats = {"wall_s": sum(r["stats"]["wall_s"] for r in results),
             "controller_s": sum(r["stats"]["controller_s"] for r in results),
             "sequencer_s": sum(r["stats"]["sequencer_s"] for r in results),
             "simulated_landing_s": sum(r["stats"]["simulated_s"] * r["stats"]["batch"] for r in results)}
    doc: dict[str, Any] = {"summary": summ, "worker_stats": stats}
    if ships:
        doc["ship_summary"] = ships
    write_summary_json(doc, out_dir)
    if plots:
        plot_campaign(rows, out_dir)
    return doc
