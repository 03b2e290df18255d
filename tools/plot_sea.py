"""Draw the paper's Fig. 5 (modified PM spectrum, sea state 6 at 30 kt) and Fig. 6 (two deck
heave realisations, N = 500, from two seeds) to PNG files, plus a Fig. 11-like view of the
stochastic deck of Section IV.D (heave and its acceleration against the design bound).

Usage::

    python tools/plot_sea.py --out DIR [--seeds 1 2] [--duration-s 200] [--n-waves 500]

Writes ``DIR/fig5_pm_spectrum.png``, ``DIR/fig6_deck_heave.png`` and
``DIR/fig11_stochastic_deck.png`` and prints their paths.
User mistakes print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from companion.errors import ShipLandingError
from sitl_bridge.deck import DeckHeave, StochasticDeck
from sitl_bridge.sea import SeaState, default_band_rad_s, paper_sea, pm_spectrum, spectral_moments


def plot_fig5(sea: SeaState, path: Path) -> Path:
    """Fig. 5: S(w) of eq. 31 with the realisation's band marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = default_band_rad_s(sea)
    w = np.linspace(0.0, max(3.0, 1.1 * hi), 2000)
    s = pm_spectrum(w, sea.hs_m, sea.t1_s)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(
        w,
        s,
        "b-",
        lw=1.5,
        label=f"eq. 31, $H_{{1/3}}$ = {sea.hs_m:.2f} m, $T_1$ = {sea.t1_s:.2f} s",
    )
    ax.axvspan(lo, hi, color="0.9", zorder=0, label=f"band [{lo:.2f}, {hi:.2f}] rad/s")
    ax.axvline(sea.peak_rad_s, color="r", ls=":", lw=1, label=f"peak {sea.peak_rad_s:.3f} rad/s")
    ax.set_xlabel(r"$\omega$ (rad/s)")
    ax.set_ylabel(r"$S(\omega)$ (m$^2$ s/rad)")
    ax.set_title(f"Modified PM spectrum, sea state {sea.code} at {sea.wind_kt:.0f} kt")
    ax.set_xlim(0.0, w[-1])
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def plot_fig6(sea: SeaState, seeds: list[int], duration_s: float, n_waves: int, path: Path) -> Path:
    """Fig. 6: deck heave of eq. 32 for two (or more) seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dt = 0.05
    n = int(round(duration_s / dt)) + 1
    t = dt * np.arange(n)
    rms = np.sqrt(spectral_moments(sea.hs_m, sea.t1_s)["m0"])
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for seed, style in zip(seeds, ["b-", "r--", "g-.", "k:"] * len(seeds), strict=False):
        deck = DeckHeave.from_sea(sea, np.random.default_rng(seed), n_waves=n_waves)
        h, _, _ = deck.evaluate_block(0.0, dt, n)
        ax.plot(t, h, style, lw=1.0, label=f"seed {seed}")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("wave elevation / deck heave d (m)")
    ax.set_title(
        f"Deck heave, sea state {sea.code} at {sea.wind_kt:.0f} kt, N = {n_waves} (RMS {rms:.2f} m)"
    )
    ax.set_xlim(0.0, t[-1])
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def plot_fig11(sea: SeaState, seed: int, duration_s: float, path: Path) -> Path:
    """Section IV.D: the stochastic deck's heave and acceleration with the design bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deck = StochasticDeck.from_sea(sea, np.random.default_rng(seed))
    dt = 0.05
    n = int(round(duration_s / dt)) + 1
    t = dt * np.arange(n)
    h, _, a = deck.evaluate_block(0.0, dt, n)
    rep = deck.report()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True)
    ax1.plot(t, h, "b-", lw=1.0)
    ax1.set_ylabel("deck heave d (m)")
    ax1.set_title(
        f"Stochastic deck (Section IV.D), seed {seed}: heave RMS {deck.heave_rms_m:.2f} m"
    )
    ax2.plot(t, a, "k-", lw=0.7)
    bound = deck.accel_bound_m_s2
    ax2.axhline(
        bound, color="r", ls="--", lw=1, label=f"design bound $\\Delta_1$ = {bound:.2f} m/s$^2$"
    )
    ax2.axhline(-bound, color="r", ls="--", lw=1)
    ax2.set_ylabel("heave acceleration (m/s$^2$)")
    ax2.set_xlabel("time (s)")
    ax2.set_title(
        f"max |accel| = {rep['max_over_bound']:.2f} x bound, above it {100 * rep['exceed_fraction']:.1f} % of the time",
        fontsize=9,
    )
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    ax2.set_xlim(0.0, t[-1])
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", required=True, help="output directory (created if missing)")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[1, 2],
        help="seeds of the realisations (default 1 2)",
    )
    parser.add_argument(
        "--duration-s", type=float, default=200.0, help="length of Fig. 6 (s, default 200)"
    )
    parser.add_argument("--n-waves", type=int, default=500, help="sinusoids N (default 500)")
    args = parser.parse_args(argv)
    try:
        if not (args.duration_s > 0.0 and np.isfinite(args.duration_s)):
            raise ShipLandingError(
                f"--duration-s={args.duration_s} is out of range: expected a finite value > 0 s"
            )
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ShipLandingError(
                f"--out={args.out}: cannot create the directory ({err.strerror})"
            ) from None
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ShipLandingError(
                "matplotlib is not installed: install the 'plot' extra (pip install -e '.[plot]')"
            ) from None
        sea = paper_sea()
        p5 = plot_fig5(sea, out / "fig5_pm_spectrum.png")
        p6 = plot_fig6(
            sea,
            list(args.seeds),
            float(args.duration_s),
            int(args.n_waves),
            out / "fig6_deck_heave.png",
        )
        p11 = plot_fig11(
            sea, int(args.seeds[0]), float(args.duration_s), out / "fig11_stochastic_deck.png"
        )
    except ShipLandingError as err:
        print(f"plot_sea: {err}", file=sys.stderr)
        return 2
    print(p5)
    print(p6)
    print(p11)
    return 0


if __name__ == "__main__":
    sys.exit(main())
