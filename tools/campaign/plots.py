"""A campaign's figures: the touchdown impulse distribution per sea state (against the gain file's
bound and the paper's 0.3 N s), the success rate, the landings with a wave-off and the share of
samples inside P_noise, one box or bar per (persona, controller, gain file) cell."""

from __future__ import annotations

import math
from collections.abc import Sequence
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
    return paths
