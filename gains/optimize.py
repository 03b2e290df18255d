"""Beyond the paper: search the gain itself for the smallest certified noise-expanded ellipsoid.

The paper stops at a one-dimensional search over alpha (Section III.B) because ``K`` enters the
noise term ``(BKE)(BKE)^T`` nonlinearly. Here the gain ``K = (K_1, K_2)`` is the outer
variable and the Section III.B LMI the inner problem: for a fixed ``K`` and fixed ``tau`` the
LMI is solved exactly by a Lyapunov equation (:func:`companion.ellipsoid.lyapunov_minimal_p`),
and the smallest certified ellipsoid of ``K`` is found by a one-dimensional search over the
analysis ``tau`` (:func:`gains.noise.tight_ellipsoid`). The outer search is SLSQP over
``log(-K)`` (the double integrator is stabilised exactly by ``K_1 < 0``, ``K_2 < 0``).

Objectives
----------
``noise-optimal``: minimise ``lambda_max`` of the tight noise-expanded ellipsoid.
``touchdown``: minimise its ``P[1, 1]``, the square of the certified bound on the relative
vertical speed ``|e_2|`` at touchdown (the impulse bound is ``m sqrt(P[1, 1])``).

Control bound (``control_bound``)
---------------------------------
``"nominal"`` (default, the paper's constraint, so that the result is comparable with the
paper's designs): ``K`` must admit a nominal invariant ellipsoid (eq. 23, no noise) on which
the control bound of eqs. 25-27 holds, ``K P K^T <= u_max^2``, for some ``tau``.
``"noise"``: the bound must hold for the measured error over the noise-expanded ellipsoid,
``sqrt(K P K^T) + |K E|_2 <= u_max`` (stricter: the paper's own design violates it).
``"none"``: no control bound.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from companion import ellipsoid
from gains.design import _finite_positive, check_disturbances
from gains.noise import check_noise_bound, noise_expanded_ellipsoid, tight_ellipsoid
from gains.result import (
    DesignInputError,
    DesignResult,
    InfeasibleDesign,
    SynthesisError,
    make_result,
)

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

OBJECTIVES = {"noise-optimal": "lambda_max", "touchdown": "velocity"}
CONTROL_BOUNDS = ("nominal", "noise", "none")


@dataclass(frozen=True)
class OptimizedDesign:
    """A gain found by the outer search, with every certificate the gain file needs.

    ``noise_tight``: the tight noise-expanded ellipsoid (the objective's certificate);
    ``nominal``: the nominal certificate of eq. 23 whose ``tau`` minimise ``K P K^T``, carrying
    the control bound of eq. 27 (checked in numpy with ``u_max``);
    ``noise_paper``: the paper's form of the expansion, ``tau_2 = tau_3 = tau_4 = alpha`` with
    the alpha that minimises its ``lambda_max`` for this ``K``.
    """

    k: Array
    objective: str
    control_bound: str
    u_max: float
    noise_tight: DesignResult
    nominal: DesignResult
    noise_paper: DesignResult
    alpha: float
    start_k: Array
    iterations: int

    @property
    def value(self) -> float:
        """The objective value: ``lambda_max`` or ``P[1, 1]`` of :attr:`noise_tight`."""
        return self.noise_tight.t


def _k_of(x: Array) -> Array:
    k: Array = -np.exp(np.asarray(x, dtype=float)).reshape(1, 2)
    return k


def _tight_size(k: Array, ds: Sequence[ArrayLike], e: ArrayLike | None, objective: str) -> float:
    try:
        return tight_ellipsoid(k, ds, e, objective=objective).t
    except (SynthesisError, ValueError, np.linalg.LinAlgError):
        return math.inf


def nominal_control_certificate(
    k: ArrayLike, disturbances: Sequence[ArrayLike], u_max: float | None = None
) -> DesignResult:
    """The nominal certificate (eq. 23) of the fixed ``K`` that minimises ``K P K^T``.

    Over ``beta = sum tau`` in ``(0, -2 max Re eig(A+BK))`` with ``tau_i`` proportional to
    ``|D_i|`` (exact for the collinear heave disturbances). If ``u_max`` is given the control
    bound of eq. 27 is re-checked in numpy and :class:`InfeasibleDesign` raised if it fails.
    """
    from gains.noise import _split  # the same split rule as the tight analysis

    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    ds = check_disturbances(disturbances, 2)
    a_cl = ellipsoid.closed_loop(k2)
    sa = ellipsoid.spectral_abscissa(a_cl)
    if sa >= 0.0:
        raise InfeasibleDesign(f"K={k2.ravel().tolist()} does not stabilise the plant")
    beta_max = -2.0 * sa

    def kpk(x: float) -> float:
        taus = _split(ds, beta_max * x)
        p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(ds, taus, 2), sum(taus))
        return float((k2 @ p @ k2.T)[0, 0])

    r = minimize_scalar(kpk, bounds=(1e-9, 1 - 1e-9), method="bounded", options={"xatol": 1e-10})
    taus = _split(ds, beta_max * float(r.x))
    base = noise_expanded_ellipsoid(k2, ds, None, taus)
    cert = ellipsoid.check_certificate(k2, base.p, ds, taus, u_max=u_max)
    if u_max is not None and not cert.ok:
        raise InfeasibleDesign(
            f"K={k2.ravel().round(6).tolist()} violates the control bound of eq. 27: "
            f"max |K e| on its nominal ellipsoid is {math.sqrt(r.fun):.6g} > u_max_m_s2={u_max:.6g}",
            u_max_m_s2=u_max)
    return make_result(k2, base.p, base.t, taus, alpha=None, u_max=u_max, status="optimal",
                       solver="lyapunov", certificate=cert, objective="control_bound")


def paper_form_noise(k: ArrayLike, disturbances: Sequence[ArrayLike], noise_bound: ArrayLike) -> DesignResult:
    """The paper's expansion ``tau_2 = tau_3 = tau_4 = alpha`` at the alpha minimising ``lambda_max``."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    ds = check_disturbances(disturbances, 2)
    count = len(ds) + 1
    sa = ellipsoid.spectral_abscissa(ellipsoid.closed_loop(k2))
    a_max = -2.0 * sa / count

    def lam(x: float) -> float:
        try:
            return noise_expanded_ellipsoid(k2, ds, noise_bound, (a_max * x,) * count).t
        except SynthesisError:
            return math.inf

    r = minimize_scalar(lam, bounds=(1e-9, 1 - 1e-9), method="bounded", options={"xatol": 1e-10})
    alpha = a_max * float(r.x)
    return noise_expanded_ellipsoid(k2, ds, noise_bound, (alpha,) * count, alpha=alpha)


def optimize_gain(
    disturbances: Sequence[ArrayLike],
    noise_bound: ArrayLike,
    u_max: float,
    *,
    objective: str = "noise-optimal",
    control_bound: str = "nominal",
    k0: ArrayLike | None = None,
    maxiter: int = 200,
) -> OptimizedDesign:
    """Search ``K`` for the smallest certified noise-expanded ellipsoid (or touchdown speed).

    ``k0`` is the start (default: the gain of the nominal design at ``alpha = 1``, which
    satisfies the nominal control bound by construction). Raises :class:`InfeasibleDesign` if
    the start violates the control bound and no feasible gain is found.
    """
    if objective not in OBJECTIVES:
        raise DesignInputError(f"objective={objective!r}: expected one of {', '.join(OBJECTIVES)}")
    if control_bound not in CONTROL_BOUNDS:
        raise DesignInputError(f"control_bound={control_bound!r}: expected one of {', '.join(CONTROL_BOUNDS)}")
    size = OBJECTIVES[objective]
    ds = check_disturbances(disturbances, 2)
    e = check_noise_bound(noise_bound, 2)
    u = _finite_positive("u_max_m_s2", u_max, "m/s^2")
    if k0 is None:
        from gains.design import NominalDesign

        k0 = NominalDesign().solve(ds, (1.0,) * len(ds), u).k_row
    k0 = np.asarray(k0, dtype=float).ravel()
    if k0.shape != (2,) or not np.all(k0 < 0):
        raise DesignInputError(f"k0={k0.tolist()}: expected two negative numbers (K_1, K_2)")

    def f(x: Array) -> float:
        return _tight_size(_k_of(x), ds, e, size)

    def margin(x: Array) -> float:
        """>= 0 where the control bound holds (relative to u_max^2)."""
        k = _k_of(x)
        try:
            if control_bound == "nominal":
                c = nominal_control_certificate(k, ds)
                return 1.0 - float((k @ c.p @ k.T)[0, 0]) / u**2
            t = tight_ellipsoid(k, ds, e, objective=size)
            umax_used = math.sqrt(float((k @ t.p @ k.T)[0, 0])) + float(np.linalg.norm(k @ np.diag(e), 2))
            return 1.0 - (umax_used / u) ** 2
        except (SynthesisError, ValueError, np.linalg.LinAlgError):
            return -1.0

    x0 = np.log(-k0)
    f0 = f(x0)
    constraints = [] if control_bound == "none" else [{"type": "ineq", "fun": margin}]
    res = minimize(f, x0, method="SLSQP", constraints=constraints,
                   options={"maxiter": maxiter, "ftol": 1e-12 * max(f0, 1.0)})
    x = np.asarray(res.x)
    ok = math.isfinite(f(x)) and (control_bound == "none" or margin(x) >= -1e-9)
    if not ok or f(x) > f0:
        if control_bound == "none" or margin(x0) >= 0:
            log.warning("outer search did not improve on the start (%s); keeping k0", res.message)
            x = x0
        else:
            raise InfeasibleDesign(
                f"no gain found that satisfies the {control_bound} control bound with "
                f"u_max_m_s2={u:.6g} (start K={k0.tolist()}): {res.message}", u_max_m_s2=u)
    if control_bound != "none" and margin(x) < 0:
        # SLSQP may end a hair outside: pull back along the segment to the feasible start.
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if margin(x0 + mid * (x - x0)) >= 0:
                lo = mid
            else:
                hi = mid
        x = x0 + lo * (x - x0)
    k = _k_of(x)
    tight = tight_ellipsoid(k, ds, e, objective=size)
    nominal = nominal_control_certificate(k, ds, u if control_bound == "nominal" else None)
    paper = paper_form_noise(k, ds, e)
    log.info("%s: K = %s, size %.6g (start %.6g)", objective, k.ravel(), tight.t, f0)
    return OptimizedDesign(
        k=k.ravel(), objective=objective, control_bound=control_bound, u_max=u,
        noise_tight=tight, nominal=nominal, noise_paper=paper, alpha=float(paper.alpha or 0.0),
        start_k=k0, iterations=int(getattr(res, "nit", 0)),
    )
