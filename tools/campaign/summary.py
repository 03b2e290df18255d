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
    """Per (sea state, persona, controller, gain file): counts, rates and impulse percentiles; with
    a ship underway per ship cell too (preset, speed, wave heading) and its figures
    (:func:`ship_stats`)."""
    groups: dict[tuple[str, str, str, str, str, float], list[dict[str, Any]]] = {}
    ships: dict[tuple[str, str, str, str, str, float], dict[tuple[str, float, str], list[dict[str, Any]]]] = {}
    for r in rows:
        key = (str(r["sea_state"]), str(r["persona"]), str(r["controller"]), str(r["gain_file"]),
               str(r.get("integral", "none")), float(r.get("hover_thrust_error") or 0.0))
        groups.setdefault(key, []).append(r)
        if "ship" in r:
            ships.setdefault(key, {}).setdefault(ship_cell(r), []).append(r)
    out = []
    for key, rs in sorted(groups.items()):
        if key in ships:
            for cell, rc in sorted(ships[key].items()):
                out.append({**_cell_summary(key, rc), **_ship_cell(cell), **ship_stats(rc)})
        else:
            out.append(_cell_summary(key, rs))
    return out


def ship_cell(r: dict[str, Any]) -> tuple[str, float, str]:
    """A row's ship cell: (preset, speed kn, wave heading)."""
    return str(r["ship"]), float(r["ship_speed_kn"]), str(r["wave_heading"])


def _ship_cell(cell: tuple[str, float, str]) -> dict[str, Any]:
    return {"ship": cell[0], "ship_speed_kn": cell[1], "wave_heading": cell[2]}


def _finite_stat(v: np.ndarray, fn: Any) -> float:
    v = v[np.isfinite(v)]
    return float(fn(v)) if v.size else math.nan


def ship_stats(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A ship cell's figures (:mod:`tools.campaign.ship`): the lateral error against the moving pad
    at touchdown (median, p99 over the landings) and over the ticks over the pad (the landings'
    p99: median and max), the heave error's p99 (max), the deck's roll and pitch at touchdown
    (largest |value|) against the profile's limits, and the wave-offs by cause (sums)."""
    from tools.campaign.ship import CAUSE_KEYS

    lat_td = numbers(rs, "lateral_error_at_touchdown_m")
    lat99 = numbers(rs, "lateral_error_p99_m")
    roll, pitch = numbers(rs, "deck_roll_at_touchdown_deg"), numbers(rs, "deck_pitch_at_touchdown_deg")
    out: dict[str, Any] = {
        "lateral_error_at_touchdown_p99_m": _finite_stat(lat_td, lambda v: np.percentile(v, 99)),
        "lateral_error_p99_median_m": _finite_stat(lat99, np.median),
        "lateral_error_p99_max_m": _finite_stat(lat99, np.max),
        "lateral_target_error_p99_max_m": _finite_stat(numbers(rs, "lateral_target_error_p99_m"), np.max),
        "heave_error_p99_max_m": _finite_stat(numbers(rs, "heave_error_p99_m"), np.max),
        "deck_roll_at_touchdown_max_deg": _finite_stat(np.abs(roll), np.max),
        "deck_pitch_at_touchdown_max_deg": _finite_stat(np.abs(pitch), np.max),
        "deck_max_roll_deg": _finite_stat(numbers(rs, "deck_max_roll_deg"), np.max),
        "deck_max_pitch_deg": _finite_stat(numbers(rs, "deck_max_pitch_deg"), np.max),
        "touchdowns_over_deck_limits": int((numbers(rs, "deck_over_limits_at_touchdown") > 0.5).sum()),
    }
    for k in CAUSE_KEYS:
        out[k] = int(np.nansum(numbers(rs, k)))
    return out


def ship_table(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (persona, controller, gain file, ship preset, speed, wave heading), over the sea states:
    landings, success rate, the impulse median and p99 against the bound, and :func:`ship_stats`."""
    groups: dict[tuple[str, str, str, str, float, str], list[dict[str, Any]]] = {}
    for r in rows:
        if "ship" in r:
            groups.setdefault((str(r["persona"]), str(r["controller"]), str(r["gain_file"]), *ship_cell(r)),
                              []).append(r)
    out = []
    for (persona, ctrl, gfile, ship, speed, heading), rs in sorted(groups.items()):
        imp, bound = numbers(rs, "touchdown_impulse_n_s"), numbers(rs, "impulse_bound_n_s")
        with np.errstate(invalid="ignore"):
            within = np.isfinite(imp) & (imp <= bound)
        out.append({"persona": persona, "controller": ctrl, "gain_file": gfile,
                    **_ship_cell((ship, speed, heading)),
                    "sea_states": ",".join(sorted({str(r["sea_state"]) for r in rs})), "landings": len(rs),
                    "success_rate": float((numbers(rs, "success") > 0.5).mean()),
                    "within_bound_rate": float(within.mean()),
                    "impulse_median_n_s": _finite_stat(imp, np.median),
                    "impulse_p99_n_s": _finite_stat(imp, lambda v: np.percentile(v, 99)),
                    "impulse_bound_n_s": _finite_stat(bound, np.max),
                    "landings_with_wave_off": int((numbers(rs, "wave_offs") > 0).sum()),
                    **ship_stats(rs)})
    return out


def _cell_summary(key: tuple[str, str, str, str, str, float], rs: list[dict[str, Any]]) -> dict[str, Any]:
    """The counts, rates and impulse percentiles of one cell's rows."""
    sea, persona, ctrl, gfile, integ, herr = key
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

    return {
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
    }
