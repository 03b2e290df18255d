"""The statistics of a campaign: per (sea state, persona, controller, gain file) cell, counts,
rates and touchdown-impulse percentiles of its landings' rows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def numbers(rows: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    """Column ``key`` of ``rows`` as floats (missing -> NaN)."""
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows], dtype=float)


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (sea state, persona, controller, gain file): counts, rates and impulse percentiles."""
    groups: dict[tuple[str, str, str, str, str, float], list[dict[str, Any]]] = {}
    for r in rows:
        key = (str(r["sea_state"]), str(r["persona"]), str(r["controller"]), str(r["gain_file"]),
               str(r.get("integral", "none")), float(r.get("hover_thrust_error") or 0.0))
        groups.setdefault(key, []).append(r)
    out = []
    for (sea, persona, ctrl, gfile, integ, herr), rs in sorted(groups.items()):
        imp = numbers(rs, "touchdown_impulse_n_s")
        bound = numbers(rs, "impulse_bound_n_s")
        ok = ~np.isnan(imp)
        succ = numbers(rs, "success") > 0.5
        within = ok & (imp <= bound)

        def pct(q: float, imp: np.ndarray = imp, ok: np.ndarray = ok) -> float:
            return float(np.percentile(imp[ok], q)) if ok.any() else math.nan

        def mean(key: str, rs: list[dict[str, Any]] = rs) -> float:
            v = numbers(rs, key)
            return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan

        out.append({
            "sea_state": sea, "persona": persona, "controller": ctrl, "gain_file": gfile, "integral": integ,
            "hover_thrust_error": herr, "landings": len(rs),
            "touched_down": int(ok.sum()), "success_rate": float(succ.mean()),
            "within_bound_rate": float(within.sum() / len(rs)),
            "impulse_median_n_s": pct(50), "impulse_p99_n_s": pct(99), "impulse_max_n_s": float(np.max(imp[ok])) if ok.any() else math.nan,
            "impulse_bound_n_s": float(np.nanmax(bound)) if np.isfinite(bound).any() else math.nan,
            "rel_speed_median_m_s": float(np.nanmedian(numbers(rs, "touchdown_rel_speed_m_s"))) if ok.any() else math.nan,
            "deck_strikes": int((numbers(rs, "deck_strike") > 0.5).sum()),
            "in_sea": int((numbers(rs, "in_sea") > 0.5).sum()),
            "wave_offs": int(np.nansum(numbers(rs, "wave_offs"))),
            "landings_with_wave_off": int((numbers(rs, "wave_offs") > 0).sum()),
            "unresolved": int(sum(1 for r in rs if str(r.get("final_phase")) in ("WAVE_OFF", "HOLD", "FAILED"))),
            "share_inside_p_noise_mean": mean("share_inside_p_noise"),
            "share_inside_p_noise_min": float(np.nanmin(numbers(rs, "share_inside_p_noise"))) if np.isfinite(numbers(rs, "share_inside_p_noise")).any() else math.nan,
            "share_inside_p_noise_tight_mean": mean("share_inside_p_noise_tight"),
            "max_abs_e2_m_s_max": float(np.nanmax(numbers(rs, "max_abs_e2_m_s"))) if np.isfinite(numbers(rs, "max_abs_e2_m_s")).any() else math.nan,
            "thrust_saturation_share_mean": mean("thrust_saturation_share"),
            "thrust_saturation_share_max": float(np.nanmax(numbers(rs, "thrust_saturation_share")))
            if np.isfinite(numbers(rs, "thrust_saturation_share")).any() else math.nan,
            "track_height_offset_median_m": float(np.nanmedian(np.abs(numbers(rs, "track_mean_e1_m"))))
            if np.isfinite(numbers(rs, "track_mean_e1_m")).any() else math.nan,
            "track_height_offset_max_m": float(np.nanmax(np.abs(numbers(rs, "track_mean_e1_m"))))
            if np.isfinite(numbers(rs, "track_mean_e1_m")).any() else math.nan,
            "lateral_error_at_touchdown_median_m": float(np.nanmedian(numbers(rs, "lateral_error_at_touchdown_m"))) if ok.any() else math.nan,
            "mean_pitch_deg_mean": mean("mean_pitch_deg"),
        })
    return out
