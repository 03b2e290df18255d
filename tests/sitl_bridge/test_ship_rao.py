"""The ships' RAO tables against hydrostatics and closed forms; the encounter frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.constants import GRAVITY_M_S2, KNOT_M_S
from companion.errors import ConfigError
from sitl_bridge.ship import SHIP_PRESETS, ShipTrack, ship_preset
from sitl_bridge.ship_motion import ShipWaves
from sitl_bridge.ship_rao import encounter_frequency_rad_s, load_rao_table, rao_table_path

RHO = 1025.0
TABLES = [p.rao_table for p in SHIP_PRESETS.values() if p.rao_table is not None]


def _table(name: str):
    return load_rao_table(rao_table_path(name))


def _hull(t):
    h = t.meta["hull"]
    box = h["shape"] == "box"
    return h["length_m"], h["beam_m"], h["draft_m"], (1.0 if box else 4.0 / 9.0), (1.0 if box else 2.0 / 3.0)


@pytest.mark.parametrize("name", TABLES)
def test_hydrostatics_match_the_hull_closed_forms(name: str) -> None:
    # box: V = L B T, A_wp = L B; Wigley: V = 4/9 L B T, A_wp = 2/3 L B (the panels: within 2.5 %)
    t = _table(name)
    length, beam, draft, cb, cw = _hull(t)
    assert t.mass_kg == pytest.approx(RHO * cb * length * beam * draft, rel=0.025)
    assert t.c33_n_m == pytest.approx(RHO * GRAVITY_M_S2 * cw * length * beam, rel=0.005)


@pytest.mark.parametrize("name", TABLES)
def test_long_waves_the_ship_contours_the_surface(name: str) -> None:
    # w -> 0: heave RAO -> 1 in phase; pitch -> the wave slope k |cos beta|, roll -> k |sin beta|
    t = _table(name)
    w0 = float(t.omega_rad_s[0])
    k = w0 * w0 / GRAVITY_M_S2
    for j, beta in enumerate(t.beta_rad):
        h = t.rao[:, j, 0]
        assert abs(h[2]) == pytest.approx(1.0, abs=0.002)
        assert abs(np.angle(h[2])) < 0.01
        assert abs(h[4]) == pytest.approx(k * abs(math.cos(beta)), abs=0.05 * k)
        assert abs(h[3]) == pytest.approx(k * abs(math.sin(beta)), abs=0.05 * k)


def test_long_wave_pitch_has_the_slope_sign() -> None:
    # head seas, eta = a sin(theta) at the centre: the slope d eta/dx (x forward) is a k cos(theta),
    # and bow-up pitch follows it: the pitch RAO is +i k in this module's convention
    t = _table("barge")
    j = int(np.argmin(np.abs(t.beta_rad - math.pi)))
    k = t.omega_rad_s[0] ** 2 / GRAVITY_M_S2
    assert t.rao[4, j, 0] == pytest.approx(1j * k, abs=0.01 * k)


@pytest.mark.parametrize("name", TABLES)
def test_heave_at_resonance_is_excitation_over_damping(name: str) -> None:
    # at w_n = sqrt(C33 / (m + A33)) inertia and stiffness cancel: |X3| = |F3| / (w_n B33)
    t = _table(name)
    wn = t.natural_heave_rad_s()
    a33 = float(np.interp(wn, t.omega_rad_s, t.added_mass_heave_kg))
    assert wn == pytest.approx(math.sqrt(t.c33_n_m / (t.mass_kg + a33)), rel=1e-9)
    _, _, draft, _, _ = _hull(t)
    if t.meta["hull"]["shape"] == "box":  # added mass lowers it below the bare sqrt(g / T)
        assert wn < math.sqrt(GRAVITY_M_S2 / draft)
    j = int(np.argmin(np.abs(t.beta_rad - math.pi)))
    f3 = float(np.interp(wn, t.omega_rad_s, np.abs(t.excitation_heave_n_m[j])))
    b33 = float(np.interp(wn, t.omega_rad_s, t.damping_heave_n_s_m))
    x3 = float(np.interp(wn, t.omega_rad_s, np.abs(t.rao[2, j])))
    assert x3 == pytest.approx(f3 / (wn * b33), rel=0.03)


def test_interpolation_conjugates_negative_encounter_and_ends_at_the_top() -> None:
    t = _table("frigate")
    w = np.array([0.5, -0.5, t.omega_rad_s[-1] + 0.1])
    h = t.interpolate(w, math.radians(30.0))
    assert np.allclose(h[:, 1], np.conj(h[:, 0]))
    assert np.all(h[:, 2] == 0)
    # periodic in beta: 360 deg is 0 deg
    assert np.allclose(t.interpolate(w[:1], 2 * math.pi - 1e-12), t.interpolate(w[:1], 0.0))


def test_encounter_frequency_formula_and_the_phase_rate_along_the_track() -> None:
    w = np.array([0.3, 0.8, 1.5])
    u = 10 * KNOT_M_S
    for beta_deg in (0.0, 45.0, 90.0, 180.0):
        beta = math.radians(beta_deg)
        expect = w - w**2 * u * math.cos(beta) / GRAVITY_M_S2
        assert np.allclose(encounter_frequency_rad_s(w, u, beta), expect)
        # the world's phase theta = w t - k u.p(t): its rate on a straight course is w_e
        course = 0.7
        wave_to = course + beta
        track = ShipTrack.make(10.0, math.degrees(course), 0.0, (0.0, 0.0), ship_preset("frigate"))
        waves = ShipWaves(w, np.ones(3), np.zeros(3), _table("frigate"), track, wave_to, 1)
        assert waves.beta_rad(course) == pytest.approx(beta % (2 * math.pi))
        assert np.allclose(waves.encounter_rad_s(5.0), expect)
    # head seas: higher; following: lower
    assert encounter_frequency_rad_s(1.0, u, math.pi) > 1.0 > encounter_frequency_rad_s(1.0, u, 0.0)


def test_a_missing_table_is_one_line() -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_rao_table("/nonexistent/rao_x.npz")


@pytest.mark.parametrize("turn_deg_s", [0.0, 2.0])
def test_the_motions_equal_the_direct_sum_over_the_waves(turn_deg_s: float) -> None:
    # oracle: sum_j a_j [Re H sin(theta_j) + Im H cos(theta_j)] with theta_j = w t - k u.p(t) + eps,
    # and its derivatives with theta' = w_e, theta'' = -k u.p'' (the angle-addition form is exact)
    tab = _table("patrol")
    rng = np.random.default_rng(1)
    n, b = 50, 3
    w = np.linspace(0.3, 3.5, n)
    a, e = rng.uniform(0.05, 0.3, (b, n)), rng.uniform(0, 2 * math.pi, (b, n))
    tr = ShipTrack.make(12.0, 20.0, turn_deg_s, (0.0, 0.0), ship_preset("patrol"))
    waves = ShipWaves(w, a, e, tab, tr, 1.0, b)
    t = np.array([0.0, 3.3, 17.0])
    v, d, dd = waves.evaluate(t)
    pos, vel, acc, psi = tr.mean(t)
    u = np.array([math.cos(1.0), math.sin(1.0)])
    k = w**2 / GRAVITY_M_S2
    for i in range(t.size):
        th = w * t[i] - k * (pos[i] @ u) + e
        we, wdd = w - k * (vel[i] @ u), -k * (acc[i] @ u)
        h = tab.interpolate(we, waves.beta_rad(psi[i]))
        hr, hi = h.real[:, None, :], h.imag[:, None, :]
        s_, c_ = np.sin(th), np.cos(th)
        x = (a * (hr * s_ + hi * c_)).sum(-1)
        xd = (a * (hr * c_ - hi * s_) * we).sum(-1)
        xdd = (a * (-(hr * s_ + hi * c_) * we**2 + (hr * c_ - hi * s_) * wdd)).sum(-1)
        assert np.allclose(v[i].reshape(7, b)[:6], x, atol=1e-12)
        assert np.allclose(d[i].reshape(7, b)[:6], xd, atol=1e-12)
        assert np.allclose(dd[i].reshape(7, b)[:6], xdd, atol=1e-12)
        assert np.allclose(v[i].reshape(7, b)[6], (a * s_).sum(-1), atol=1e-12)


@pytest.mark.parametrize("preset", ["frigate", "patrol", "workboat"])
def test_the_one_ship_straight_course_form_equals_the_general_form(preset: str) -> None:
    # the B = 1 straight-course fast path (constant weights of sin / cos phi) against the
    # general per-time form it regroups, over a long run (phases at t = 2000 s)
    rng = np.random.default_rng(4)
    n = 200
    w = np.linspace(0.3, 3.0, n)
    a, e = rng.uniform(0.01, 0.2, n), rng.uniform(0, 2 * math.pi, n)
    tr = ShipTrack.make(10.0, 35.0, 0.0, (3.0, -2.0), ship_preset(preset))
    waves = ShipWaves(w, a, e, _table(preset), tr, 2.5, 1)
    t = np.array([0.0, 0.05, 3.3, 17.0, 2000.0])
    fast = waves.evaluate(t)
    ref = waves._evaluate_general(t)
    for f, r in zip(fast, ref, strict=True):
        assert f.shape == r.shape == (t.size, 7)
        assert np.allclose(f, r, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(r).max())))
    assert not np.array_equal(fast[1], np.zeros_like(fast[1]))  # the rates are not trivially 0
