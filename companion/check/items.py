"""The items of the pre-flight check: each turns what :func:`companion.check.run.run_check`
gathered into one :class:`CheckItem` (PASS / WARN / FAIL, one line of numbers).

The rules (``docs/safety.md``, "Pre-flight check"):

* ``link``: a HEARTBEAT from the autopilot (system and component of the link's config).
* ``identity``: AUTOPILOT_VERSION answered; the firmware is PX4 or ArduPilot.
* ``rate-position``, ``rate-attitude``: distinct samples per second of the autopilot's clock at
  least ``RATE_TOLERANCE`` of the control rate requested.
* ``params``: every parameter the set-up reads or sets is read; the values it would set shown.
* ``hover``: the hover-thrust parameter read, in range, and within ``hover_tolerance`` of the
  vehicle's ``1 / (T/W)`` (:func:`companion.gain_fit.gain_fit`).
* ``gain-fit``: the gain file fits the thrust margin and the loop is carried at the control rate
  with the measured command delay (the shortest answer time of the check's requests).
* ``deck``: the ship's ODOMETRY arrives; its hold (one period) is within the loop's delay margin
  (a sample held ``1 / rate`` is that much more delay on the deck part of the error); its age on
  the telemetry clock is within the profile's ``deck_timeout_s``.
* ``deck-noise``: ``3 sigma`` of the noise on the measured heave error (the deck's height and
  vertical speed and the vehicle's own, :func:`companion.check.noise.local_fit_noise`) at most
  ``NOISE_TOLERANCE`` times the gain file's bound ``E``.
* ``signing``: the key given / loaded, and the autopilot's frames signed with it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from companion.autopilot import AutopilotKind, profile_for
from companion.check.collect import Collector, Stream, decode_version
from companion.check.noise import local_fit_noise
from companion.check.report import CheckItem, Status
from companion.control.thrust import HOVER_MAX, HOVER_MIN
from companion.gain_fit import GainFit, gain_fit
from companion.gainfile import GainSet
from companion.params import VehicleParams
from companion.profile import LandingProfile

if TYPE_CHECKING:
    from companion.link import CommandTransaction, CompanionLink, ParamTransaction

RATE_TOLERANCE = 0.8
"""A telemetry stream passes at 80 % of the requested rate (a lost frame in five)."""
NOISE_TOLERANCE = 1.35
"""3 sigma of the deck noise may exceed the gain file's bound by 35 %: the simulator draws
sigma = E / 3 exactly (a deck that matches the design sits at 1.0), and the estimate from the
check's 2 s at 50 Hz scatters by 8 % (Monte Carlo, 300 runs: mean 0.985, std 0.082, largest
1.22), so a matching deck fails about once in 10^5 checks and one at twice the bound always."""
JITTER_WARN = 0.5
"""Arrival jitter (std of the intervals over their mean) above which a stream warns."""
ASSUMED_DELAY_S = 0.02
"""Command delay used when no request was answered (one period at 50 Hz)."""
CAP_MAVLINK2 = 8192
CAP_SET_ATTITUDE_TARGET = 64
MAV_TYPES = {1: "fixed wing", 2: "quadrotor", 3: "coaxial", 4: "helicopter", 13: "hexarotor",
             14: "octorotor", 15: "tricopter"}


def _param_value(txs: dict[str, ParamTransaction], name: str) -> float | None:
    tx = txs.get(name)
    return tx.result if tx is not None and tx.ok and tx.result is not None else None


def fit_for(gains: GainSet, vehicle: VehicleParams, kind: AutopilotKind | None, txs: dict[str, ParamTransaction],
            profile: LandingProfile, delay_s: float, hover_tolerance: float) -> GainFit:
    """The gain fit at the hover thrust read (or the companion's fallback when it was not)."""
    hover = _param_value(txs, profile_for(kind).hover_param) if kind is not None else None
    if hover is None or not HOVER_MIN <= hover <= HOVER_MAX:
        hover = profile.hover_thrust_fallback or vehicle.hover_thrust_norm
    delay = delay_s if math.isfinite(delay_s) else ASSUMED_DELAY_S
    return gain_fit(gains, vehicle, hover, profile.control_rate_hz, delay, hover_tolerance=hover_tolerance)


def link_item(link: CompanionLink, col: Collector, listen_from: float) -> CheckItem:
    hb = link.heartbeat
    assert hb is not None
    kind = link.kind
    mode = profile_for(kind).mode_name(hb.custom_mode) if kind is not None else f"custom mode {hb.custom_mode}"
    bad = link.rx_bad()
    data = {"autopilot": hb.autopilot, "mav_type": hb.mav_type, "custom_mode": hb.custom_mode, "mode": mode,
            "armed": hb.armed, "system_status": hb.system_status, "frames": col.autopilot_frames, "rx_bad": bad,
            "rejections": link.rejections()}
    text = (f"HEARTBEAT from system {link.cfg.vehicle_system_id} component {link.cfg.autopilot_component_id}: "
            f"{MAV_TYPES.get(hb.mav_type, f'type {hb.mav_type}')}, {mode}, {'armed' if hb.armed else 'disarmed'}; "
            f"{col.autopilot_frames} frames, {bad} bad")
    return CheckItem("link", Status.WARN if bad else Status.PASS, text, data)


def identity_item(link: CompanionLink, col: Collector, tx: CommandTransaction,
                  fallback: CommandTransaction | None) -> CheckItem:
    hb = link.heartbeat
    assert hb is not None
    kind = link.kind
    if kind is None:
        return CheckItem("identity", Status.FAIL, f"HEARTBEAT.autopilot = {hb.autopilot}: neither PX4 (12) nor "
                         "ArduPilot (3) (use --autopilot-type px4 or ardupilot)", {"autopilot": hb.autopilot})
    v = col.autopilot_version
    if v is None:
        why = (fallback.error if fallback is not None and fallback.error else tx.error) or "accepted, never sent"
        return CheckItem("identity", Status.FAIL, f"{kind.value}: no AUTOPILOT_VERSION ({why})",
                         {"firmware": kind.value})
    version = decode_version(int(v.flight_sw_version))
    raw = v.flight_custom_version
    custom = bytes(raw if isinstance(raw, (bytes, bytearray)) else [int(b) & 0xFF for b in raw])
    git = custom.rstrip(b"\x00").hex() if any(c < 32 or c > 126 for c in custom.rstrip(b"\x00")) else \
        custom.rstrip(b"\x00").decode("ascii")
    caps = int(v.capabilities)
    missing = [n for n, bit in (("MAVLINK2", CAP_MAVLINK2), ("SET_ATTITUDE_TARGET", CAP_SET_ATTITUDE_TARGET))
               if not caps & bit]
    data = {"firmware": kind.value, "version": version, "flight_sw_version": int(v.flight_sw_version),
            "custom_version": git, "capabilities": caps, "uid": int(v.uid), "missing_capabilities": missing}
    text = f"{kind.value} {version}, build {git or '-'}, uid {int(v.uid):x}"
    if missing:
        return CheckItem("identity", Status.WARN, text + f"; capabilities lack {', '.join(missing)}", data)
    return CheckItem("identity", Status.PASS, text + "; MAVLINK2, SET_ATTITUDE_TARGET", data)


def rate_item(name: str, message: str, stream: Stream, requested_hz: float, tx: CommandTransaction,
              tolerance: float) -> CheckItem:
    rate = stream.rate_hz()
    jit_s, jit_rel = stream.arrival_jitter()
    asked = "accepted" if tx.ok else (tx.error or "no answer yet")
    data = {"message": message, "rate_hz": rate, "requested_hz": requested_hz, "samples": stream.count,
            "jitter_s": jit_s, "jitter_fraction": jit_rel, "interval_request": asked}
    if stream.count < 2:
        return CheckItem(name, Status.FAIL, f"{stream.count} {message} while listening ({requested_hz:g} Hz "
                         f"requested: {asked})", data)
    text = (f"{message} {rate:.1f} Hz of {requested_hz:g} Hz requested ({asked}), {stream.count} samples, "
            f"arrival jitter {jit_s * 1e3:.1f} ms")
    if not rate >= tolerance * requested_hz:
        return CheckItem(name, Status.FAIL, text + f": below {tolerance:.0%} of the control rate", data)
    if jit_rel > JITTER_WARN:
        return CheckItem(name, Status.WARN, text + f" ({jit_rel:.0%} of the period)", data)
    return CheckItem(name, Status.PASS, text, data)


def params_item(planned: list[tuple[str, str, Callable[[float], float | None]]], txs: dict[str, ParamTransaction],
                kind: AutopilotKind | None) -> CheckItem:
    if kind is None:
        return CheckItem("params", Status.SKIP, "not checked: unknown autopilot")
    rows: list[dict[str, Any]] = []
    unread: list[str] = []
    errors: set[str] = set()
    diffs: list[str] = []
    for name, why, want_of in planned:
        tx = txs[name]
        have = tx.result if tx.ok else None
        if have is None:
            unread.append(name)
            errors.add((tx.error or "no answer").removeprefix(f"{name}: "))
            rows.append({"name": name, "why": why, "current": None, "would_set": None, "error": tx.error})
            continue
        want = want_of(have)
        differs = want is not None and not math.isclose(have, want, rel_tol=1e-6, abs_tol=1e-6)
        if differs:
            diffs.append(f"{name} {have:g} -> {want:g}")
        rows.append({"name": name, "why": why, "current": have, "would_set": want if differs else None})
    data = {"params": rows, "read_only": True}
    if unread:
        return CheckItem("params", Status.FAIL, f"{len(unread)} of {len(rows)} not read ({'; '.join(sorted(errors))}): "
                         f"{', '.join(unread)}", data)
    text = f"{len(rows)} read (never written by the check)"
    text += f"; the companion would set {', '.join(diffs)}" if diffs else "; all as the companion sets them"
    return CheckItem("params", Status.PASS, text, data)


def hover_item(fit: GainFit, kind: AutopilotKind | None, txs: dict[str, ParamTransaction]) -> CheckItem:
    if kind is None:
        return CheckItem("hover", Status.SKIP, "not checked: unknown autopilot")
    name = profile_for(kind).hover_param
    tx = txs[name]
    data = {"param": name, "hover_thrust": tx.result, "hover_thrust_vehicle": fit.hover_thrust_vehicle,
            "mismatch": fit.hover_mismatch, "bias_m_s2": fit.hover_bias_m_s2, "offset_m": fit.hover_offset_m,
            "margin_up_m_s2": fit.margin_up_m_s2, "margin_down_m_s2": fit.margin_down_m_s2,
            "margin_up_cmd": fit.margin_up_cmd, "margin_down_cmd": fit.margin_down_cmd}
    if not tx.ok or tx.result is None:
        why = (tx.error or "no answer").removeprefix(f"{name}: ")
        return CheckItem("hover", Status.FAIL, f"{name} not read ({why}): the companion "
                         f"would fly on the fallback {fit.hover_thrust:.3f}", data)
    if not HOVER_MIN <= tx.result <= HOVER_MAX:
        return CheckItem("hover", Status.FAIL, f"{name} = {tx.result:g}: outside {HOVER_MIN}-{HOVER_MAX} (the "
                         f"companion would fly on the fallback {fit.hover_thrust:.3f})", data)
    text = (f"{name} {fit.hover_thrust:.3f} (vehicle 1/(T/W) {fit.hover_thrust_vehicle:.3f}, "
            f"{fit.hover_mismatch:+.0%}); thrust margin +{fit.margin_up_m_s2:.2f} / -{fit.margin_down_m_s2:.2f} "
            f"m/s^2 (command +{fit.margin_up_cmd:.2f} / -{fit.margin_down_cmd:.2f})")
    bad = [f for f in fit.failures if f.startswith("hover thrust")]
    if bad:
        return CheckItem("hover", Status.FAIL, text + ": " + "; ".join(bad), data)
    return CheckItem("hover", Status.PASS, text, data)


def gain_fit_item(fit: GainFit, gains: GainSet) -> CheckItem:
    data = fit.as_dict()
    text = (f"{gains.path.name}: u_max {fit.u_max_m_s2:.2f} of +{fit.margin_up_m_s2:.2f} m/s^2; |K E| "
            f"{fit.noise_command_m_s2:.2f} m/s^2 ({fit.noise_command_fraction:.0%} of the margin); at "
            f"{fit.control_rate_hz:g} Hz with {fit.delay_s * 1e3:.1f} ms delay: spectral radius "
            f"{fit.spectral_radius:.3f}, delay margin {fit.delay_margin_s * 1e3:.0f} ms")
    bad = [f for f in fit.failures if not f.startswith("hover thrust")]
    if bad:
        return CheckItem("gain-fit", Status.FAIL, text + ": " + "; ".join(bad), data)
    if fit.warnings:
        return CheckItem("gain-fit", Status.WARN, text + ": " + "; ".join(fit.warnings), data)
    return CheckItem("gain-fit", Status.PASS, text, data)


def deck_item(link: CompanionLink, col: Collector, listen_from: float, profile: LandingProfile,
              fit: GainFit) -> CheckItem:
    s = col.deck.since(listen_from)
    ship = link.cfg.ship_system_id
    if s.count < 2:
        return CheckItem("deck", Status.FAIL, f"{s.count} ODOMETRY from the ship (system {ship}) while listening "
                         "(expected the deck at the control rate)", {"samples": s.count})
    rate = s.rate_hz()
    jit_s, jit_rel = s.arrival_jitter()
    age_s = link.deck_age_s()
    wall_age_s = link.clock() - s.arrival_s[-1]
    hold_s = 1.0 / rate if rate > 0 else math.inf
    data = {"rate_hz": rate, "samples": s.count, "age_s": age_s, "wall_age_s": wall_age_s, "jitter_s": jit_s,
            "jitter_fraction": jit_rel, "hold_s": hold_s, "delay_margin_s": fit.delay_margin_s,
            "deck_timeout_s": profile.deck_timeout_s}
    text = (f"ODOMETRY from system {ship} at {rate:.1f} Hz ({s.count} samples), age {age_s * 1e3:.0f} ms, "
            f"arrival jitter {jit_s * 1e3:.1f} ms")
    if hold_s > fit.delay_margin_s:
        need = 1.0 / fit.delay_margin_s if fit.delay_margin_s > 0 else math.inf
        return CheckItem("deck", Status.FAIL, text + f": its {hold_s * 1e3:.0f} ms hold exceeds the loop's delay "
                         f"margin {fit.delay_margin_s * 1e3:.0f} ms (expected >= {need:.1f} Hz)", data)
    if not age_s <= profile.deck_timeout_s:
        return CheckItem("deck", Status.FAIL, text + f": older than deck_timeout_s {profile.deck_timeout_s:g} s", data)
    if jit_rel > JITTER_WARN:
        return CheckItem("deck", Status.WARN, text + f" ({jit_rel:.0%} of the period)", data)
    return CheckItem("deck", Status.PASS, text, data)


def _window(rate_hz: float) -> int:
    """About 0.3 s of samples, odd, at least 7."""
    return max(7, 2 * round(0.15 * rate_hz) + 1) if math.isfinite(rate_hz) else 7


def deck_noise_item(col: Collector, listen_from: float, gains: GainSet, tolerance: float) -> CheckItem:
    """The noise on the measured heave error: the deck's height and vertical speed and the
    vehicle's own (LOCAL_POSITION_NED z, vz), independent, so ``sigma^2 = sigma_deck^2 +
    sigma_vehicle^2``; ``3 sigma`` against the gain file's ``E`` per channel."""
    t, z, vz = col.deck_since(listen_from)
    window = _window(col.deck.since(listen_from).rate_hz())
    ez, ev = (float(e) for e in gains.noise_bound)
    if len(t) < window + 4:
        return CheckItem("deck-noise", Status.FAIL, f"{len(t)} deck samples: too few to measure the noise "
                         f"(expected >= {window + 4})", {"samples": len(t)})
    dz, dv = local_fit_noise(t, z, window), local_fit_noise(t, vz, window)
    tv, zv, vzv = col.vehicle_since(listen_from)
    wv = _window(col.position.since(listen_from).rate_hz())
    if len(tv) >= wv + 4:
        vz_sigma, vv_sigma = local_fit_noise(tv, zv, wv).sigma, local_fit_noise(tv, vzv, wv).sigma
    else:  # the rate-position item fails then; the deck's noise alone is judged here
        vz_sigma = vv_sigma = 0.0
    sz, sv = math.hypot(dz.sigma, vz_sigma), math.hypot(dv.sigma, vv_sigma)

    def ratio(sigma: float, bound: float) -> float:
        return 3.0 * sigma / bound if bound > 0 else (math.inf if sigma > 0 else 0.0)

    rz, rv = ratio(sz, ez), ratio(sv, ev)
    data = {"sigma_height_m": sz, "sigma_vertical_speed_m_s": sv, "deck_sigma_height_m": dz.sigma,
            "deck_sigma_vertical_speed_m_s": dv.sigma, "vehicle_sigma_height_m": vz_sigma,
            "vehicle_sigma_vertical_speed_m_s": vv_sigma, "deck_peak_height_m": dz.peak,
            "deck_peak_vertical_speed_m_s": dv.peak, "bound_height_m": ez, "bound_vertical_speed_m_s": ev,
            "ratio_height": rz, "ratio_vertical_speed": rv, "residuals": dz.count, "window_samples": window,
            "tolerance": tolerance}
    text = (f"height sigma {sz * 1e3:.0f} mm (deck {dz.sigma * 1e3:.0f}, vehicle {vz_sigma * 1e3:.0f}; 3 sigma = "
            f"{rz:.2f} x the bound {ez:g} m), vertical speed sigma {sv * 1e3:.0f} mm/s (deck {dv.sigma * 1e3:.0f}, "
            f"vehicle {vv_sigma * 1e3:.0f}; {rv:.2f} x {ev:g} m/s); {dz.count} residuals of a local quadratic "
            f"over {window} samples")
    if rz > tolerance or rv > tolerance:
        return CheckItem("deck-noise", Status.FAIL, text + f": above the gain file's bound (tolerance {tolerance:g})",
                         data)
    return CheckItem("deck-noise", Status.PASS, text, data)


def signing_item(link: CompanionLink, col: Collector, key_path: str | None,
                 before: dict[str, int] | None = None) -> CheckItem:
    monitor = link.ap.signing
    counts = link.ap.signing_counters()
    if before:
        counts = {k: v - before.get(k, 0) for k, v in counts.items()}
    frames, signed = col.autopilot_frames, col.autopilot_signed
    data: dict[str, Any] = {"key_given": key_path, "key_loaded": monitor is not None, "autopilot_frames": frames,
                            "autopilot_signed": signed, "counters": counts}
    given = f"key {key_path}" if key_path else "no key"
    if key_path and monitor is None:
        return CheckItem("signing", Status.FAIL, f"{given} given but not loaded on the autopilot link", data)
    if not frames and not any(counts.get(k, 0) for k in ("signed_ok", "bad_wrong_key", "unsigned_rejected")):
        return CheckItem("signing", Status.SKIP, f"{given}; no frame from the autopilot to judge by", data)
    if monitor is None:
        if signed:
            return CheckItem("signing", Status.FAIL, f"no key, but the autopilot signs its frames ({signed} of "
                             f"{frames}): it will reject the companion's unsigned commands and setpoints "
                             "(give --signing-key)", data)
        return CheckItem("signing", Status.PASS, f"off: no key, the autopilot's frames unsigned ({frames})", data)
    wrong = counts.get("bad_wrong_key", 0)
    rejected_unsigned = counts.get("unsigned_rejected", 0)
    good = counts.get("signed_ok", 0)
    if wrong:
        return CheckItem("signing", Status.FAIL, f"{given} loaded, but {wrong} autopilot frames are signed with "
                         f"another key ({good} good)", data)
    if rejected_unsigned or not good:
        return CheckItem("signing", Status.FAIL, f"{given} loaded, but the autopilot's frames are unsigned "
                         f"({rejected_unsigned} rejected): turn signing on on the autopilot with this key", data)
    return CheckItem("signing", Status.PASS, f"{given} loaded; the autopilot's frames signed with it "
                     f"({good} good signatures, {counts.get('bad_replay', 0)} replayed)", data)
