"""The ship underway in a campaign (issue 13): the relative wave headings, what the batch adds to
the controller's measurement (the deck's attitude, the pad's acceleration), the deck limits per
member, and the figures against the moving pad.

Wave headings are relative to the ship's course, by the names seakeeping uses
(:data:`WAVE_HEADINGS`): ``head`` (the waves from ahead), ``bow-quartering`` (45 deg off the bow),
``beam`` (90 deg), ``stern-quartering`` (135 deg), ``following`` (from astern), or a number of
degrees; the world's ``wave_from_deg`` is the course plus that angle (waves on the starboard side
for a positive one; :mod:`sitl_bridge.ship`).

What the batch feeds the controller in ship mode (the daemon's ODOMETRY path, per tick):

* the pad's position and velocity with the relative-measurement noise (as on the paper's deck) and
  the deck's attitude (ODOMETRY's ``q``), which the procedure's heading alignment and the deck
  limits read;
* the pad's acceleration: with the profile's ``odometry_accel_filter_s`` > 0 the daemon's estimate
  from successive ODOMETRY velocities (:class:`companion.deck_source.VelocityDerivative`, the
  daemon's own class at B members: ``tools/campaign/batch.py`` ``ShipDeck``); else, with
  ``deck_source`` ``beacon`` or ``auto``, the world's (FOLLOW_TARGET's); else none. The beacon's own
  rate, extrapolation and global-to-local conversion are not flown in-process (the UDP tests do).

The deck limits are the daemon's own :class:`companion.deck_source.DeckTiltMonitor` and
:func:`companion.deck_source.deck_limits_reasons` at B members: the largest |roll| and |pitch| per
0.5 s bin over the profile's window, compared with its limits.

The figures (:func:`ship_metrics`), per landing, against the MOVING pad: the lateral distance of
the centre of mass from the pad's centre at the last tick before the first contact (the paper's
``lateral_error_at_touchdown_m`` then) and its 99th percentile over the ticks meant to be over the
pad (DESCEND, and TRACK once the lateral transfer has ended); the distance from the lateral
reference (the pad plus the transfer's offset) over all of TRACK and DESCEND; the 99th percentile of
the true heave error |e_1| over TRACK and DESCEND (the pad's own heave, pitch and roll through the
lever arm included); the deck's roll and pitch at touchdown and whether they were beyond the
profile's limits; the wave-offs by cause (:data:`WAVE_OFF_CAUSES`, from the state machine's reasons).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.control.law import Measurement
from tools.landing_metrics import DESCEND, HOVER_CODES, TRACK

Array = NDArray[np.float64]

WAVE_HEADINGS: dict[str, float] = {"head": 0.0, "bow-quartering": 45.0, "beam": 90.0, "stern-quartering": 135.0,
                                   "following": 180.0}
"""The relative wave headings by name: where the waves come from, degrees off the bow."""

WAVE_OFF_CAUSES: tuple[tuple[str, str], ...] = (
    ("deck_limits", "deck limits"),
    ("ellipsoid", "error left the certified ellipsoid"),
    ("no_contact", "no contact at the end of the descent"),
    ("no_window", "no touchdown window"),
    ("invalid_input", "invalid input"),
    ("deck_stale", "deck data stale"),
)
"""(column suffix, the start of :func:`companion.statemachine.transition`'s reason) per cause;
any other reason counts as ``other``."""
CAUSE_KEYS: tuple[str, ...] = tuple(f"wave_offs_{c}" for c, _ in WAVE_OFF_CAUSES) + ("wave_offs_other",)

SHIP_KEYS: tuple[str, ...] = (
    "ship", "ship_speed_kn", "wave_heading", "wave_heading_deg", "ship_course_deg", "wave_from_deg",
    "lateral_error_p99_m", "lateral_target_error_p99_m", "heave_error_p99_m",
    "deck_roll_at_touchdown_deg", "deck_pitch_at_touchdown_deg", "deck_over_limits_at_touchdown",
    "deck_max_roll_deg", "deck_max_pitch_deg", *CAUSE_KEYS,
)
"""The columns a ship campaign adds to ``landings.csv`` (after :data:`tools.campaign.results.CSV_COLUMNS`)."""


def wave_heading_deg(name: str) -> float:
    """The relative wave heading (deg off the bow) of a name of :data:`WAVE_HEADINGS` or a number
    in -180..360; ValueError (one line) otherwise."""
    key = str(name).strip().lower()
    if key in WAVE_HEADINGS:
        return WAVE_HEADINGS[key]
    try:
        v = float(key)
    except ValueError:
        raise ValueError(f"wave heading {name!r}: expected one of {', '.join(WAVE_HEADINGS)} "
                         "or degrees off the bow (-180..360)") from None
    if not (math.isfinite(v) and -180.0 <= v <= 360.0):
        raise ValueError(f"wave heading {name!r}: expected degrees off the bow in -180..360")
    return v


def keep_live_deck(cm: Measurement, meas: Measurement, live: NDArray[np.bool_]) -> Measurement:
    """The procedure's measurement of a batch (``cm``, from ``meas``) with each member's deck
    attitude and pad acceleration as the daemon would give that member alone.

    :meth:`companion.procedure.LandingProcedure.measurement` puts the frozen pad in for the members
    whose pad is not live (DONE, HOLD, ...) and rebuilds the measurement without the deck attitude
    and the pad acceleration: right for the daemon's one member (not live: no feed-forward, no
    heading turn), but in a batch it took them from EVERY member as soon as one had landed, so the
    late landings flew without the pad's acceleration (the campaign's beam-sea lateral error of
    0.3-0.6 m that the UDP runs never showed). Here the live members keep theirs; the others get a
    NaN attitude (the heading alignment and the ship's heading leave them alone) and a zero
    acceleration (no feed-forward; :class:`companion.approach.PadAccelLead` restarts them)."""
    if cm is meas or (meas.pad_q_ned_to_frd is None and meas.pad_accel_ned_m_s2 is None):
        return cm
    lv = np.asarray(live, dtype=bool)[:, None]
    q = meas.pad_q_ned_to_frd
    a = meas.pad_accel_ned_m_s2
    return dataclasses.replace(
        cm, pad_q_ned_to_frd=None if q is None else np.where(lv, np.asarray(q, dtype=float), np.nan),
        pad_accel_ned_m_s2=None if a is None else np.where(lv, np.asarray(a, dtype=float), 0.0))


def wave_off_causes(transitions: Sequence[tuple[float, int, str, str, str]], batch: int) -> dict[str, NDArray[Any]]:
    """The wave-offs per member by cause (:data:`CAUSE_KEYS`) from the transitions
    ``(t, member, old phase, new phase, reason)``."""
    out = {k: np.zeros(batch, dtype=np.int64) for k in CAUSE_KEYS}
    for _, i, _, new, reason in transitions:
        if new != "WAVE_OFF":
            continue
        key = "wave_offs_other"
        for c, prefix in WAVE_OFF_CAUSES:
            if str(reason).startswith(prefix):
                key = f"wave_offs_{c}"
                break
        out[key][int(i)] += 1
    return out


def ship_metrics(time_s: Array, phase: NDArray[np.int8], e1_m: Array, lateral_m: Array, target_m: Array,
                 over_pad: NDArray[np.bool_], deck_roll_rad: Array, deck_pitch_rad: Array,
                 contact_time_s: Array, max_roll_deg: float, max_pitch_deg: float,
                 settle_s: float = 0.0) -> dict[str, NDArray[Any]]:
    """The figures of the module docstring for B landings (arrays (n,) and (n, B); (B,) out).

    ``lateral_m``: the distance from the pad's centre; ``target_m``: from the lateral reference;
    ``over_pad``: the reference offset is zero (the vehicle is meant to be over the pad);
    ``settle_s``: the station-keeping figure leaves out the first ``settle_s`` of each stretch over
    the pad (the profile's ``transfer_settle_s``: the window of the UDP measurements, docs/control.md
    section 11, from the end of the transfer plus 2 s to the first contact)."""
    t = np.asarray(time_s, dtype=float)[:, None]
    n, b = e1_m.shape
    td = np.isfinite(contact_time_s)
    before = t < np.where(td, contact_time_s, np.inf)[None, :]
    tracking = ((phase == TRACK) | (phase == DESCEND)) & before
    station = tracking & ((phase == DESCEND) | over_pad)
    if settle_s > 0.0 and n:  # time since the start of each stretch of station ticks
        starts = station & ~np.vstack([np.zeros((1, b), dtype=bool), station[:-1]])
        first = np.maximum.accumulate(np.where(starts, np.arange(n)[:, None], 0), axis=0)
        station = station & (t - t[first, 0] >= settle_s - 1e-9)

    def p99(x: Array, sel: NDArray[np.bool_]) -> Array:
        out = np.full(b, np.nan)
        for i in range(b):
            if sel[:, i].any():
                out[i] = float(np.percentile(x[sel[:, i], i], 99))
        return out

    cols = np.arange(b)
    last = np.where(td, before.sum(axis=0) - 1, -1)
    ok = td & (last >= 0)
    lb = np.maximum(last, 0)
    roll_td = np.where(ok, np.degrees(deck_roll_rad[lb, cols]), np.nan)
    pitch_td = np.where(ok, np.degrees(deck_pitch_rad[lb, cols]), np.nan)
    landed_phase = ok & ~np.isin(phase[lb, cols], HOVER_CODES)
    with np.errstate(invalid="ignore"):
        over = landed_phase & (((max_roll_deg > 0.0) & (np.abs(roll_td) > max_roll_deg))
                               | ((max_pitch_deg > 0.0) & (np.abs(pitch_td) > max_pitch_deg)))
    return {
        "lateral_error_p99_m": p99(lateral_m, station),
        "lateral_target_error_p99_m": p99(target_m, tracking),
        "heave_error_p99_m": p99(np.abs(e1_m), tracking),
        "deck_roll_at_touchdown_deg": roll_td,
        "deck_pitch_at_touchdown_deg": pitch_td,
        "deck_over_limits_at_touchdown": over,
    }


def ship_row_values(values: dict[str, Any], i: int) -> dict[str, Any]:
    """Member ``i`` of per-landing arrays as plain values."""
    out: dict[str, Any] = {}
    for k, v in values.items():
        x = v[i] if isinstance(v, np.ndarray) else v
        out[k] = x.item() if hasattr(x, "item") else x
    return out
