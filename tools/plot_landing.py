"""The paper's figures of a landing run: Figs. 7-9 (Section IV.B) and Figs. 10-13 (Section IV.D).

* Fig. 7: the phase plane (e1, e2) of the true heave error with the invariant ellipsoids
  ``V = e^T P^-1 e = 1`` of ``P_nominal`` (the paper's P1, red dotted), ``P_noise`` (P2, black) and
  ``P_noise_tight`` (the tightest certificate of the same K, blue dashed); the samples before the
  attraction time of eq. 28 in grey.
* Fig. 8: (a) deck heave, (b) height of the vehicle above the deck surface with the pad at 1 m,
  (c) e1, (d) e2, (e) the thrust T with its limits.
* Fig. 9: (a, b) north and east position, (c, d) speeds, (e, f, g) roll, pitch, yaw.
* Figs. 10-13 (``--stochastic``, a ``ship-landing --deck stochastic --hold`` run): the
  disturbance ``w = d_s'' / Delta_1`` (eq. 10: ``Delta_1 w_s = d_s''``), its largest value over the
  tracking (``gamma = max |w|^2``) and over the quietest window (default 10 s): the phase plane
  with ``V = 1`` of the design's ``P_nominal`` (P1) and the ellipsoid scaled to the window's
  disturbance, ``V = gamma`` (the paper's form, ``gamma P1``, from the preserved optimality of
  Section III.A.1: the same K is optimal for every disturbance level), and the ellipsoid certified
  for the window's ship bound ``sqrt(gamma) Delta_1`` with the same wind and noise bounds
  (:func:`gains.noise.tight_ellipsoid`: the noise does not shrink with the ship's motion, so a
  quiet window's ``gamma P`` is no certificate when the noise dominates).

    python -m tools.plot_landing RUN_DIR [--gains FILE] [--stochastic] [--window 10]

matplotlib is imported inside the functions (it is an optional extra).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tools import landing_metrics as lm

Array = np.ndarray


def ellipse_points(p: Array, level: float = 1.0, n: int = 361) -> tuple[Array, Array]:
    """Boundary ``{e : e^T P^-1 e = level}``: ``e = sqrt(level) L (cos t, sin t)`` with ``P = L L^T``."""
    chol = np.linalg.cholesky(np.asarray(p, dtype=float))
    t = np.linspace(0.0, 2.0 * np.pi, n)
    pts = math.sqrt(level) * chol @ np.vstack([np.cos(t), np.sin(t)])
    return pts[0], pts[1]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _windows(arrays: Mapping[str, Any], t_attr: float) -> tuple[Array, Array]:
    t = np.asarray(arrays["time_s"])
    phase = np.asarray(arrays["phase"])
    tracking = np.isin(phase, ("TRACK", "DESCEND"))
    first = np.flatnonzero(tracking)
    t0 = t[first[0]] if first.size else t[0]
    return tracking, tracking & (t >= t0 + (0.0 if not math.isfinite(t_attr) else t_attr))


def _touchdown_mask(arrays: Mapping[str, Any], t_td: float | None) -> Array:
    t = np.asarray(arrays["time_s"])
    return t < (t_td if t_td is not None and math.isfinite(t_td) else np.inf)


def fig7(arrays: Mapping[str, Any], gains: Any, path: Path, metrics: Mapping[str, Any] | None = None) -> Path:
    plt = _pyplot()
    m = metrics or {}
    t_attr = m.get("attraction_time_s") or 0.0
    tracking, after = _windows(arrays, t_attr)
    before_td = _touchdown_mask(arrays, m.get("touchdown_time_s"))
    e1, e2 = np.asarray(arrays["e1_m"]), np.asarray(arrays["e2_m_s"])
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    pre = tracking & ~after & before_td
    ax.plot(e1[pre], e2[pre], ".", ms=2, color="0.6", label="before the attraction time")
    ax.plot(e1[after & before_td], e2[after & before_td], ".", ms=2, color="C0", label="state e (true)")
    for p, style, lab in ((gains.p_nominal, "r:", "V = e' P1^-1 e = 1 (P_nominal)"),
                          (gains.p_noise, "k-", "V = e' P2^-1 e = 1 (P_noise)"),
                          (gains.p_noise_tight, "b--", "P_noise_tight = 1")):
        x, y = ellipse_points(p)
        ax.plot(x, y, style, lw=1.4, label=lab)
    ax.set_xlabel("e1 (m)")
    ax.set_ylabel("e2 (m/s)")
    share = m.get("share_inside_p_noise")
    ax.set_title("Fig. 7: phase plane" + (f" ({100 * share:.1f} % inside P2)" if share is not None else ""))
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _thrust_limits(vehicle: Any) -> tuple[float, float]:
    t_min = 4.0 * vehicle.lift_factor_n_s2 * vehicle.rotor_speed_min_rad_s ** 2
    return float(t_min), float(vehicle.max_thrust_n)


def fig8(arrays: Mapping[str, Any], vehicle: Any, path: Path, pad_above_deck_m: float = 1.0,
         touchdown_time_s: float | None = None) -> Path:
    plt = _pyplot()
    t = np.asarray(arrays["time_s"])
    flying = np.isin(np.asarray(arrays["phase"]), ("CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "WAVE_OFF", "HOLD"))
    if touchdown_time_s is not None and math.isfinite(touchdown_time_s):
        flying &= t <= touchdown_time_s + 0.5  # the error means nothing once the pad holds the vehicle
    fig, axs = plt.subplots(5, 1, figsize=(7.5, 10), sharex=True)
    axs[0].plot(t, arrays["heave_m"], color="C0")
    axs[0].set_ylabel("deck heave d (m)")
    axs[0].set_title("Fig. 8: vertical channel")
    axs[1].plot(t, np.asarray(arrays["h_m"]) - np.asarray(arrays["heave_m"]), color="C1", label="h - d_s")
    axs[1].plot(t, np.asarray(arrays["ref_h_m"]), "k--", lw=0.8, label="H")
    axs[1].axhline(pad_above_deck_m, color="C3", lw=0.8, label="pad")
    axs[1].set_ylabel("height above deck (m)")
    axs[1].legend(fontsize=7)
    e1 = np.where(flying, arrays["e1_m"], np.nan)
    e2 = np.where(flying, arrays["e2_m_s"], np.nan)
    axs[2].plot(t, e1, color="C2")
    axs[2].set_ylabel("e1 (m)")
    axs[3].plot(t, e2, color="C4")
    axs[3].set_ylabel("e2 (m/s)")
    lo, hi = _thrust_limits(vehicle)
    thr = np.asarray(arrays.get("tick_thrust_n", arrays.get("true_thrust_n")))
    axs[4].plot(t, np.where(flying, thr, np.nan), color="C5", label="T commanded")
    if "true_thrust_n" in arrays:
        axs[4].plot(t, arrays["true_thrust_n"], color="0.5", lw=0.6, label="T rotors")
    axs[4].axhline(hi, color="k", ls="--", lw=0.8, label="limits")
    axs[4].axhline(lo, color="k", ls="--", lw=0.8)
    axs[4].set_ylabel("thrust (N)")
    axs[4].set_xlabel("time (s)")
    axs[4].legend(fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig9(arrays: Mapping[str, Any], path: Path) -> Path:
    plt = _pyplot()
    t = np.asarray(arrays["time_s"])
    fig, axs = plt.subplots(7, 1, figsize=(7.5, 12), sharex=True)
    rows = (("x_m", "X (m)"), ("y_m", "Y (m)"), ("vx_m_s", "vX (m/s)"), ("vy_m_s", "vY (m/s)"))
    for ax, (k, lab) in zip(axs[:4], rows, strict=True):
        ax.plot(t, arrays[k])
        ax.set_ylabel(lab)
    for ax, (k, lab) in zip(axs[4:], (("roll_rad", "roll (deg)"), ("pitch_rad", "pitch (deg)"), ("yaw_rad", "yaw (deg)")), strict=True):
        ax.plot(t, np.degrees(np.asarray(arrays[k])))
        ax.set_ylabel(lab)
    axs[0].set_title("Fig. 9: lateral channel and attitude")
    axs[-1].set_xlabel("time (s)")
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def stochastic_analysis(arrays: Mapping[str, Any], gains: Any, window_s: float = 10.0, settle_s: float = 2.0,
                        t_attr: float = 0.0) -> dict[str, Any]:
    """Section IV.D: ``gamma`` of the whole tracking and of the quietest window, and the shares inside.

    ``w = d_s'' / Delta_1``; ``gamma = max |w|^2``. The window ``[t_a, t_a + window_s]`` is the one with
    the smallest ``max |w|`` among those inside the tracking after the attraction time; its states
    are taken from ``t_a + settle_s`` (time for the error to follow the smaller disturbance)."""
    from companion.ellipsoid import heave_disturbances, lyapunov_value

    t = np.asarray(arrays["time_s"])
    _, after = _windows(arrays, t_attr)
    e = np.stack([np.asarray(arrays["e1_m"]), np.asarray(arrays["e2_m_s"])], axis=-1)
    w = np.asarray(arrays["heave_accel_m_s2"]) / float(gains.delta_ship_m_s2)
    idx = np.flatnonzero(after)
    if idx.size < 10:
        raise lm.MetricsError("too few tracking samples for the stochastic analysis")
    gamma_max = float(np.max(w[idx] ** 2))
    ts = t[idx]
    best = (math.inf, ts[0])
    starts = ts[ts <= ts[-1] - window_s]
    for ta in starts[:: max(1, len(starts) // 400)]:
        sel = idx[(ts >= ta) & (ts <= ta + window_s)]
        mx = float(np.max(np.abs(w[sel])))
        if mx < best[0]:
            best = (mx, ta)
    ta = float(best[1])
    win = after & (t >= ta) & (t <= ta + window_s)
    states = after & (t >= ta + settle_s) & (t <= ta + window_s)
    gamma_w = float(np.max(w[win] ** 2))

    def cert(gamma: float) -> np.ndarray:
        from gains.noise import tight_ellipsoid

        d = heave_disturbances(math.sqrt(gamma) * gains.delta_ship_m_s2, gains.delta_wind_m_s2)
        return np.asarray(tight_ellipsoid(gains.k, d, gains.noise_bound).p)

    v = lyapunov_value(gains.p_nominal, e)
    vz = lyapunov_value(gains.p_noise, e)
    p_cert_max = cert(gamma_max)
    p_cert_w = cert(gamma_w)
    return {
        "gamma_max": gamma_max, "max_abs_w": math.sqrt(gamma_max),
        "exceed_share": float(np.mean(np.abs(w[after]) > 1.0)),
        "max_v_p_nominal": float(np.max(v[after])),
        "share_inside_p_nominal": float(np.mean(v[after] <= 1.0)),
        "share_inside_gamma_max_p_nominal": float(np.mean(v[after] <= gamma_max)),
        "share_inside_certified_gamma_max": float(np.mean(lyapunov_value(p_cert_max, e[after]) <= 1.0)),
        "max_v_p_noise": float(np.max(vz[after])),
        "window_start_s": ta, "window_s": window_s, "settle_s": settle_s, "gamma_window": gamma_w,
        "max_v_p_nominal_window": float(np.max(v[states])),
        "share_window_inside_gamma_window_p_nominal": float(np.mean(v[states] <= gamma_w)),
        "share_window_inside_certified_gamma_window": float(np.mean(lyapunov_value(p_cert_w, e[states]) <= 1.0)),
        "_p_cert_max": p_cert_max.tolist(), "_p_cert_window": p_cert_w.tolist(),
    }


def figs10_13(arrays: Mapping[str, Any], gains: Any, out: Path, sa: Mapping[str, Any], t_attr: float = 0.0) -> list[Path]:
    plt = _pyplot()
    t = np.asarray(arrays["time_s"])
    _, after = _windows(arrays, t_attr)
    e1, e2 = np.asarray(arrays["e1_m"]), np.asarray(arrays["e2_m_s"])
    w = np.asarray(arrays["heave_accel_m_s2"]) / float(gains.delta_ship_m_s2)
    paths = []

    def phase(mask: Array, gamma: float, p_cert: Array, title: str, fname: str) -> Path:
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
        ax.plot(e1[mask], e2[mask], ".", ms=2, color="C0", label="state e (true)")
        x, y = ellipse_points(gains.p_nominal)
        ax.plot(x, y, "k-", lw=1.2, label="V = 1 (P_nominal, P1)")
        x, y = ellipse_points(gains.p_nominal, gamma)
        ax.plot(x, y, "r--", lw=1.2, label=f"V = {gamma:.4g} (gamma P1, paper's form)")
        x, y = ellipse_points(np.asarray(p_cert))
        ax.plot(x, y, "g-.", lw=1.2, label="certified for sqrt(gamma) Delta_1, same wind and noise")
        ax.set_xlabel("e1 (m)")
        ax.set_ylabel("e2 (m/s)")
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = out / fname
        fig.savefig(p, dpi=130)
        plt.close(fig)
        return p

    paths.append(phase(after, sa["gamma_max"], np.asarray(sa["_p_cert_max"]),
                       f"Fig. 10: maximum disturbance, V = {sa['gamma_max']:.4g}", "fig10_phase_plane_max.png"))
    fig, axs = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    axs[0].plot(t, arrays["heave_m"])
    axs[0].set_ylabel("deck heave (m)")
    axs[0].set_title("Fig. 11: stochastic deck heave")
    axs[1].plot(t, w, lw=0.6)
    axs[1].axhline(1.0, color="k", ls="--", lw=0.8)
    axs[1].axhline(-1.0, color="k", ls="--", lw=0.8)
    axs[1].set_ylabel("w = d'' / Delta_1")
    axs[1].set_xlabel("time (s)")
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out / "fig11_stochastic_deck.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    ta, L, st = sa["window_start_s"], sa["window_s"], sa["settle_s"]
    states = after & (t >= ta + st) & (t <= ta + L)
    paths.append(phase(states, sa["gamma_window"], np.asarray(sa["_p_cert_window"]),
                       f"Fig. 12: quiet window {ta:.1f}-{ta + L:.1f} s, V = {sa['gamma_window']:.4g}",
                       "fig12_phase_plane_window.png"))
    fig, ax = plt.subplots(figsize=(7.5, 3.5))
    win = (t >= ta) & (t <= ta + L)
    ax.plot(t[win], w[win], lw=0.8)
    mx = math.sqrt(sa["gamma_window"])
    ax.axhline(mx, color="r", ls="--", lw=0.8, label=f"max |w| = {mx:.3f}")
    ax.axhline(-mx, color="r", ls="--", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("w = d'' / Delta_1")
    ax.set_title("Fig. 13: the quiet window's disturbance")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out / "fig13_window_disturbance.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def plot_run(run_dir: str | Path, run_data: Mapping[str, Any] | None = None, gains: Any = None,
             stochastic: bool = False, window_s: float = 10.0) -> list[Path]:
    """Figs. 7-9 (and 10-13 with ``stochastic``) of a ``ship-landing`` run directory."""
    from companion.gainfile import default_gain_file_path, load_gain_file
    from companion.params import load_vehicle

    out = Path(run_dir)
    run = run_data or lm.load_run(out)
    metrics: dict[str, Any] = {}
    mj = out / "metrics.json"
    if mj.exists():
        doc = json.loads(mj.read_text(encoding="utf-8"))
        metrics = doc.get("metrics") or {}
        if gains is None and doc.get("scenario", {}).get("gains"):
            gains = load_gain_file(doc["scenario"]["gains"])
    gains = gains or load_gain_file(default_gain_file_path())
    if not metrics:
        metrics = lm.metrics_from_run(run, lm.Bounds.from_gains(gains))
    a = run["arrays"]
    paths = [fig7(a, gains, out / "fig7_phase_plane.png", metrics),
             fig8(a, load_vehicle(), out / "fig8_vertical.png", touchdown_time_s=metrics.get("touchdown_time_s")),
             fig9(a, out / "fig9_lateral.png")]
    if stochastic:
        t_attr = metrics.get("attraction_time_s") or 0.0
        sa = stochastic_analysis(a, gains, window_s=window_s, t_attr=t_attr)
        paths += figs10_13(a, gains, out, sa, t_attr)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.plot_landing", description="Figures of a ship-landing run directory.")
    ap.add_argument("run_dir")
    ap.add_argument("--gains", default=None, help="gain file (default: the run's, else the paper's)")
    ap.add_argument("--stochastic", action="store_true", help="also Figs. 10-13 (Section IV.D)")
    ap.add_argument("--window", type=float, default=10.0, help="length of the quiet window of Figs. 12-13 (s)")
    try:
        a = ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    from companion.errors import ConfigError
    from companion.gainfile import load_gain_file

    try:
        gains = load_gain_file(a.gains) if a.gains else None
        for p in plot_run(a.run_dir, gains=gains, stochastic=a.stochastic, window_s=a.window):
            print(p)
    except (ConfigError, lm.MetricsError, OSError) as exc:
        print(f"plot_landing: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
