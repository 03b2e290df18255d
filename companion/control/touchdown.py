"""The touchdown moment: hold just above the pad, then commit a slow sink when the predicted
closing speed at contact is smallest (profile ``touchdown_rule: predicted``).

Reference (heights above the deck's heave surface, as eq. 33's ``H``). Eq. 33 runs until it
passes the top of the contact zone ``h_c`` (``pad_above_deck_m + final_sink_height_m``) at
``t_c`` with the rate ``r_c < 0``; then, with the constant acceleration ``a``
(``final_sink_accel_m_s2``)::

    decelerate   H = h_c + r_c s + a s^2 / 2             0 <= s = t - t_c <= t_1 = -r_c / a
    hold         H = h_w = h_c - r_c^2 / (2 a)            until the commit t_k
    sink         H = h_w - a s^2 / 2,   then  h_w - a t_2^2 / 2 - v_s (s - t_2)
                                                          s = t - t_k, t_2 = v_s / a

(C1, exact derivatives). ``v_s`` is ``touchdown_sink_rate_m_s``: as slow as the contact
detector allows (its push threshold is reached ``touchdown_force_m_s2 / |K_1|`` of sink below
the pad, the detector's own delay; the descent timeout counts from the commit).

Commit rule. The heave error obeys ``e_dot = (A + B K) e - (0, 1)' d_ddot`` whatever the
reference (eq. 12: ``u = K e + H_ddot`` cancels ``H``), so the relative speed of the feet at
contact is ``-(e_2 + H_dot) = v_s - e_2(t_contact)``, with ``t_contact = t_k + T_s``,
``T_s = t_2 / 2 + (h_w - pad_above_deck_m - gear) / v_s``. From the controller's last error
``e`` and the deck forecast (:class:`companion.control.predictor.DeckPredictor`; its second
differences are ``d_ddot``) one simulation of that linear system gives ``e_2`` over the
horizon, hence the worst predicted closing speed of a commit ``tau`` from now,
``c(tau) = v_s + max |e_2(t)|`` over ``t = now + tau + T_s +- touchdown_contact_spread_s``
(the contact time is uncertain by the height error over ``v_s``: a quiescent stretch of the
deck, where ``e_2`` stays small, wins over a lucky zero crossing), on the predictor's grid.
Commit now when ``c(0)`` is within ``touchdown_tolerance_m_s`` of the smallest ``c`` over the
next ``touchdown_window_s``, or when no forecast exists (no fit yet: the sink at once). The
wait is bounded: at ``touchdown_max_wait_s`` commit if ``c(0) <= touchdown_max_closing_m_s``,
else the window is
missed and the state machine waves off (the existing wave-off and retry).

With integral action (three gains, section 9 of docs/control.md) the forecast carries the
integrator too, ``zeta = i - mean(i)`` (:func:`error_propagator`): left out, its response over the
2-4 s sink made the predicted closing speed uncorrelated with the real one.

Speed correction (``speed_gain_1_s = k_v > 0``). After the commit the reference gains a term
``delta`` with ``delta_ddot = clip(-k_v (delta_dot + e_2), +-a)``. The heave error's dynamics do
not depend on the reference (eq. 12 cancels ``H``), so ``e`` and its certificate are unchanged,
while the relative speed ``H_dot + e_2 + delta_dot`` loses the part of ``e_2`` slower than ``k_v``
(the wind's gusts and the deck's acceleration the loop has not yet rejected); ``delta_dot`` is
kept >= ``-sink_rate_m_s`` (at most twice the slow sink). The commit forecast carries ``delta_dot`` as a state
(linear, without that bound). ``touch_sigma``: the touch trigger's threshold is at
least that many times the push's rms over the descent before the commit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from companion.control.predictor import DeckPredictor

Array = NDArray[np.float64]

RULES = ("sink", "predicted")
"""``touchdown_rule`` of the profile: ``sink`` = eq. 33 then the steady sink (the paper's case)."""


@dataclass(frozen=True)
class TouchdownParams:
    """The rule's numbers (the landing profile's ``touchdown_*`` and the vehicle's gear)."""

    sink_rate_m_s: float
    accel_m_s2: float
    contact_height_m: float
    """``H`` at which the feet meet the pad: ``pad_above_deck_m + landing_gear_height_m``."""
    max_wait_s: float
    window_s: float
    tolerance_m_s: float
    max_closing_m_s: float
    sample_s: float
    order: int
    history_s: float
    press_rate_m_s: float = 0.0
    """The sink rate ``press_after_s`` after the predicted contact (the profile's ``final_sink_rate_m_s``)."""
    press_after_s: float = math.inf
    press_margin_m: float = 0.0
    spread_s: float = 0.5
    """Half-width of the contact time's uncertainty the closing speed is taken worst over."""
    touch_force_m_s2: float = 0.0
    """Press as soon as the contact detector's low-passed push reaches this (the pad has been
    touched; 0: off). ``press_margin_m``: press once the estimated height above the deck surface
    is within this of ``contact_height_m``."""
    touch_sigma: float = 0.0
    speed_gain_1_s: float = 0.0
    """After the commit the reference also follows the tracking error's slow part, ``delta_ddot =
    clip(-k_v (delta_dot + e_2), +-accel_m_s2)``, so that the relative speed is ``H_dot + e_2 +
    delta_dot``: ``e_2`` high-passed at ``k_v`` (0: off; module notes)."""
    """The touch threshold is at least ``touch_sigma`` times the push's rms over the descent before
    the commit (``PUSH_NOISE_S``; the detector's noise in this sea: gusts; 0: off)."""

    @classmethod
    def from_profile(cls, p: Any, vehicle: Any) -> TouchdownParams:
        return cls(float(p.touchdown_sink_rate_m_s), float(p.final_sink_accel_m_s2),
                   float(p.pad_above_deck_m + vehicle.landing_gear_height_m), float(p.touchdown_max_wait_s),
                   float(p.touchdown_window_s), float(p.touchdown_tolerance_m_s), float(p.touchdown_max_closing_m_s),
                   float(p.deck_predictor[0]), int(p.deck_predictor[1]), float(p.deck_predictor[2]),
                   float(p.final_sink_rate_m_s), float(p.touchdown_press_after_s), float(p.touchdown_press_margin_m),
                   float(p.touchdown_contact_spread_s), float(getattr(p, "touchdown_touch_force_m_s2", 0.0)),
                   float(getattr(p, "touchdown_touch_sigma", 0.0)), float(getattr(p, "touchdown_speed_gain_1_s", 0.0)))


def hold_and_sink(s_c: Any, rc: Any, hc: Any, a: float, tk_rel: Any, vs: float, vf: float = 0.0,
                  contact_h: float = 0.0, press_after_s: float = math.inf,
                  press_at_s: Any = math.nan) -> tuple[Array, Array, Array]:
    """The reference after ``t_c`` (module notes), arrays: ``s_c = t - t_c`` (>= 0), ``tk_rel =
    t_k - t_c`` (NaN: not committed); ``press_after_s`` after the predicted contact (``T_s`` after
    the commit) the sink speeds up from ``vs`` to ``vf`` (the pad then holds the vehicle: the
    contact detector's push builds at ``vf``), or ``press_at_s`` after the commit if sooner (the
    rule saw the vehicle reach the pad). Returns ``(H, H_dot, H_ddot)``."""
    s_c = np.asarray(s_c, dtype=float)
    rc = np.minimum(np.asarray(rc, dtype=float), 0.0)
    t1 = -rc / a
    hw = hc - rc * rc / (2.0 * a)
    dec = s_c < t1
    h = np.where(dec, hc + rc * s_c + 0.5 * a * s_c * s_c, hw)
    hr = np.where(dec, rc + a * s_c, 0.0)
    ha = np.where(dec, a, 0.0)
    tk = np.asarray(tk_rel, dtype=float)
    with np.errstate(invalid="ignore"):
        s = s_c - tk
        sink = ~dec & (s > 0.0)  # NaN tk: False
    if not np.any(sink):
        return h, hr, ha
    s = np.where(sink, s, 0.0)
    t2 = vs / a
    tp = np.maximum(np.fmin(0.5 * t2 + np.maximum(hw - contact_h, 0.0) / vs + press_after_s,
                            np.asarray(press_at_s, dtype=float)), t2)
    t3 = max(vf - vs, 0.0) / a
    d_p = 0.5 * a * t2 * t2 + vs * (tp - t2)
    x = s - tp
    seg1, seg2, seg3 = s < t2, s < tp, x < t3
    drop = np.where(seg1, 0.5 * a * s * s, np.where(seg2, 0.5 * a * t2 * t2 + vs * (s - t2), np.where(
        seg3, d_p + vs * x + 0.5 * a * x * x, d_p + vs * t3 + 0.5 * a * t3 * t3 + max(vf, vs) * (x - t3))))
    rate = np.where(seg1, a * s, np.where(seg2, vs, np.where(seg3, vs + a * x, max(vf, vs))))
    acc = np.where(seg1, a, np.where(seg2, 0.0, np.where(seg3, a, 0.0)))
    return np.where(sink, hw - drop, h), np.where(sink, -rate, hr), np.where(sink, -acc, ha)


def hold_and_sink_one(s_c: float, rc: float, hc: float, a: float, tk_rel: float, vs: float, vf: float = 0.0,
                      contact_h: float = 0.0, press_after_s: float = math.inf,
                      press_at_s: float = math.nan) -> tuple[float, float, float]:
    """:func:`hold_and_sink` on floats (the same operations)."""
    rc = rc if (rc != rc or rc <= 0.0) else 0.0
    t1 = -rc / a
    hw = hc - rc * rc / (2.0 * a)
    if s_c < t1:
        return hc + rc * s_c + 0.5 * a * s_c * s_c, rc + a * s_c, a
    s = s_c - tk_rel
    if not s > 0.0:
        return hw, 0.0, 0.0
    t2 = vs / a
    m = hw - contact_h
    tp = 0.5 * t2 + (m if m >= 0.0 else 0.0) / vs + press_after_s
    tp = press_at_s if press_at_s < tp else tp  # np.fmin: a NaN press_at_s is ignored
    tp = tp if tp >= t2 else t2
    t3 = (vf - vs if vf - vs >= 0.0 else 0.0) / a
    d_p = 0.5 * a * t2 * t2 + vs * (tp - t2)
    x = s - tp
    v_end = vf if vf >= vs else vs
    if s < t2:
        return hw - 0.5 * a * s * s, -(a * s), -a
    if s < tp:
        return hw - (0.5 * a * t2 * t2 + vs * (s - t2)), -vs, -0.0
    if x < t3:
        return hw - (d_p + vs * x + 0.5 * a * x * x), -(vs + a * x), -a
    return hw - (d_p + vs * t3 + 0.5 * a * t3 * t3 + v_end * (x - t3)), -v_end, -0.0


def hold_height_m(rc: Any, hc: Any, a: float) -> Array:
    """``h_w = h_c - r_c^2 / (2 a)``."""
    rc = np.minimum(np.asarray(rc, dtype=float), 0.0)
    return np.asarray(hc - rc * rc / (2.0 * a))


def hold_start_s(rc: Any, a: float) -> Array:
    """``t_1 = -r_c / a``: the hold begins ``t_1`` after ``t_c``."""
    return np.asarray(-np.minimum(np.asarray(rc, dtype=float), 0.0) / a)


def error_propagator(k: Any, step_s: float, speed_gain_1_s: float = 0.0) -> tuple[Array, Array]:
    """``(Phi, Gamma)``: the exact discretisation over ``step_s`` of ``e_dot = (A + B K) e +
    (0, -1)' d_ddot`` (deck acceleration held over the step). With three gains ``(K_1, K_2, K_3)``,
    ``K_3 != 0`` (integral action, section 9) the state is ``(e_1, e_2, zeta)``, ``zeta`` the
    integrator's share ``i = K_3 z`` less the offset it holds: ``e2_dot = K_1 e_1 + K_2 e_2 + zeta
    - d_ddot``, ``zeta_dot = K_3 e_1``; then ``Phi`` is 3 x 3. With ``speed_gain_1_s = k_v > 0`` the
    reference's correction rate ``delta_dot`` is the last state, ``delta_ddot = -k_v (delta_dot + e_2)``."""
    g = [float(x) for x in np.ravel(k)]
    k1, k2 = g[0], g[1]
    k3 = g[2] if len(g) > 2 else 0.0
    n = 3 if k3 != 0.0 else 2
    n += 1 if speed_gain_1_s > 0.0 else 0
    m = np.zeros((n + 1, n + 1))
    m[0, 1] = 1.0
    m[1, 0], m[1, 1] = k1, k2
    m[1, n] = -1.0
    if k3 != 0.0:
        m[1, 2] = 1.0
        m[2, 0] = k3
    if speed_gain_1_s > 0.0:
        m[n - 1, 1] = m[n - 1, n - 1] = -float(speed_gain_1_s)
    e = expm(m * step_s)
    return e[:n, :n], e[:n, n]


def law_gains(controller: Any) -> Array:
    """The heave gains the rule's forecast uses: ``(K_1, K_2)``, and ``K_3`` when the law has
    integral action (its ``integral.k_integral``)."""
    k = np.asarray(controller.k, dtype=float).reshape(-1)[:2]
    integ = getattr(controller, "integral", None)
    k3 = float(getattr(integ, "k_integral", 0.0)) if integ is not None else 0.0
    return np.append(k, k3) if k3 != 0.0 else k.copy()


INTEGRAL_MEAN_S = 10.0
"""Time constant of the integrator's running mean, the offset ``zeta`` is measured from."""

PUSH_NOISE_S = 5.0
"""Time constant of the push's running mean square (the touch threshold's noise level)."""


class TouchdownRule:
    """The commit rule and its deck predictor for B landings (module notes); no I/O."""

    def __init__(self, params: TouchdownParams, batch: int = 1) -> None:
        self.p = params
        self.b = int(batch)
        self.predictor = DeckPredictor(self.b, params.sample_s, params.history_s, params.order)
        self._prop: tuple[tuple[float, ...], Array, Array] | None = None
        self._last_bin = np.full(self.b, -1, dtype=np.int64)

    def sink_time_s(self, hold_h_m: Any) -> Array:
        """``T_s``: from the commit to contact at the sink rate."""
        p = self.p
        t2 = p.sink_rate_m_s / p.accel_m_s2
        return np.asarray(0.5 * t2 + np.maximum(np.asarray(hold_h_m) - p.contact_height_m, 0.0) / p.sink_rate_m_s)

    def closing_forecast(self, k: Any, e0: Array, forecast: Array, sink_s: Array) -> Array:
        """(B, J): the worst predicted closing speed ``c(tau_j) = v_s + max |e_2|`` of a commit
        ``tau_j = j D`` from now (``D`` the predictor's sample time; the max over the contact
        time's spread ``t_contact +- spread_s``), NaN where the forecast is missing. ``forecast`` is
        :meth:`DeckPredictor.forecast`'s (two samples, then the future)."""
        d = self.p.sample_s
        key = tuple(float(x) for x in np.ravel(k))
        kv = self.p.speed_gain_1_s
        if self._prop is None or self._prop[0] != key:
            phi, gam = error_propagator(key, d, kv)
            self._prop = (key, phi, gam)
        phi, gam = self._prop[1], self._prop[2]
        acc = (forecast[:, 2:] - 2.0 * forecast[:, 1:-1] + forecast[:, :-2]) / (d * d)  # at bins 1 .. n
        n = acc.shape[1]
        ns = phi.shape[0]
        e = np.zeros((self.b, ns))
        e0 = np.asarray(e0, dtype=float).reshape(self.b, -1)
        e[:, :min(ns, e0.shape[1])] = e0[:, :ns]
        e2 = np.empty((self.b, n))
        for j in range(n):
            e = e @ phi.T + acc[:, j, None] * gam
            e2[:, j] = e[:, 1] + e[:, -1] if kv > 0.0 else e[:, 1]  # the relative speed less H_dot
        lag = np.rint(np.asarray(sink_s) / d).astype(np.int64).reshape(-1)
        lag = np.broadcast_to(lag, (self.b,))
        j_max = int(math.floor(self.p.window_s / d))
        w = int(round(self.p.spread_s / d))
        out = np.full((self.b, j_max + 1), np.nan)
        rows = np.arange(self.b)
        for j in range(j_max + 1):
            worst = np.zeros(self.b)
            okj = np.ones(self.b, dtype=bool)
            for i in range(-w, w + 1):
                idx = lag + j - 1 + i  # e2[:, i] is e_2 at now + (i + 1) D
                okj &= idx < n
                worst = np.maximum(worst, np.abs(e2[rows, np.clip(idx, 0, n - 1)]))
            out[:, j] = np.where(okj, self.p.sink_rate_m_s + worst, np.nan)
        return out

    def decide(self, t_s: float, waiting: Array, wait_s: Array, k: Any, e0: Array,
               hold_h_m: Array) -> tuple[Array, Array]:
        """``(commit, missed)`` (B,) for the members ``waiting`` in the hold, evaluated when a new
        deck sample has arrived (else nothing changes)."""
        waiting = np.asarray(waiting, dtype=bool).reshape(self.b)
        commit = np.zeros(self.b, dtype=bool)
        missed = np.zeros(self.b, dtype=bool)
        if not waiting.any():
            return commit, missed
        pr = self.predictor
        fresh = waiting & (pr.bin != self._last_bin)
        if not fresh.any():
            return commit, missed
        self._last_bin = np.where(fresh, pr.bin, self._last_bin)
        pr.fit(t_s, fresh)
        sink = self.sink_time_s(hold_h_m)
        steps = int(math.ceil((float(np.max(sink)) + self.p.window_s) / self.p.sample_s)) + 2
        c = self.closing_forecast(k, e0, pr.forecast(steps), sink)
        c0 = c[:, 0]
        with np.errstate(invalid="ignore"):
            best = np.min(np.where(np.isfinite(c), c, np.inf), axis=1)
        no_forecast = ~np.isfinite(c0)
        with np.errstate(invalid="ignore"):
            good = c0 <= best + self.p.tolerance_m_s
            late = np.asarray(wait_s, dtype=float).reshape(self.b) >= self.p.max_wait_s
            commit = fresh & (no_forecast | good | (late & (c0 <= self.p.max_closing_m_s)))
            missed = fresh & ~commit & late
        return commit, missed


class TouchdownProcedure:
    """What :class:`companion.procedure.LandingProcedure` keeps for the rule, B members: the
    commit time (relative to ``t_c``; NaN: not yet), the time waited in the hold, the missed
    window, and the rule with its predictor. Hooks: :meth:`feed` (every fresh deck sample),
    :meth:`reference` / :meth:`reference_one` (the hold and the sink after ``t_c``),
    :meth:`step` (after each command), :meth:`restart` (phase entry), :meth:`inputs`."""

    def __init__(self, params: TouchdownParams, batch: int = 1) -> None:
        self.p = params
        self.b = int(batch)
        self.rule = TouchdownRule(params, self.b)
        self.commit_rel = np.full(self.b, np.nan)
        self.wait_s = np.zeros(self.b)
        self.missed = np.zeros(self.b, dtype=bool)
        self.press_rel = np.full(self.b, np.nan)
        """When the sink speeds up, after the commit (NaN: at the bound of ``press_after_s``)."""
        self.k: Array = np.zeros(2)
        self.integral_mean = np.full(self.b, np.nan)
        """The integrator's running mean (``INTEGRAL_MEAN_S``; the offset it holds), NaN: none yet."""
        self.push_ms = np.full(self.b, np.nan)
        """The push's running mean square before the commit (``PUSH_NOISE_S``), NaN: none yet."""
        self.delta = np.zeros((self.b, 3))
        """The reference's correction after the commit (``speed_gain_1_s``): its height, rate, acceleration."""

    def restart(self, i: int, k: Any = None) -> None:
        """Member ``i`` starts (or leaves) an attempt: nothing committed, no wait; ``k``: the
        heave gains of the forecast (the controller's ``K``)."""
        self.commit_rel[i] = np.nan
        self.press_rel[i] = np.nan
        self.wait_s[i] = 0.0
        self.missed[i] = False
        self.delta[i] = 0.0
        if k is not None:
            self.k = np.asarray(k, dtype=float).reshape(-1)[:3].copy()

    def feed(self, t_s: float, pad_z_ned_m: Any, ok: Any) -> None:
        """The received pad (its NED z, so the height is ``-z``) where fresh."""
        z = np.asarray(pad_z_ned_m, dtype=float).reshape(self.b)
        self.rule.predictor.add(t_s, -z, ok)

    def reference(self, t_rel: Array, track: Any, h: Array, hr: Array, ha: Array, desc: Any) -> tuple[Array, ...]:
        """After ``t_c`` of the descent ``desc`` (:class:`companion.control.reference.LandingDescent`),
        the hold and the sink in place of the steady sink (arrays (B,), ``t_rel`` since TRACK)."""
        tc = np.broadcast_to(np.asarray(desc.sink_start_s, dtype=float), (self.b,))
        after = track & (t_rel > tc)
        if not after.any():
            return h, hr, ha
        s = np.where(after, t_rel - tc, 0.0)
        p = self.p
        q = hold_and_sink(s, desc._rc, desc._hc, p.accel_m_s2, self.commit_rel, p.sink_rate_m_s, p.press_rate_m_s,
                          p.contact_height_m, p.press_after_s, self.press_rel)
        if p.speed_gain_1_s > 0.0:  # zero until the commit
            q = (q[0] + self.delta[:, 0], q[1] + self.delta[:, 1], q[2] + self.delta[:, 2])
        return np.where(after, q[0], h), np.where(after, q[1], hr), np.where(after, q[2], ha)

    def reference_one(self, t_rel: float, h: float, hr: float, ha: float, desc: Any) -> tuple[float, float, float]:
        """:meth:`reference` at B = 1 on floats."""
        tc = float(np.ravel(desc.sink_start_s)[0])
        if not t_rel > tc:
            return h, hr, ha
        p = self.p
        q = hold_and_sink_one(t_rel - tc, float(np.ravel(desc._rc)[0]), float(np.ravel(desc._hc)[0]),
                              p.accel_m_s2, float(self.commit_rel[0]), p.sink_rate_m_s, p.press_rate_m_s,
                              p.contact_height_m, p.press_after_s, float(self.press_rel[0]))
        if p.speed_gain_1_s > 0.0:
            d = self.delta[0]
            return q[0] + float(d[0]), q[1] + float(d[1]), q[2] + float(d[2])
        return q

    def step(self, t_s: float, dt_s: float, descending: Any, t_rel: Array, desc: Any, e1: Any, e2: Any,
             push_m_s2: Any = None, integral_m_s2: Any = 0.0) -> None:
        """After a command: the members descending and in the hold wait (``dt_s`` more), and the
        rule decides whether they commit now (``e1``, ``e2``: the controller's error); a member in
        the slow sink presses when its estimated height reaches the pad (``press_margin_m``) or when
        ``push_m_s2`` (the contact detector's low-passed push, NaN: none yet) reaches
        ``touch_force_m_s2`` (the pad touched: a slow touch alone lets the gear's spring lift a
        vehicle near hover thrust off again). ``integral_m_s2``: the law's integrator share ``i``
        (with three gains in ``k`` the forecast starts from ``zeta = i -`` its running mean)."""
        if len(self.k) > 2:
            i_now = np.broadcast_to(np.asarray(integral_m_s2, dtype=float), (self.b,))
            a = min(1.0, dt_s / INTEGRAL_MEAN_S)
            self.integral_mean = np.where(np.isnan(self.integral_mean), i_now,
                                          self.integral_mean + a * (i_now - self.integral_mean))
        if not descending.any() or desc is None:
            return
        p = self.p
        if p.touch_sigma > 0.0 and push_m_s2 is not None:  # the push's noise while not yet committed
            q = np.asarray(push_m_s2, dtype=float).reshape(self.b)
            upd = descending & np.isnan(self.commit_rel) & np.isfinite(q)
            a = min(1.0, dt_s / PUSH_NOISE_S)
            self.push_ms = np.where(upd, np.where(np.isnan(self.push_ms), q * q,
                                                  self.push_ms + a * (q * q - self.push_ms)), self.push_ms)
        tc = np.broadcast_to(np.asarray(desc.sink_start_s, dtype=float), (self.b,))
        t1 = np.broadcast_to(hold_start_s(desc._rc, self.p.accel_m_s2), (self.b,))
        with np.errstate(invalid="ignore"):
            waiting = descending & (t_rel - tc >= t1) & np.isnan(self.commit_rel) & ~self.missed
            sinking = descending & ~np.isnan(self.commit_rel) & np.isnan(self.press_rel)
        if sinking.any():  # the estimated height above the deck surface at the pad: press
            s_c = np.where(sinking, t_rel - tc, 0.0)
            h_ref = hold_and_sink(s_c, desc._rc, desc._hc, p.accel_m_s2, self.commit_rel, p.sink_rate_m_s,
                                  p.press_rate_m_s, p.contact_height_m, p.press_after_s, self.press_rel)[0]
            if p.speed_gain_1_s > 0.0:
                h_ref = h_ref + self.delta[:, 0]
            with np.errstate(invalid="ignore"):
                at_pad = sinking & (np.asarray(e1, dtype=float) + h_ref <= p.contact_height_m + p.press_margin_m)
                if p.touch_force_m_s2 > 0.0 and push_m_s2 is not None:
                    thr = np.fmax(p.touch_force_m_s2, p.touch_sigma * np.sqrt(self.push_ms))  # NaN rms: the force
                    at_pad |= sinking & (np.asarray(push_m_s2, dtype=float).reshape(self.b) >= thr)
            self.press_rel = np.where(at_pad, s_c - self.commit_rel, self.press_rel)
        if p.speed_gain_1_s > 0.0:
            self._correct(descending & ~np.isnan(self.commit_rel), dt_s, e2)
        if not waiting.any():
            return
        self.wait_s = np.where(waiting, self.wait_s + dt_s, self.wait_s)
        cols = [np.broadcast_to(np.asarray(e1, dtype=float), (self.b,)),
                np.broadcast_to(np.asarray(e2, dtype=float), (self.b,))]
        if len(self.k) > 2:
            cols.append(np.broadcast_to(np.asarray(integral_m_s2, dtype=float), (self.b,)) - self.integral_mean)
        if p.speed_gain_1_s > 0.0:
            cols.append(self.delta[:, 1])
        e0 = np.stack(cols, axis=1)
        hw = np.broadcast_to(hold_height_m(desc._rc, desc._hc, self.p.accel_m_s2), (self.b,))
        commit, missed = self.rule.decide(t_s, waiting, self.wait_s, self.k, np.nan_to_num(e0), hw)
        self.commit_rel = np.where(commit, t_rel - tc, self.commit_rel)
        self.missed |= missed

    def _correct(self, on: Array, dt_s: float, e2: Any) -> None:
        """The correction's step over ``dt_s`` where ``on`` (committed, descending): its acceleration
        ``clip(-k_v (delta_dot + e_2), +-a)``, held over the step (exact derivatives), with
        ``delta_dot >= -sink_rate_m_s``: at most twice the slow sink (a vehicle held up by the pad
        unseen, as with PX4's height bias, would otherwise drive the reference down ever faster)."""
        if not on.any() or dt_s <= 0.0:
            return
        a = self.p.accel_m_s2
        d = self.delta
        e2 = np.nan_to_num(np.broadcast_to(np.asarray(e2, dtype=float), (self.b,)))
        acc = np.maximum(np.clip(-self.p.speed_gain_1_s * (d[:, 1] + e2), -a, a), (-self.p.sink_rate_m_s - d[:, 1]) / dt_s)
        new = np.stack([d[:, 0] + d[:, 1] * dt_s + 0.5 * acc * dt_s * dt_s, d[:, 1] + acc * dt_s, acc], axis=1)
        self.delta = np.where(on[:, None], new, d)

    def inputs(self, i: int) -> dict[str, Any]:
        """The rule's fields of :class:`companion.statemachine.Inputs`."""
        return {"touchdown_wait_s": float(self.wait_s[i]), "touchdown_missed": bool(self.missed[i])}


__all__ = ["RULES", "TouchdownParams", "TouchdownProcedure", "TouchdownRule", "error_propagator", "hold_and_sink", "hold_and_sink_one", "law_gains",
           "hold_height_m", "hold_start_s"]
