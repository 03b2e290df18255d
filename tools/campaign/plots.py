"""A campaign's figures: the touchdown impulse distribution per sea state (against the gain file's
bound and the paper's 0.3 N s), the success rate, the landings with a wave-off and the share of
samples inside P_noise, one box or bar per (persona, controller, gain file) cell; with a ship
underway the deck's tilt at touchdown against the profile's limits (:func:`tools.plot_ship.plot_deck_tilt`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tools.campaign.summary import numbers, summarize

_BAR_PLOTS: tuple[tuple[str, str, str, str], ...] = (
    ("success_rate", "Success rate", "success_rate.png", "success rate"),
    ("landings_with_wave_off", "Landings with a wave-off", "wave_offs.png", "landings"),
    ("share_inside_p_noise_mean", "Mean share of samples inside P_noise after the attraction time",
     "share_inside_ellipsoid.png", "share"),
)
"""(summary key, title, file name, y label) of the per-cell bar charts."""


def plot_campaign(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Touchdown impulse distribution per sea state, success rate, wave-offs, share inside P_noise."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    summ = summarize(rows)
    cells = sorted({(s["persona"], s["controller"], s["gain_file"]) for s in summ})
    seas = sorted({str(r["sea_state"]) for r in rows}, key=lambda s: (s != "paper", s))
    paths = []

    fig, ax = plt.subplots(figsize=(9, 4.8))
    width = 0.8 / max(len(cells), 1)
    for j, cell in enumerate(cells):
        data, pos = [], []
        for i, s in enumerate(seas):
            rs = [r for r in rows if (str(r["sea_state"]), r["persona"], r["controller"], r["gain_file"]) == (s, *cell)]
            v = numbers(rs, "touchdown_impulse_n_s")
            v = v[np.isfinite(v)]
            if v.size:
                data.append(v)
                pos.append(i + (j - (len(cells) - 1) / 2) * width)
        if data:
            bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, showfliers=True)
            col = f"C{j}"
            for b_ in bp["boxes"]:
                b_.set_facecolor(col)
                b_.set_alpha(0.5)
            ax.plot([], [], color=col, lw=6, alpha=0.5, label="/".join(cell))
    bounds = {s["sea_state"]: s["impulse_bound_n_s"] for s in summ}
    for i, s in enumerate(seas):
        if s in bounds and math.isfinite(bounds[s]):
            ax.hlines(bounds[s], i - 0.45, i + 0.45, colors="k", linestyles="--")
    ax.axhline(0.3, color="r", lw=0.8, ls=":", label="paper: 0.3 N s")
    ax.set_xticks(range(len(seas)), [f"SS {s}" if s != "paper" else "paper SS6 (30 kt)" for s in seas])
    ax.set_ylabel("touchdown impulse (N s)")
    ax.set_title("Touchdown impulse per sea state (dashed: gain file bound)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out_dir / "impulse_per_sea_state.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    for key, title, fname, ylab in _BAR_PLOTS:
        fig, ax = plt.subplots(figsize=(8, 4))
        for j, cell in enumerate(cells):
            xs, ys = [], []
            for i, s in enumerate(seas):
                for row in summ:
                    if (row["sea_state"], row["persona"], row["controller"], row["gain_file"]) == (s, *cell):
                        xs.append(i + (j - (len(cells) - 1) / 2) * width)
                        ys.append(row[key])
            ax.bar(xs, ys, width=width * 0.9, label="/".join(cell), color=f"C{j}", alpha=0.7)
        ax.set_xticks(range(len(seas)), [f"SS {s}" if s != "paper" else "paper" for s in seas])
        ax.set_ylabel(ylab)
        ax.set_title(title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = out_dir / fname
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    if any("ship" in r for r in rows) and any(math.isfinite(float(r.get("deck_roll_at_touchdown_deg", math.nan)))
                                              for r in rows):
        paths.append(plot_deck_tilt(rows, out_dir / DECK_TILT_PNG))  # the deck's tilt at touchdown
    return paths


DECK_TILT_PNG = "deck_tilt_at_touchdown.png"


def plot_deck_tilt(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """The deck's roll and pitch at touchdown (a ship campaign's rows: ``deck_roll_at_touchdown_deg``,
    ``deck_pitch_at_touchdown_deg``, ``deck_max_roll_deg``, ``deck_max_pitch_deg``, ``ship``): a
    scatter per preset inside the limits' rectangle (touchdowns beyond it marked), and the
    histograms of |roll| and |pitch| with the limits. Raises ValueError when no row touched down."""
    def col(rs: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
        return np.array([float("nan") if r.get(key) in (None, "") else float(r[key]) for r in rs], dtype=float)

    roll, pitch = col(rows, "deck_roll_at_touchdown_deg"), col(rows, "deck_pitch_at_touchdown_deg")
    td = np.isfinite(roll) & np.isfinite(pitch)
    if not td.any():
        raise ValueError("no touchdown with a deck attitude in the rows (expected a ship campaign's landings.csv)")
    lim_r = float(np.nanmax(col(rows, "deck_max_roll_deg"))) if np.isfinite(col(rows, "deck_max_roll_deg")).any() else 0.0
    lim_p = float(np.nanmax(col(rows, "deck_max_pitch_deg"))) if np.isfinite(col(rows, "deck_max_pitch_deg")).any() else 0.0
    ships = [str(r.get("ship", "")) for r in rows]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(14, 4.6), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    ax = axs[0]
    for j, name in enumerate(sorted({s_ for s_, ok in zip(ships, td, strict=True) if ok})):
        sel = td & (np.array(ships) == name)
        ax.scatter(roll[sel], pitch[sel], s=9, alpha=0.6, color=f"C{j}", label=f"{name} ({int(sel.sum())})")
    over = td & (((lim_r > 0) & (np.abs(roll) > lim_r)) | ((lim_p > 0) & (np.abs(pitch) > lim_p)))
    if over.any():
        ax.scatter(roll[over], pitch[over], s=40, marker="x", color="r", label=f"beyond the limits ({int(over.sum())})")
    if lim_r > 0 or lim_p > 0:
        rr = lim_r if lim_r > 0 else float(np.nanmax(np.abs(roll[td]))) * 1.1
        pp = lim_p if lim_p > 0 else float(np.nanmax(np.abs(pitch[td]))) * 1.1
        ax.plot([-rr, rr, rr, -rr, -rr], [-pp, -pp, pp, pp, -pp], "k--", lw=1,
                label=f"deck limits (roll {lim_r:g}, pitch {lim_p:g} deg)")
    ax.set_xlabel("deck roll at touchdown (deg)")
    ax.set_ylabel("deck pitch at touchdown (deg)")
    ax.legend(fontsize=7)
    ax.set_title(f"deck tilt at touchdown: {int(td.sum())} touchdowns")
    for axx, v, lim, name in ((axs[1], np.abs(roll[td]), lim_r, "roll"), (axs[2], np.abs(pitch[td]), lim_p, "pitch")):
        top = max(float(v.max()), lim) * 1.05 or 1.0
        axx.hist(v, bins=np.linspace(0.0, top, 30), color="C0", alpha=0.7)
        if lim > 0:
            axx.axvline(lim, color="k", ls="--", lw=1, label=f"limit {lim:g} deg")
            axx.legend(fontsize=7)
        axx.set_xlabel(f"|deck {name}| at touchdown (deg)")
        axx.set_ylabel("touchdowns")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
