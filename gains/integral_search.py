"""The integral law's gain searched for the smallest noise-expanded ellipsoid (``integral-noise-optimal``).

:func:`gains.integral.design_integral` solves the augmented SDP for the nominal ellipsoid and
takes the noise into account only in the control bound: its gains are what the worst-case
disturbance asks for, with a low rate gain (``K_2 = -6.9`` at sea state 6, against ``-19.9`` of the
noise-optimal ``gains/files/ss6.yaml``), and they land about twice as hard with the beyond profile
(docs/control.md section 10). This is the schema-1 ``noise-optimal`` search
(:mod:`gains.optimize`) on the augmented state ``(e_1, e_2, z - z*)``: the outer variable is
``K = (K_1, K_2, K_3)`` (Nelder-Mead on ``log(-K)``), the objective the projected ``lambda_max`` of the
tight noise-expanded ellipsoid (:func:`gains.integral.tight_noise_ellipsoid`, with the raw noise
``E``), under the constraints of a schema-2 file:

* the thrust margin shared: ``u_fb(K) + integral_limit + |K_12 E_c|_2 <= u_max``, ``u_fb(K)`` the
  smallest ``max |K x|`` over the nominal invariant ellipsoids of ``K`` (eq. 27 then holds with it)
  and ``E_c`` the noise the control bound counts (the raw ``E``, or with the relative estimator
  the 3-sigma its filter leaves, :func:`companion.estimator_loop.filtered_noise_3sigma`);
* the sampled loop (ZOH, one period of command delay) stable, instead of the continuous
  bandwidth disk (the loader's own check of a file, :mod:`companion.gain_fit`, is on the sampled
  loop and its delay margin), and every continuous pole at least ``min_pole_rad_s`` fast (the
  integrator converges inside the track).

The constraints enter as a penalty (Nelder-Mead), and the result is re-checked exactly.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from companion import ellipsoid
from gains.integral import (
    N_STATE,
    A,
    B,
    IntegralResult,
    bandwidth_limit_rad_s,
    discrete_spectral_radius,
    noise_command_m_s2,
    noise_ellipsoid,
    tight_noise_ellipsoid,
)
from gains.result import (
    DesignInputError,
    DesignResult,
    InfeasibleDesign,
    SynthesisError,
    make_result,
)

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

DEFAULT_MAX_SPECTRAL_RADIUS = 0.999
"""The sampled loop (ZOH, one period of command delay) strictly stable."""
DEFAULT_MIN_POLE_RAD_S = 0.5
"""Every closed-loop pole at least this fast (1/s): the integrator removes a hover-thrust offset
well inside the 50 s track (the objective alone would slow it down: the integrator widens the
noise-expanded ellipsoid)."""


def nominal_feedback_bound(k: ArrayLike, disturbances: Sequence[ArrayLike]) -> tuple[float, DesignResult]:
    """``(u_fb, nominal)``: the smallest ``max |K x|`` over the nominal invariant ellipsoids of the
    fixed augmented ``K`` (``tau`` split along the collinear disturbances, ``beta`` searched) and
    that ellipsoid's certificate, eq. 27 re-checked with ``u_fb``."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    ds = [np.asarray(d, dtype=float).reshape(N_STATE, -1) for d in disturbances]
    a_cl = ellipsoid.closed_loop(k2, A, B)
    sa = ellipsoid.spectral_abscissa(a_cl)
    if sa >= 0.0:
        raise InfeasibleDesign(f"K={k2.ravel().tolist()} does not stabilise the augmented plant")
    beta_max = -2.0 * sa
    norms = np.array([float(np.linalg.norm(d, 2)) for d in ds])
    w = np.maximum(norms / norms.sum(), 1e-9)

    def kpk(x: float) -> float:
        taus = tuple(beta_max * x * w)
        try:
            p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(ds, taus, N_STATE), sum(taus))
        except (ValueError, np.linalg.LinAlgError):
            return math.inf
        return float((k2 @ p @ k2.T)[0, 0])

    r = minimize_scalar(kpk, bounds=(1e-9, 1 - 1e-9), method="bounded", options={"xatol": 1e-10})
    taus = tuple(float(v) for v in beta_max * float(r.x) * w)
    p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(ds, taus, N_STATE), sum(taus))
    u_fb = math.sqrt(float((k2 @ p @ k2.T)[0, 0])) * (1.0 + 1e-9)
    cert = ellipsoid.check_certificate(k2, p, ds, taus, u_max=u_fb, a=A, b=B)
    if not cert.ok:
        raise SynthesisError(f"nominal certificate of K={k2.ravel().tolist()} fails the re-check: "
                             f"{cert.describe_failure()}", status="certificate_failed", solver="lyapunov")
    res = make_result(k2, p, float(np.linalg.eigvalsh(p[:2, :2])[-1]), taus, alpha=None, u_max=u_fb,
                      status="optimal", solver="lyapunov", certificate=cert, a=A, b=B,
                      objective="control_bound")
    return u_fb, res


def design_integral_noise_optimal(
    delta_ship_m_s2: float,
    delta_wind_m_s2: float,
    noise_bound: ArrayLike,
    u_max_m_s2: float,
    *,
    control_rate_hz: float,
    command_delay_s: float,
    integral_limit_m_s2: float,
    k0: ArrayLike,
    command_noise_bound: ArrayLike | None = None,
    max_spectral_radius: float = DEFAULT_MAX_SPECTRAL_RADIUS,
    min_pole_rad_s: float = DEFAULT_MIN_POLE_RAD_S,
    maxiter: int = 400,
) -> IntegralResult:
    """The search of the module notes from ``k0 = (K_1, K_2, K_3)`` (all < 0; e.g. the noise-optimal
    schema-1 gain with an integrator, or an ``integral`` design's gain)."""
    ds = ellipsoid.augmented_disturbances(delta_ship_m_s2, delta_wind_m_s2)
    e = np.asarray(noise_bound, dtype=float).ravel()
    e_c = e if command_noise_bound is None else np.asarray(command_noise_bound, dtype=float).ravel()
    if e_c.shape != (2,) or np.any(e_c < 0.0) or np.any(e_c > e * (1.0 + 1e-12)):
        raise DesignInputError(f"command_noise_bound={command_noise_bound!r}: expected two numbers in [0, E]")
    u_max = float(u_max_m_s2)
    lim = float(integral_limit_m_s2)
    x0k = np.asarray(k0, dtype=float).ravel()
    if x0k.shape != (3,) or not np.all(x0k < 0.0):
        raise DesignInputError(f"k0={x0k.tolist()}: expected three negative numbers (K_1, K_2, K_3)")

    def parts(x: Array) -> tuple[float, float]:
        """(objective, constraint violation >= 0)."""
        k = -np.exp(x)
        try:
            rho = discrete_spectral_radius(k, control_rate_hz, 1)
            if rho >= 1.0:
                return math.inf, math.inf
            u_fb, _ = nominal_feedback_bound(k, ds)
            tight = tight_noise_ellipsoid(k, ds, e)
        except (SynthesisError, ValueError, np.linalg.LinAlgError):
            return math.inf, math.inf
        over = max(u_fb + lim + noise_command_m_s2(k[:2], e_c) - u_max, 0.0) / u_max
        over += max(rho - max_spectral_radius, 0.0) * 10.0
        slowest = -ellipsoid.spectral_abscissa(ellipsoid.closed_loop(k[None, :], A, B))
        over += max(min_pole_rad_s - slowest, 0.0) / min_pole_rad_s
        return float(tight.t), over

    def f(x: Array) -> float:
        obj, over = parts(x)
        return obj * (1.0 + 1e3 * over) + 1e3 * over

    x0 = np.log(-x0k)
    res = minimize(f, x0, method="Nelder-Mead", options={"maxiter": maxiter, "xatol": 1e-4, "fatol": 1e-7})
    x = np.asarray(res.x)
    obj, over = parts(x)
    if over > 0.0:
        # pull back towards the start until the constraints hold (the start must satisfy them)
        if parts(x0)[1] > 0.0:
            raise InfeasibleDesign(f"the start K={x0k.tolist()} does not satisfy the thrust margin / sampled-loop "
                                   f"constraints (u_max {u_max:.4g}, integral limit {lim:.4g} m/s^2)")
        lo, hi = 0.0, 1.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if parts(x0 + mid * (x - x0))[1] <= 0.0:
                lo = mid
            else:
                hi = mid
        x = x0 + lo * (x - x0)
    k = -np.exp(x)
    u_fb, nominal = nominal_feedback_bound(k, ds)
    # the feedback share the file records: what is left, at least the ellipsoid's own max |K x|
    u_share = max(u_fb, u_max - lim - noise_command_m_s2(k[:2], e_c))
    tight = tight_noise_ellipsoid(k, ds, e)
    try:
        sa = ellipsoid.spectral_abscissa(ellipsoid.closed_loop(k[None, :], A, B))
        a_best = minimize_scalar(lambda a: _paper_size(k, ds, e, a), bounds=(1e-6, -2.0 * sa / 3.0 * (1 - 1e-6)),
                                 method="bounded").x
        noise = noise_ellipsoid(k, ds, e, (float(a_best),) * 3, alpha=float(a_best))
        alpha = float(a_best)
    except SynthesisError:
        noise, alpha = tight, float(min(tight.taus))
    log.info("integral-noise-optimal: K = %s, projected lambda_max %.6g, u_fb %.4g", k, tight.t, u_fb)
    nominal = make_result(nominal.k, nominal.p, nominal.t, nominal.taus, alpha=None, u_max=u_share,
                          status="optimal", solver="lyapunov",
                          certificate=ellipsoid.check_certificate(nominal.k, nominal.p, ds, nominal.taus, u_max=u_share,
                                                                  a=A, b=B), a=A, b=B, objective="control_bound")
    rate = float(control_rate_hz)
    return IntegralResult(
        k=k, alpha=alpha, nominal=nominal, noise=noise, noise_tight=tight, u_fb_m_s2=float(u_share),
        integral_limit_m_s2=lim, bandwidth_rad_s=bandwidth_limit_rad_s(rate, command_delay_s),
        noise_command_m_s2=noise_command_m_s2(k[:2], e_c), control_rate_hz=rate,
        command_delay_s=float(command_delay_s), discrete_spectral_radius=discrete_spectral_radius(k, rate, 1),
        command_noise_bound=(float(e_c[0]), float(e_c[1])),
    )


def _paper_size(k: Array, ds: Sequence[Array], e: Array, a: float) -> float:
    try:
        return noise_ellipsoid(k, ds, e, (a, a, a)).t
    except SynthesisError:
        return math.inf


__all__ = ["DEFAULT_MAX_SPECTRAL_RADIUS", "DEFAULT_MIN_POLE_RAD_S", "design_integral_noise_optimal", "nominal_feedback_bound"]
