"""Touchdown and tracking figures of a landing (or of a batch of landings), from arrays.

One function, :func:`compute_metrics`, serves both users:

* ``ship-landing`` (:mod:`tools.ship_landing`) builds a :class:`LandingSeries` of batch 1 from the
  simulator's ground-truth record and the companion's tick log (:func:`series_from_run`);
* the Monte Carlo campaign (:mod:`tools.campaign`) fills a :class:`LandingSeries` of batch B from
  in-process arrays as it flies the landings.

Every series is sampled at the control ticks (telemetry times). Arrays are ``(n,)`` for time and
``(n, B)`` for the rest. The error is the **true** heave error of the paper's eq. 9,

    e_1 = h - d_s - H,     e_2 = dh/dt - dd_s/dt - dH/dt,

with ``h``, ``dh/dt`` the vehicle's true height and vertical speed, ``d_s``, ``dd_s/dt`` the true
deck heave and its rate (the pad is ``pad_above_deck_m`` above ``d_s``) and ``H``, ``dH/dt`` the
reference the companion flew at that tick. The companion's own (measured) error carries the
noise ``n = E w_n`` on top.

Figures (per landing):

* touchdown: time, closing speed and impulse of the first contact (the contact model's
  ``m (v_in - min v_rel)``, m times the relative speed change), and ``m |e_2|`` of the last tick
  before it (the paper's measure: "the impulse upon landing (0.3 N s) ... measured by e_2");
* the bounds of the gain file: ``impulse_bound_n_s`` (its tightest certificate) and the paper's
  form ``m sqrt(P_noise[1, 1])`` (about 3 N s for the paper's design);
* the attraction time of eq. 28 from the start of tracking,
  ``T <= (1 / alpha) ln((V_0 - 1) / (sigma - 1))`` with ``V_0 = e_0^T P_noise^-1 e_0``, and after it,
  until touchdown, in the TRACK and DESCEND phases: max ``|e_1|``, max ``|e_2|`` and the share of
  samples with ``V = e^T P^-1 e <= 1`` for ``P_noise`` (the paper's P2), ``P_noise_tight`` and
  ``P_nominal`` (P1);
* the share of flight ticks (CLIMB ... DESCEND) at which the thrust saturated;
* the horizontal distance of the centre of mass from the pad's centre at touchdown;
* the mean pitch and tilt during tracking (paper: 15 degrees under the 15.4 m/s wind);
* deck strike (a first contact in CLIMB, TRACK, WAVE_OFF or HOLD, or one the contact model flags:
  closing speed >= 2 m/s), wave-offs, fall into the sea, the final phase, and success: touchdown
  within the gain file's impulse bound, no deck strike, no wave-off left unresolved (the companion
  ended in TOUCHDOWN or DONE, not in WAVE_OFF, HOLD, FAILED or still flying), not in the sea.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import ellipsoid
from companion.statemachine import Phase

Array = NDArray[np.float64]

PHASE_NAMES: tuple[str, ...] = tuple(p.value for p in Phase)
"""Phase names in the order of their integer codes (``PHASE_CODE[name]``)."""
PHASE_CODE: dict[str, int] = {name: i for i, name in enumerate(PHASE_NAMES)}
TRACK = PHASE_CODE[Phase.TRACK.value]
DESCEND = PHASE_CODE[Phase.DESCEND.value]
WAVE_OFF = PHASE_CODE[Phase.WAVE_OFF.value]
FLIGHT_CODES = tuple(PHASE_CODE[p.value] for p in (Phase.CLIMB, Phase.TRACK, Phase.DESCEND))
HOVER_CODES = tuple(PHASE_CODE[p.value] for p in (Phase.CLIMB, Phase.TRACK, Phase.WAVE_OFF, Phase.HOLD))
"""Phases in which the vehicle is not meant to touch the pad: a first contact then is a deck strike."""
LANDED_NAMES = (Phase.TOUCHDOWN.value, Phase.DONE.value)
UNRESOLVED_CODES = tuple(PHASE_CODE[p.value] for p in (Phase.WAVE_OFF, Phase.HOLD, Phase.FAILED))

METRIC_KEYS: tuple[str, ...] = (
    "touchdown_time_s", "touchdown_time_from_track_s", "touchdown_rel_speed_m_s", "touchdown_impulse_n_s",
    "touchdown_e2_impulse_n_s", "impulse_bound_n_s", "impulse_bound_paper_n_s", "attraction_time_s",
    "max_abs_e1_m", "max_abs_e2_m_s", "share_inside_p_noise", "share_inside_p_noise_tight",
    "share_inside_p_nominal", "thrust_saturation_share", "lateral_error_at_touchdown_m",
    "mean_pitch_deg", "mean_tilt_deg", "touched_down", "deck_strike", "in_sea", "bounces", "wave_offs",
    "final_phase", "success",
)
"""The keys of :func:`compute_metrics`, in table order."""

TABLE_KEYS: tuple[str, ...] = METRIC_KEYS
"""What ``ship-landing`` prints (and writes to ``metrics.json``)."""
HOLD_KEYS: tuple[str, ...] = (
    "attraction_time_s", "max_abs_e1_m", "max_abs_e2_m_s", "share_inside_p_noise", "share_inside_p_noise_tight",
    "share_inside_p_nominal", "thrust_saturation_share", "mean_pitch_deg", "mean_tilt_deg", "deck_strike",
    "wave_offs", "final_phase",
)
"""What ``ship-landing --hold`` (Section IV.D, no descent) prints."""

METRIC_LABELS: dict[str, str] = {
    "touchdown_time_s": "touchdown time (s, since start)",
    "touchdown_time_from_track_s": "touchdown time (s, since tracking started)",
    "touchdown_rel_speed_m_s": "relative vertical speed at touchdown (m/s)",
    "touchdown_impulse_n_s": "touchdown impulse, contact model (N s)",
    "touchdown_e2_impulse_n_s": "m |e2| at the last tick before contact (N s)",
    "impulse_bound_n_s": "impulse bound of the gain file (N s)",
    "impulse_bound_paper_n_s": "impulse bound m sqrt(P_noise[1,1]), paper form (N s)",
    "attraction_time_s": "attraction time, eq. 28 (s)",
    "max_abs_e1_m": "max |e1| after the attraction time (m)",
    "max_abs_e2_m_s": "max |e2| after the attraction time (m/s)",
    "share_inside_p_noise": "share of samples inside P_noise (P2)",
    "share_inside_p_noise_tight": "share of samples inside P_noise_tight",
    "share_inside_p_nominal": "share of samples inside P_nominal (P1)",
    "thrust_saturation_share": "thrust saturation share (flight ticks)",
    "lateral_error_at_touchdown_m": "lateral error at touchdown (m)",
    "mean_pitch_deg": "mean pitch during tracking (deg)",
    "mean_tilt_deg": "mean tilt during tracking (deg)",
    "touched_down": "touched down",
    "deck_strike": "deck strike",
    "in_sea": "fell into the sea",
    "bounces": "bounces",
    "wave_offs": "wave-offs",
    "final_phase": "final phase",
    "success": "success",
}


class MetricsError(ValueError):
    """Inputs of the metrics have inconsistent shapes or are missing: the message names them."""


@dataclass
class LandingSeries:
    """Tick-rate samples of B landings (see the module docstring).

    ``time_s`` (n,) simulation time of each tick; ``phase`` (n, B) codes of :data:`PHASE_NAMES`;
    ``e1_m``, ``e2_m_s`` (n, B) the true heave error; ``pitch_rad``, ``roll_rad`` (n, B) the true
    attitude (Euler ZYX, eq. 3); ``lateral_error_m`` (n, B) the true horizontal distance from the
    pad's centre; ``thrust_saturated`` (n, B) the companion's saturation flag.
    """

    time_s: Array
    phase: NDArray[np.int8]
    e1_m: Array
    e2_m_s: Array
    pitch_rad: Array
    roll_rad: Array
    lateral_error_m: Array
    thrust_saturated: NDArray[np.bool_]

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float)
        if t.ndim != 1:
            raise MetricsError(f"time_s has shape {t.shape}: expected (n,)")
        self.time_s = t
        n = t.shape[0]
        shape: tuple[int, ...] | None = None
        for name in ("phase", "e1_m", "e2_m_s", "pitch_rad", "roll_rad", "lateral_error_m", "thrust_saturated"):
            a = np.asarray(getattr(self, name))
            if a.ndim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[0] != n or (shape is not None and a.shape != shape):
                raise MetricsError(f"{name} has shape {a.shape}: expected ({n}, B) like time_s and the others")
            shape = a.shape
            setattr(self, name, a)

    @property
    def batch(self) -> int:
        return int(self.e1_m.shape[1])


@dataclass
class ContactSummary:
    """The first contact of each of B landings and what followed (arrays (B,); NaN: none)."""

    time_s: Array
    kind: list[str]
    rel_speed_m_s: Array
    impulse_n_s: Array
    deck_strike: NDArray[np.bool_]
    in_sea: NDArray[np.bool_]
    bounces: NDArray[np.int64]

    @classmethod
    def from_events(cls, events: Iterable[Any], batch: int) -> ContactSummary:
        """From contact events (:class:`sitl_bridge.contact.ContactEvent` or their dicts: ``time_s``,
        ``kind``, ``index``, ``rel_vertical_speed_m_s``, ``impulse_n_s``), in any order."""
        t = np.full(batch, np.nan)
        kind = [""] * batch
        v = np.full(batch, np.nan)
        imp = np.full(batch, np.nan)
        strike = np.zeros(batch, dtype=bool)
        sea = np.zeros(batch, dtype=bool)
        bounces = np.zeros(batch, dtype=np.int64)
        rows = [e if isinstance(e, Mapping) else e.as_dict() for e in events]
        for e in sorted(rows, key=lambda r: float(r["time_s"])):
            i = int(e.get("index", 0))
            if not 0 <= i < batch:
                raise MetricsError(f"contact event index {i}: expected 0..{batch - 1}")
            k = str(e["kind"])
            if k == "sea":
                sea[i] = True
                continue
            if k == "deck_strike":
                strike[i] = True
            if k == "bounce":
                bounces[i] += 1
            if np.isnan(t[i]):
                t[i] = float(e["time_s"])
                kind[i] = k
                v[i] = float(e["rel_vertical_speed_m_s"])
                imp[i] = float(e["impulse_n_s"])
        return cls(t, kind, v, imp, strike, sea, bounces)


@dataclass(frozen=True)
class Bounds:
    """What the metrics need of a gain file (:meth:`from_gains` takes a ``GainSet``)."""

    p_nominal: Array
    p_noise: Array
    p_noise_tight: Array
    rate_1_s: float
    impulse_bound_n_s: float
    mass_kg: float
    sigma: float = 1.05
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_gains(cls, gains: Any, sigma: float = 1.05) -> Bounds:
        """From a :class:`companion.gainfile.GainSet`; the eq. 28 rate is its alpha (else min tau),
        as the companion's monitor."""
        rate = gains.alpha if gains.alpha is not None else float(min(gains.tau))
        return cls(np.array(gains.p_nominal), np.array(gains.p_noise), np.array(gains.p_noise_tight),
                   float(rate), float(gains.impulse_bound_n_s), float(gains.mass_kg), float(sigma))

    @property
    def impulse_bound_paper_n_s(self) -> float:
        return self.mass_kg * math.sqrt(float(self.p_noise[1, 1]))


def _vq(p: Array, e1: Array, e2: Array) -> Array:
    q = np.linalg.inv(p)
    return q[0, 0] * e1 * e1 + (q[0, 1] + q[1, 0]) * e1 * e2 + q[1, 1] * e2 * e2


def _first_index(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Index of the first True along axis 0 of (n, B), or -1."""
    any_ = mask.any(axis=0)
    return np.where(any_, mask.argmax(axis=0), -1)


def compute_metrics(series: LandingSeries, contacts: ContactSummary, bounds: Bounds,
                    final_phase: Sequence[str] | None = None,
                    wave_offs: ArrayLike | None = None) -> dict[str, np.ndarray]:
    """The figures of the module docstring for each of the B landings: a dict of (B,) arrays.

    ``final_phase`` (B names) defaults to the last sampled phase; ``wave_offs`` (B,) to the
    number of WAVE_OFF entries seen in ``series.phase``.
    """
    s = series
    n, b = s.e1_m.shape
    if len(contacts.time_s) != b:
        raise MetricsError(f"contacts cover {len(contacts.time_s)} landings: expected {b} like the series")
    t = s.time_s[:, None]
    phase = s.phase
    e1, e2 = s.e1_m, s.e2_m_s
    t_td = contacts.time_s
    td = ~np.isnan(t_td)
    before_td = t < np.where(td, t_td, np.inf)[None, :]

    in_track = phase == TRACK
    first_track = _first_index(in_track)
    has_track = first_track >= 0
    ft = np.maximum(first_track, 0)
    cols = np.arange(b)
    t_track0 = np.where(has_track, s.time_s[ft], np.nan)
    e0 = np.stack([e1[ft, cols], e2[ft, cols]], axis=-1)
    t_attr = np.where(has_track, ellipsoid.attraction_time_s(bounds.p_noise, e0, bounds.rate_1_s, bounds.sigma), np.nan)

    tracking = (in_track | (phase == DESCEND)) & before_td
    window = tracking & (t >= (t_track0 + t_attr)[None, :])
    n_win = window.sum(axis=0)

    def share(p: Array) -> Array:
        inside = (_vq(p, e1, e2) <= 1.0) & window
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n_win > 0, inside.sum(axis=0) / np.maximum(n_win, 1), np.nan)

    with np.errstate(invalid="ignore"):
        max_e1 = np.where(n_win > 0, np.max(np.where(window, np.abs(e1), -np.inf), axis=0), np.nan)
        max_e2 = np.where(n_win > 0, np.max(np.where(window, np.abs(e2), -np.inf), axis=0), np.nan)

    flight = np.isin(phase, FLIGHT_CODES)
    n_flight = flight.sum(axis=0)
    sat_share = np.where(n_flight > 0, (s.thrust_saturated & flight).sum(axis=0) / np.maximum(n_flight, 1), np.nan)

    track_only = in_track & before_td
    n_tr = track_only.sum(axis=0)
    tilt = np.arccos(np.clip(np.cos(s.roll_rad) * np.cos(s.pitch_rad), -1.0, 1.0))
    mean_pitch = np.where(n_tr > 0, np.degrees((s.pitch_rad * track_only).sum(axis=0) / np.maximum(n_tr, 1)), np.nan)
    mean_tilt = np.where(n_tr > 0, np.degrees((tilt * track_only).sum(axis=0) / np.maximum(n_tr, 1)), np.nan)

    # the last tick before the first contact: e2 and the lateral error there
    last_before = np.where(td, before_td.sum(axis=0) - 1, -1)
    lb = np.maximum(last_before, 0)
    ok = td & (last_before >= 0)
    e2_td = np.where(ok, e2[lb, cols], np.nan)
    lat_td = np.where(ok, s.lateral_error_m[lb, cols], np.nan)

    if wave_offs is None:
        w = phase == WAVE_OFF
        entries = w[1:] & ~w[:-1]
        wave_offs = entries.sum(axis=0) + w[0]
    wave_offs = np.asarray(wave_offs, dtype=np.int64)
    if final_phase is None:
        final_phase = [PHASE_NAMES[int(c)] for c in phase[-1]]
    final_names = np.asarray(list(final_phase), dtype=object)
    unresolved = ~np.isin(final_names, LANDED_NAMES)  # a wave-off, hold, failure, or still flying

    # a first contact while the vehicle was not meant to touch (hover, track, wave-off, hold) is a
    # deck strike, whatever the contact model called it (the server does not know the phase)
    ph_td = np.where(ok, phase[lb, cols], -1)
    strike = contacts.deck_strike | np.isin(ph_td, HOVER_CODES)
    touched = td & np.array([k in ("touchdown", "bounce") for k in contacts.kind]) & ~np.isin(ph_td, HOVER_CODES)
    impulse = contacts.impulse_n_s
    with np.errstate(invalid="ignore"):
        within = impulse <= bounds.impulse_bound_n_s
    success = touched & within & ~strike & ~contacts.in_sea & ~unresolved

    return {
        "touchdown_time_s": np.where(td, t_td, np.nan),
        "touchdown_time_from_track_s": t_td - t_track0,
        "touchdown_rel_speed_m_s": contacts.rel_speed_m_s.copy(),
        "touchdown_impulse_n_s": impulse.copy(),
        "touchdown_e2_impulse_n_s": bounds.mass_kg * np.abs(e2_td),
        "impulse_bound_n_s": np.full(b, bounds.impulse_bound_n_s),
        "impulse_bound_paper_n_s": np.full(b, bounds.impulse_bound_paper_n_s),
        "attraction_time_s": t_attr,
        "max_abs_e1_m": max_e1,
        "max_abs_e2_m_s": max_e2,
        "share_inside_p_noise": share(bounds.p_noise),
        "share_inside_p_noise_tight": share(bounds.p_noise_tight),
        "share_inside_p_nominal": share(bounds.p_nominal),
        "thrust_saturation_share": sat_share,
        "lateral_error_at_touchdown_m": lat_td,
        "mean_pitch_deg": mean_pitch,
        "mean_tilt_deg": mean_tilt,
        "touched_down": touched,
        "deck_strike": strike,
        "in_sea": contacts.in_sea.copy(),
        "bounces": contacts.bounces.copy(),
        "wave_offs": wave_offs,
        "final_phase": final_names,
        "success": success,
    }


def metrics_row(metrics: Mapping[str, np.ndarray], i: int = 0) -> dict[str, Any]:
    """Landing ``i`` of :func:`compute_metrics` as plain Python values (JSON-able; NaN -> None)."""
    out: dict[str, Any] = {}
    for k in METRIC_KEYS:
        v = metrics[k][i]
        if isinstance(v, (np.bool_, bool)):
            out[k] = bool(v)
        elif isinstance(v, (np.integer, int)):
            out[k] = int(v)
        elif isinstance(v, (np.floating, float)):
            out[k] = None if not math.isfinite(float(v)) else float(v)
        else:
            out[k] = str(v)
    return out


def format_value(key: str, value: Any) -> str:
    """How the table prints a value (the JSON keeps full precision)."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if key.startswith("share") or key.endswith("share"):
            return f"{100.0 * value:.1f} %"
        return f"{value:.4g}"
    return str(value)


def format_table(row: Mapping[str, Any], keys: Sequence[str] = METRIC_KEYS) -> str:
    """A two-column text table of :func:`metrics_row` values."""
    width = max(len(METRIC_LABELS[k]) for k in keys)
    lines = [f"{METRIC_LABELS[k]:<{width}}  {format_value(k, row.get(k))}" for k in keys]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# A run directory: the simulator's ground-truth record and the companion's tick log
# --------------------------------------------------------------------------------------------
RUN_RECORD_DIR = "record"
"""Sub-directory of a run with the simulator's ground-truth record (:mod:`sitl_bridge.record`)."""
RUN_COMPANION_DIR = "companion"
"""Sub-directory of a run with the companion's logs (``ticks.csv``, ``run.json``, ``companion.tlog``)."""


def _col(ticks: Mapping[str, Sequence[Any]], name: str, n: int) -> Array:
    v = ticks.get(name)
    if v is None:
        return np.full(n, np.nan)
    out = np.empty(n)
    for i, x in enumerate(v):
        try:
            out[i] = float(x)
        except (TypeError, ValueError):
            out[i] = np.nan
    return out


def run_arrays(ticks: Mapping[str, Sequence[Any]], record: Mapping[str, Any], member: int = 0,
               pad_above_deck_m: float = 1.0) -> dict[str, Any]:
    """The tick-rate arrays of one run: the companion's columns and the truth interpolated at the ticks.

    ``ticks``: columns of ``ticks.csv``; ``record``: :func:`sitl_bridge.record.load_record`'s
    ``{"arrays": ...}`` (with a ship underway, ``metadata.world_config.ship`` not ``paper``, the true
    deck is the pad's height less ``pad_above_deck_m``). The reference ``H``, ``dH/dt`` comes from the tick log's ``ref_h_m``,
    ``ref_rate_m_s`` where written, else from the measured error it flew:
    ``H = h - d_s - e_1`` and ``dH/dt = dh/dt - dd_s/dt - e_2`` with the tick's own measured values
    (the measurement noise cancels, it is in both).
    """
    from companion import frames

    t = _col(ticks, "t_s", len(ticks.get("t_s", [])))
    n = t.size
    if n == 0:
        raise MetricsError("the tick log has no rows")
    phase = [str(p) for p in ticks.get("phase", [""] * n)]
    a = record["arrays"]
    tr = np.asarray(a["time_s"], dtype=float)
    if tr.size < 2:
        raise MetricsError("the ground-truth record has fewer than 2 samples")

    def m(name: str) -> Array:
        return np.asarray(a[name])[:, member]

    def at(v: Array) -> Array:
        return np.interp(t, tr, np.asarray(v, dtype=float))

    pos, vel = m("pos_ned_m"), m("vel_ned_m_s")
    heave, heave_rate = m("heave_m"), m("heave_rate_m_s")
    world = (record.get("metadata") or {}).get("world_config") or {}
    if str(world.get("ship", "paper")) != "paper":
        # a ship underway (issue 13): the world's "heave" is the pad's motion about its mean height
        # above the waterline; the deck the controller flies is the pad less pad_above_deck_m
        heave = -m("pad_pos_ned_m")[:, 2] - pad_above_deck_m
        heave_rate = -m("pad_vel_ned_m_s")[:, 2]
    roll, pitch, yaw = frames.euler_from_quat(m("q_ned_to_frd"))
    out: dict[str, Any] = {
        "time_s": t, "phase": phase,
        "x_m": at(pos[:, 0]), "y_m": at(pos[:, 1]), "h_m": at(-pos[:, 2]),
        "vx_m_s": at(vel[:, 0]), "vy_m_s": at(vel[:, 1]), "vh_m_s": at(-vel[:, 2]),
        "roll_rad": at(roll), "pitch_rad": at(pitch), "yaw_rad": at(np.unwrap(yaw)),
        "heave_m": at(heave), "heave_rate_m_s": at(heave_rate),
        "heave_accel_m_s2": at(m("heave_accel_m_s2")),
        "pad_x_m": at(m("pad_pos_ned_m")[:, 0]), "pad_y_m": at(m("pad_pos_ned_m")[:, 1]),
        "true_thrust_n": at(m("thrust_n")),
    }
    for name in ("e1_m", "e2_m_s", "v_noise", "v_nominal", "u_m_s2", "thrust_n", "thrust", "deck_m",
                 "ref_h_m", "ref_rate_m_s", "thrust_saturated", "z_m", "vz_m_s", "pad_z_m", "pad_vz_m_s", "h_m"):
        out[f"tick_{name}"] = _col(ticks, name, n)
    h_ref = out["tick_ref_h_m"]
    derived = out["tick_h_m"] - out["tick_deck_m"] - out["tick_e1_m"]
    out["ref_h_m"] = np.where(np.isfinite(h_ref), h_ref, derived)
    r_ref = out["tick_ref_rate_m_s"]
    derived_r = -out["tick_vz_m_s"] + out["tick_pad_vz_m_s"] - out["tick_e2_m_s"]
    out["ref_rate_m_s"] = np.where(np.isfinite(r_ref), r_ref, derived_r)
    # the deck the controller flew on: the live pad (then the true deck is the truth), or the
    # frozen mean deck of the phases before the climb and of a wave-off (then that is the truth)
    meas_deck = -out["tick_pad_z_m"] - pad_above_deck_m if "tick_pad_z_m" in out else out["tick_deck_m"]
    live = ~(np.abs(out["tick_deck_m"] - meas_deck) > 1e-3)
    # with relative_estimator on the controller's deck is the filtered one (a few cm off the
    # received pad): live too in a live-deck phase with fresh deck data (the procedure's rule)
    age = _col(ticks, "deck_age_s", n)
    live_phase = np.isin(np.asarray(phase), ["CLIMB", "TRACK", "DESCEND", "TOUCHDOWN", "WAVE_OFF"])
    live |= live_phase & (age <= 0.5) & (np.abs(out["tick_deck_m"] - meas_deck) < 0.5)
    out["live_deck"] = live
    out["e1_m"] = out["h_m"] - np.where(live, out["heave_m"], out["tick_deck_m"]) - out["ref_h_m"]
    out["e2_m_s"] = out["vh_m_s"] - np.where(live, out["heave_rate_m_s"], 0.0) - out["ref_rate_m_s"]
    out["lateral_error_m"] = np.hypot(out["x_m"] - out["pad_x_m"], out["y_m"] - out["pad_y_m"])
    out["thrust_saturated"] = np.nan_to_num(out["tick_thrust_saturated"]) > 0.5
    return out


def series_from_run(arrays: Mapping[str, Any]) -> LandingSeries:
    """The batch-1 :class:`LandingSeries` of :func:`run_arrays`."""
    phase = np.array([PHASE_CODE.get(p, -1) for p in arrays["phase"]], dtype=np.int8)
    return LandingSeries(arrays["time_s"], phase, arrays["e1_m"], arrays["e2_m_s"], arrays["pitch_rad"],
                         arrays["roll_rad"], arrays["lateral_error_m"], arrays["thrust_saturated"])


def load_run(run_dir: str | Path) -> dict[str, Any]:
    """Read a ``ship-landing`` run directory: ``{"arrays", "events", "record_metadata", "companion_run"}``."""
    from companion.logs import read_ticks
    from sitl_bridge.record import load_record

    d = Path(run_dir)
    ticks_path = d / RUN_COMPANION_DIR / "ticks.csv"
    if not ticks_path.exists():
        raise MetricsError(f"{ticks_path}: no tick log (expected a ship-landing run directory)")
    rec = load_record(d / RUN_RECORD_DIR)
    ticks = read_ticks(ticks_path)
    run_json = d / RUN_COMPANION_DIR / "run.json"
    comp = load_json(run_json) if run_json.exists() else {}
    return {"arrays": run_arrays(ticks, rec), "events": rec["events"], "record_metadata": rec["metadata"],
            "companion_run": comp}


def metrics_from_run(run: Mapping[str, Any], bounds: Bounds) -> dict[str, Any]:
    """:func:`compute_metrics` of a loaded run (batch 1) as one row of plain values."""
    series = series_from_run(run["arrays"])
    contacts = ContactSummary.from_events(run["events"], 1)
    comp = run.get("companion_run") or {}
    final = comp.get("phase")
    wave_offs = None
    if comp.get("transitions"):
        wave_offs = [sum(1 for tr in comp["transitions"] if len(tr) > 2 and tr[2] == Phase.WAVE_OFF.value)]
    met = compute_metrics(series, contacts, bounds, final_phase=[final] if final else None, wave_offs=wave_offs)
    return metrics_row(met, 0)


def load_json(path: str | Path) -> Any:
    import json

    return json.loads(Path(path).read_text(encoding="utf-8"))
