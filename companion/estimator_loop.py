"""The heave loop with the relative-state estimator inside, as one discrete-time linear system.

numpy only (the loader's re-check, :mod:`companion.gainfile`; the design side,
``gains/estimator_loop.py``, solves its SDP on the same matrices).

With ``relative_estimator: true`` the law flies on the steady-state Kalman estimates of
:mod:`companion.control.estimator` instead of the raw data, so the certificate of the paper
(continuous time, the noise added to ``e``) no longer describes what is flown. This module writes
the flown loop in the control period's zero-order hold, one tick of the daemon's order (the filter
corrects with the tick's sample, the law computes ``u``, the command holds over the period and is
the filter's input of the next prediction), in error coordinates, so that it is time-invariant::

    x = (e_1, e_2, [z], eps_p, eps_v, b, eps_a, eps_d, eps_r, j)

``e`` the true heave error (H constant: the reference terms cancel, docs/control.md section 1),
``z`` the integrator of a schema-2 law (``u = K e_hat + K_3 z``, ``z += T e_hat_1``; shifted by
``z*`` as in the continuous certificate), ``eps_p = p_hat - h``, ``eps_v = v_hat - v``, ``b`` the
velocity-bias estimate, ``eps_a`` the disturbance estimate (less the constant offset), the deck
filter's errors ``eps_d = d_hat - d``, ``eps_r = r_hat - r`` and its acceleration estimate ``j``.
The law sees ``e_hat = (e_1 + eps_p - eps_d, e_2 + eps_v - eps_r)``. The four bounded inputs,
each a scalar with ``|w_m| <= 1`` (a box, at least the paper's ``|w_n|_2 <= 1``):

    w = (deck heave acceleration / Delta_1, vehicle acceleration / Delta_2,
         deck height noise / E_1, deck rate noise / E_2)

so that ``x' = F x + G w`` (:func:`closed_loop`). The vehicle's reported position and velocity
are taken exact (the paper's noise is on the relative data, the deck's); the deck filter's restart
gate (``estimator_reset_m``) is assumed not to fire (a restart is a new initial state).

The certificate (``gains/estimator_loop.py``) is an ellipsoid ``{x' P^-1 x <= 1}`` invariant under
every admissible input: by the S-procedure, with ``lam + sum(tau) <= 1``,

    [[lam P, 0, P F'], [0, diag(tau), G'], [F P, G, P]] >= 0                       (:func:`invariance_lmi`)

(``x' P^-1 x <= 1`` and ``w_m^2 <= 1`` give ``x+' P^-1 x+ <= 1``). Its projection on ``e``
(``P[:2, :2]``) is the certified set of the true heave error with the estimator in the loop; the
projection on ``e_hat`` (:func:`estimate_projection`) the one of what the monitor sees.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.control.estimator import EstimatorParams, channel_model, deck_model, steady_gain

Array = NDArray[np.float64]

N_INPUTS = 4


@dataclass(frozen=True)
class LoopMatrices:
    """``x' = F x + G w`` (module notes); ``n_e`` = 2 (+1 with the integrator)."""

    f: Array
    g: Array
    integral: bool

    @property
    def n(self) -> int:
        return int(self.f.shape[0])

    @property
    def estimate_map(self) -> Array:
        """``M`` with ``e_hat = M x`` (2, n)."""
        return _estimate_map(self.n, self.integral)


def _estimate_map(n: int, integral: bool) -> Array:
    m = np.zeros((2, n))
    o = 3 if integral else 2
    m[0, 0] = m[1, 1] = 1.0
    if n > o:  # with the estimator
        m[0, o] = 1.0  # eps_p
        m[1, o + 1] = 1.0  # eps_v
        m[0, o + 4] = -1.0  # eps_d
        m[1, o + 5] = -1.0  # eps_r
    return m


def closed_loop(k: ArrayLike, k_integral: float, bounds: Sequence[float], dt_s: float,
                params: EstimatorParams | None) -> LoopMatrices:
    """``(F, G)`` of the flown heave loop (module notes) for the gains ``K = (K_1, K_2)``, ``K_3``
    (0: the paper's law), the input bounds ``(Delta_1, Delta_2, E_1, E_2)``, the control period
    and the estimator's models (``None``: the raw data, ``u = K (e - n)`` with the deck's sample ``d + n``)."""
    k1, k2 = (float(v) for v in np.asarray(k, dtype=float).ravel()[:2])
    k3 = float(k_integral)
    d1, d2, n1, n2 = (float(v) for v in bounds)
    t = float(dt_s)
    integ = k3 != 0.0
    o = 3 if integ else 2
    n = o + (7 if params is not None else 0)
    m = _estimate_map(n, integ)
    # the command u = K_row x + K_n w (the tick's noise is in the tick's sample)
    k_row = np.array([k1, k2]) @ m
    if integ:
        k_row[2] += k3
    # --- one tick: the law on the state after the correction at i, then the period to i + 1
    # the truth (e) and the integrator, driven by u and the accelerations
    f = np.zeros((n, n))
    g = np.zeros((n, N_INPUTS))
    h2 = 0.5 * t * t
    f[0, 0], f[0, 1], f[1, 1] = 1.0, t, 1.0
    f[0, :] += h2 * k_row
    f[1, :] += t * k_row
    g[0, 0], g[1, 0] = -h2 * d1, -t * d1  # e = h - d: the deck's acceleration enters with -
    g[0, 1], g[1, 1] = h2 * d2, t * d2
    if integ:
        f[2, :] += t * m[0]
        f[2, 2] += 1.0
    if params is None:  # raw data: the deck's sample is d + n, so u = K (e - n), the noise in the same sample
        kn = -np.array([k1 * n1, k2 * n2])
        g[0, 2:] += h2 * kn
        g[1, 2:] += t * kn
        if integ:
            g[2, 2] -= t * n1
        return LoopMatrices(f, g, integ)
    # vehicle filter: predict with u, correct with the exact (p, v); in errors
    av, cv, qv, rv = channel_model(params.vertical, t)
    lv, _ = steady_gain(av, cv, qv, rv)
    iv = np.eye(4) - lv @ cv
    s = slice(o, o + 4)
    f[s, s] = iv @ av  # u cancels (the filter knows it); the true acceleration input does not
    g[s, 1] = iv @ (-np.array([h2, t, 0.0, 0.0]) * d2)
    # deck filter: predict, correct with (d + n_1, r + n_2)
    ad, cd, qd, rd = deck_model(params.deck_sigma, params.deck_jerk_psd_m2_s5, t)
    ld, _ = steady_gain(ad, cd, qd, rd)
    idm = np.eye(3) - ld @ cd
    sd = slice(o + 4, o + 7)
    f[sd, sd] = idm @ ad
    g[sd, 0] = idm @ (-np.array([h2, t, 0.0]) * d1)
    g[sd, 2] = ld[:, 0] * n1
    g[sd, 3] = ld[:, 1] * n2
    # the law at i + 1 sees the corrected estimates: e_hat' = M x' (through F, G above, as the
    # filter errors are states); nothing else: the noise acts through the deck filter's state
    return LoopMatrices(f, g, integ)


def invariance_lmi(loop: LoopMatrices, p: ArrayLike, lam: float, taus: Sequence[float]) -> Array:
    """The S-procedure matrix that must be ``>= 0`` (module notes), symmetric."""
    pm = np.asarray(p, dtype=float)
    n, mi = loop.n, N_INPUTS
    fp = loop.f @ pm
    out = np.zeros((2 * n + mi, 2 * n + mi))
    out[:n, :n] = lam * pm
    out[n:n + mi, n:n + mi] = np.diag(np.asarray(taus, dtype=float))
    out[n + mi:, :n] = fp
    out[:n, n + mi:] = fp.T
    out[n + mi:, n:n + mi] = loop.g
    out[n:n + mi, n + mi:] = loop.g.T
    out[n + mi:, n + mi:] = pm
    sym: Array = 0.5 * (out + out.T)
    return sym


@dataclass(frozen=True)
class LoopCheck:
    ok: bool
    min_eig: float
    scale: float
    tau_sum: float
    why: str


def check_loop_certificate(loop: LoopMatrices, p: ArrayLike, lam: float, taus: Sequence[float],
                           rtol: float = 1e-6) -> LoopCheck:
    """The numpy re-check of a stored certificate: ``P`` symmetric positive definite,
    ``0 < lam < 1``, ``tau >= 0``, ``lam + sum(tau) <= 1`` and the LMI's smallest eigenvalue not
    below ``-rtol`` times the size of its terms."""
    pm = np.asarray(p, dtype=float)
    tt = [float(x) for x in taus]
    if pm.shape != (loop.n, loop.n):
        return LoopCheck(False, math.nan, math.nan, math.nan, f"P is {pm.shape}, expected {(loop.n, loop.n)}")
    if not np.allclose(pm, pm.T, rtol=1e-12, atol=0.0):
        return LoopCheck(False, math.nan, math.nan, math.nan, "P is not symmetric")
    if len(tt) != N_INPUTS or min(tt) < 0.0 or not (0.0 < lam < 1.0):
        return LoopCheck(False, math.nan, math.nan, math.nan, f"lambda {lam!r} / tau {tt!r} out of range")
    if float(np.linalg.eigvalsh(pm)[0]) <= 0.0:
        return LoopCheck(False, math.nan, math.nan, math.nan, "P is not positive definite")
    ts = lam + sum(tt)
    if ts > 1.0 + 1e-9:
        return LoopCheck(False, math.nan, math.nan, ts, f"lambda + sum(tau) = {ts:.9g} > 1")
    # scale the state so that P is well conditioned (a congruence: the sign of the LMI is kept)
    d = np.sqrt(np.diag(pm))
    sm = np.diag(1.0 / d)
    scaled = LoopMatrices(sm @ loop.f @ np.diag(d), sm @ loop.g, loop.integral)
    m = invariance_lmi(scaled, sm @ pm @ sm, lam, tt)
    ev = float(np.linalg.eigvalsh(m)[0])
    size = float(np.max(np.abs(m)))
    ok = ev >= -rtol * size
    return LoopCheck(ok, ev, size, ts, "" if ok else f"the invariance LMI's smallest eigenvalue {ev:.3g} < 0")


def estimate_projection(loop: LoopMatrices, p: ArrayLike) -> Array:
    """``M P M'``: the certified set of the estimated error ``e_hat`` the law and the monitor see."""
    m = loop.estimate_map
    out: Array = m @ np.asarray(p, dtype=float) @ m.T
    sym: Array = 0.5 * (out + out.T)
    return sym


def impulse_responses(loop: LoopMatrices, n_steps: int) -> Array:
    """``(N_INPUTS, n_steps, 2)``: ``e`` after a unit pulse of each (scaled) input at step 0."""
    out = np.zeros((N_INPUTS, n_steps, 2))
    for j in range(N_INPUTS):
        x = loop.g[:, j].copy()
        for i in range(1, n_steps):
            out[j, i] = x[:2]
            x = loop.f @ x
    return out


def _directions(n_dir: int) -> Array:
    th = np.linspace(0.0, math.pi, n_dir + 1)
    return np.stack([np.cos(th), np.sin(th)])


def support_function(loop: LoopMatrices, output: ArrayLike | None = None, *, n_dir: int = 720,
                     n_steps: int = 3000) -> tuple[Array, Array]:
    """The exact worst case: ``h(c) = sum_m sum_k |c' y_m(k)|`` of the output ``y = C x`` (default:
    the true error ``e``; :attr:`LoopMatrices.estimate_map`: the estimate) over every admissible
    input sequence, from rest, on ``n_dir + 1`` unit directions ``c`` of the upper half plane
    (``h`` is even); the sum is taken to ``n_steps`` and the rest bounded above by the contraction
    of ``F^n_steps`` (``q = |F^N|_2 < 1``: ``sum_{k >= N} |x_k| <= q / (1 - q) sum_{k < N} |x_k|``).
    Returns ``(directions (2, n_dir + 1), h)``."""
    c_out = np.eye(2, loop.n) if output is None else np.asarray(output, dtype=float)
    dirs = _directions(n_dir)
    fn = np.linalg.matrix_power(loop.f, n_steps)
    q = float(np.linalg.norm(fn, 2))
    if not q < 1.0:
        raise ValueError(f"F^{n_steps} does not contract (|F^N|_2 = {q:.6g}): the loop is not stable enough")
    x = loop.g.copy()
    h = np.zeros(dirs.shape[1])
    cd = c_out.T @ dirs  # (n, n_dir + 1): y' c = x' C' c
    full = 0.0
    for _ in range(n_steps):  # x_k = F^(k-1) G: the state k steps after each input's pulse
        h += np.abs(x.T @ cd).sum(axis=0)
        full += float(np.linalg.norm(x, axis=0).sum())
        x = loop.f @ x
    # tail: every |c' C x_k| <= |C|_2 |x_k| (unit c), and x_(k+N) = F^N x_k
    tail = float(np.linalg.norm(c_out, 2)) * q / (1.0 - q) * full
    return dirs, h + tail


@dataclass(frozen=True)
class WorstCase:
    """The worst case of the flown loop against a certified ellipsoid ``{e' P^-1 e <= 1}``."""

    ratio: float
    """``max_c h(c) / sqrt(c' P c)`` (support units; ``<= 1``: the reachable set is inside),
    rigorous between the sampled directions."""
    v_max: float
    """``ratio ** 2``: the largest ``V = e' P^-1 e`` the worst case can reach (bound)."""
    direction: Array
    bounds: Array
    """``(max |e_1|, max |e_2|)`` the worst case reaches (``h`` at the axes)."""


def worst_case(loop: LoopMatrices, p: ArrayLike, output: ArrayLike | None = None, *, n_dir: int = 720,
               n_steps: int = 3000) -> WorstCase:
    """:func:`support_function` against the ellipsoid ``P`` (2x2): the largest ratio, bounded on
    each arc between two sampled directions (``h`` is convex and homogeneous: at most the larger
    end over ``cos(delta / 2)``; ``sqrt(c' P c)`` at its exact minimum on the arc)."""
    pm = np.asarray(p, dtype=float)
    dirs, h = support_function(loop, output, n_dir=n_dir, n_steps=n_steps)
    s = np.sqrt(np.einsum("in,ij,jn->n", dirs, pm, dirs))
    delta = math.pi / n_dir
    # c' P c = m + a cos(2 theta - phi): its minimum on each arc, exactly
    m = 0.5 * (pm[0, 0] + pm[1, 1])
    a = math.hypot(0.5 * (pm[0, 0] - pm[1, 1]), pm[0, 1])
    phi = math.atan2(pm[0, 1], 0.5 * (pm[0, 0] - pm[1, 1]))
    th = np.linspace(0.0, math.pi, n_dir + 1)
    lo = np.minimum(s[:-1], s[1:])
    # the arc [th_j, th_j+1] holds the minimiser 2 theta - phi = pi (mod 2 pi) if it crosses it
    th_min = (0.5 * (phi + math.pi)) % math.pi
    inside = (th[:-1] <= th_min) & (th_min <= th[1:])
    lo = np.where(inside, math.sqrt(max(m - a, 0.0)), lo)
    hi = np.maximum(h[:-1], h[1:]) / math.cos(0.5 * delta)
    arc = hi / np.maximum(lo, 1e-300)
    j = int(np.argmax(h / s))
    return WorstCase(ratio=float(np.max(arc)), v_max=float(np.max(arc)) ** 2, direction=dirs[:, j],
                     bounds=np.array([h[0], h[n_dir // 2]]) if n_dir % 2 == 0 else np.array([h[0], math.nan]))


def filtered_noise_3sigma(params: EstimatorParams, dt_s: float, sensor_sigma: ArrayLike) -> Array:
    """``3 sigma`` of the deck filter's height and rate estimates (m, m/s) due to white sensor noise of
    the standard deviations ``sensor_sigma`` (the paper's ``E = 3 sigma``: ``sensor_sigma = E / 3``):
    the steady state of ``X = A_c X A_c' + L S L'`` (``A_c = (I - L C) A``), the noise the gain sees
    through the filter, counted by a schema-2.1 file's control bound (``command_noise_bound``)."""
    ad, cd, qd, rd = deck_model(params.deck_sigma, params.deck_jerk_psd_m2_s5, float(dt_s))
    ld, _ = steady_gain(ad, cd, qd, rd)
    ac = (np.eye(3) - ld @ cd) @ ad
    from scipy.linalg import solve_discrete_lyapunov

    sn = np.diag(np.asarray(sensor_sigma, dtype=float) ** 2)
    x = solve_discrete_lyapunov(ac, ld @ sn @ ld.T)
    out: Array = 3.0 * np.sqrt(np.maximum(np.diag(x)[:2], 0.0))
    return out


__all__ = ["LoopCheck", "LoopMatrices", "N_INPUTS", "check_loop_certificate", "closed_loop",
           "estimate_projection", "filtered_noise_3sigma", "impulse_responses", "invariance_lmi", "support_function",
           "worst_case", "WorstCase"]
