"""Figures of the ship underway: its track and the pad's from above, the pad's six motions, and
the deck's tilt at touchdown.

    python tools/plot_ship.py --ship frigate --speed-kn 10 --sea-state 5 --wave-from-deg 0 --out DIR
    python tools/plot_ship.py --campaign CAMPAIGN_DIR [--out DIR]

The first runs :class:`sitl_bridge.world.World` (one member, the vehicle resting on the pad, so that
the vehicle's ground track is the deck's) for ``--seconds`` and writes ``ship_track.png`` (the
ship's centre of motion, the pad and the vehicle from above, north up) and ``pad_motions.png``
(surge, sway, heave of the pad about its mean track, the deck's roll, pitch and yaw about the
course). The second reads a ship campaign's ``landings.csv`` (``python -m tools.campaign --ships
...``) and writes ``deck_tilt_at_touchdown.png`` (:func:`plot_deck_tilt`): the deck's roll and pitch
at each touchdown against the profile's deck limits, per ship preset, and their distributions.
matplotlib is imported inside the functions (an optional extra).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from companion.errors import ConfigError
from companion.frames import euler_from_quat
from tools.campaign.plots import DECK_TILT_PNG, plot_deck_tilt

__all__ = ["DECK_TILT_PNG", "main", "plot_deck_tilt"]

def _campaign(directory: str, out: str | None) -> int:
    from tools.campaign.results import read_csv

    src = Path(directory) / "landings.csv"
    if not src.is_file():
        print(f"plot_ship: {src}: no landings.csv (expected a campaign's output directory)", file=sys.stderr)
        return 2
    try:
        path = plot_deck_tilt(read_csv(src), Path(out or directory) / DECK_TILT_PNG)
    except (ValueError, KeyError) as exc:
        print(f"plot_ship: {src}: {exc}", file=sys.stderr)
        return 2
    print(f"plot_ship: wrote {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from sitl_bridge.flight_control import InnerSetpoint
    from sitl_bridge.sea import sea_state
    from sitl_bridge.world import World, WorldConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ship", default="frigate")
    ap.add_argument("--speed-kn", type=float, default=10.0)
    ap.add_argument("--course-deg", type=float, default=0.0)
    ap.add_argument("--turn-rate-deg-s", type=float, default=0.0)
    ap.add_argument("--wave-from-deg", type=float, default=None, help="default: the course (head seas)")
    ap.add_argument("--sea-state", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="output directory (default: . or the campaign's)")
    ap.add_argument("--campaign", default=None, metavar="DIR",
                    help="a ship campaign's output: write its deck tilt at touchdown figure instead")
    a = ap.parse_args(argv)
    if a.campaign is not None:
        return _campaign(a.campaign, a.out)
    a.out = a.out or "."
    try:
        cfg = WorldConfig(ship=a.ship, ship_speed_kn=a.speed_kn, ship_course_deg=a.course_deg,
                          ship_turn_rate_deg_s=a.turn_rate_deg_s, sea=sea_state(a.sea_state),
                          wave_from_deg=a.course_deg if a.wave_from_deg is None else a.wave_from_deg,
                          start="landed", seed=a.seed)
    except (ConfigError, ValueError) as exc:
        print(f"plot_ship: {exc}", file=sys.stderr)
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = World(cfg, 1)
    sp = InnerSetpoint.level(1, thrust_n=0.0)
    rows = []
    for _ in range(int(a.seconds * 10)):
        w.step(sp, 100)
        d, v = w.deck_truth(), w.truth()
        assert d.q_ned_to_deck is not None and d.ship_pos_ned_m is not None and d.ship_heading_rad is not None
        roll, pitch, yaw = (float(x[0]) for x in euler_from_quat(d.q_ned_to_deck))
        rows.append((w.time_s, *d.ship_pos_ned_m[0], *d.pad_pos_ned_m[0], *v.pos_ned_m[0], roll, pitch, yaw,
                     float(d.ship_heading_rad[0])))
    r = np.array(rows)
    t = r[:, 0]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(r[:, 2], r[:, 1], label="ship (centre of motion)")
    ax.plot(r[:, 5], r[:, 4], label="pad")
    ax.plot(r[:, 8], r[:, 7], "--", label="vehicle (on the pad)")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title(f"{a.ship}, {a.speed_kn:g} kn, sea state {a.sea_state}")
    fig.savefig(out / "ship_track.png", dpi=120)
    plt.close(fig)
    # the pad's motions about its mean track (the pad at its lever arm on the calm ship)
    p = w.ship.preset if w.ship is not None else None
    lx, ly = (p.pad_lever_x_m, p.pad_lever_y_m) if p is not None else (0.0, 0.0)
    if w.ship is not None:
        mean_ne, _, _, psi = w.ship.track.mean(t)
    else:
        mean_ne, psi = np.zeros((t.size, 2)), np.zeros(t.size)
    c, s_ = np.cos(psi), np.sin(psi)
    dn = r[:, 4] - (mean_ne[:, 0] + c * lx - s_ * ly)
    de = r[:, 5] - (mean_ne[:, 1] + s_ * lx + c * ly)
    surge, stbd = dn * c + de * s_, -dn * s_ + de * c
    r[:, 12] = r[:, 12] - psi  # the yaw about the course
    fig, axs = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    series = [("pad surge (m)", surge), ("pad sway (m)", stbd),
              ("pad heave (m)", -r[:, 6] - (p.pad_height_m if p else 0.0)),
              ("deck roll (deg)", np.degrees(r[:, 10])), ("deck pitch (deg)", np.degrees(r[:, 11])),
              ("deck yaw about the course (deg)", np.degrees(np.unwrap(r[:, 12])))]
    for axx, (label, y) in zip(axs.T.ravel(), series, strict=True):
        axx.plot(t, y, lw=0.8)
        axx.set_ylabel(label, fontsize=8)
    for axx in axs[-1]:
        axx.set_xlabel("time (s)")
    fig.suptitle(f"the pad's six motions: {a.ship}, {a.speed_kn:g} kn, waves from "
                 f"{cfg.wave_from_deg:g} deg, sea state {a.sea_state}")
    fig.tight_layout()
    fig.savefig(out / "pad_motions.png", dpi=120)
    plt.close(fig)
    print(f"plot_ship: wrote {out / 'ship_track.png'} and {out / 'pad_motions.png'}; "
          f"roll std {math.degrees(float(np.std(r[:, 10]))):.2f} deg, pitch std "
          f"{math.degrees(float(np.std(r[:, 11]))):.2f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
