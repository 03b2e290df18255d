"""Measurement noise (Section III.B): the noise-expanded invariant ellipsoid of a fixed gain.

With the measured error ``e + n``, ``n = E w_n``, ``|w_n|_2 <= 1`` and ``u_eq = K (e + n)``,
the closed loop is eq. 30, ``e_dot = (A + B K) e + B K E w_n + D_1 w_s + D_2 w_d``. For a fixed
``K`` the expanded ellipsoid solves

    minimise t  subject to
        P (A + BK)^T + (A + BK) P + (tau_2 + tau_3 + tau_4) P
            + (1/tau_2) D_1 D_1^T + (1/tau_3) D_2 D_2^T + (1/tau_4) (BKE)(BKE)^T <= 0,
        P <= t I,  P >= 0.

Two exact ways to solve it are offered:

* ``method="lyapunov"`` (default): with ``K`` fixed the only variable is ``P`` and the LMI is a
  Lyapunov inequality, whose smallest solution in the Loewner order is the solution of the
  Lyapunov *equation* (:func:`companion.ellipsoid.lyapunov_minimal_p`). It minimises ``t`` (and
  ``P[1, 1]``) exactly, in microseconds, with no solver tolerance.
* ``method="sdp"``: the LMI above as a cvxpy SDP (built once, parameters ``A + BK``, the sum
  of ``tau`` and the disturbance term), as the paper writes it. The tests check both agree.

:func:`noise_sweep` is the paper's Fig. 4 (``tau_2 = tau_3 = tau_4 = alpha``: nominal design,
then its expansion), :func:`critical_alpha` the alpha of the smallest expanded ellipsoid (the
paper's "global minimum invariant ellipsoid" P2), and :func:`tight_ellipsoid` the smallest
certified expanded ellipsoid for the same ``K``, minimised over the analysis ``tau`` values
(which the paper fixes at ``alpha``).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar

from companion import ellipsoid
from gains.design import (
    DEFAULT_SOLVER,
    NominalDesign,
    ProgressCallback,
    _finite_positive,
    check_disturbances,
    check_taus,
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

SIZE_OBJECTIVES = ("lambda_max", "velocity")
"""Sizes an analysis can minimise: ``lambda_max(P)`` (the paper's) or ``P[-1, -1]``, the square
of the certified bound on the last state (the relative vertical speed ``e_2``)."""


def check_noise_bound(noise_bound: ArrayLike, n: int = 2) -> Array:
    """Validate the diagonal of ``E``: ``n`` finite numbers >= 0 (m, m/s for the heave state)."""
    try:
        e = np.asarray(noise_bound, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DesignInputError(f"noise_bound={noise_bound!r}: expected {n} finite numbers >= 0 (m, m/s)") from None
    if e.shape != (n,) or not np.all(np.isfinite(e)) or np.any(e < 0):
        raise DesignInputError(f"noise_bound={np.asarray(noise_bound).tolist()!r}: expected {n} finite "
                               f"numbers >= 0 (the diagonal of E, m and m/s)")
    return e


def _size(p: Array, objective: str) -> float:
    if objective == "lambda_max":
        return float(np.linalg.eigvalsh(p)[-1])
    return float(p[-1, -1])


def _check_objective(objective: str) -> None:
    if objective not in SIZE_OBJECTIVES:
        raise DesignInputError(f"objective={objective!r}: expected one of {', '.join(SIZE_OBJECTIVES)}")


def analysis_columns(
    k: ArrayLike, disturbances: Sequence[ArrayLike], noise_bound: ArrayLike | None,
    b: ArrayLike = ellipsoid.B_HEAVE,
) -> list[Array]:
    """The disturbance columns of the Section III.B LMI: ``D_i`` then ``B K E`` (if noise)."""
    cols = [np.asarray(d, dtype=float).reshape(np.asarray(b).shape[0], -1) for d in disturbances]
    if noise_bound is not None:
        cols.append(ellipsoid.noise_input_matrix(k, noise_bound, b))
    return cols


class NoiseAnalysisSDP:
    """The Section III.B LMI for a fixed ``K`` as a cvxpy SDP, built once (DPP parameters)."""

    def __init__(self, n: int = 2, solver: str = DEFAULT_SOLVER):
        self.n = n
        self.solver = solver.upper()
        self._p = cp.Variable((n, n), symmetric=True, name="P")
        self._t = cp.Variable(name="t")
        self._acl = cp.Parameter((n, n), name="A_cl")
        self._tau_sum = cp.Parameter(nonneg=True, name="tau_sum")
        self._w = cp.Parameter((n, n), symmetric=True, name="W")
        ap = self._acl @ self._p
        self._problem = cp.Problem(
            cp.Minimize(self._t),
            [ap + ap.T + self._tau_sum * self._p + self._w << 0,
             self._p << self._t * np.eye(n), self._p >> 0],
        )

    def solve(self, a_cl: Array, columns: Sequence[Array], taus: tuple[float, ...]) -> tuple[Array, str]:
        """Minimal-``lambda_max`` ``P`` of the LMI; returns ``(P, solver)`` or raises."""
        w = ellipsoid.disturbance_gramian(columns, taus, self.n)
        scale = max(float(np.linalg.norm(w, 2)), 1e-300)
        self._acl.value = a_cl
        self._tau_sum.value = float(sum(taus))
        self._w.value = 0.5 * (w + w.T) / scale
        for name in (self.solver, "SCS"):
            try:
                self._problem.solve(solver=name, **({"eps_abs": 1e-10, "eps_rel": 1e-10} if name == "SCS" else {}))
            except cp.error.SolverError as exc:
                log.warning("solver %s failed: %s", name, exc)
                continue
            if self._problem.status == cp.OPTIMAL:
                p = scale * np.array(self._p.value)
                return 0.5 * (p + p.T), name
            if self._problem.status == cp.INFEASIBLE:
                break
        raise SynthesisError(f"Section III.B LMI not solved to optimality: status {self._problem.status}",
                             status=self._problem.status, solver=name)


_SDP_CACHE: dict[int, NoiseAnalysisSDP] = {}


def noise_expanded_ellipsoid(
    k: ArrayLike,
    disturbances: Sequence[ArrayLike],
    noise_bound: ArrayLike | None,
    taus: Sequence[float],
    *,
    method: str = "lyapunov",
    a: ArrayLike = ellipsoid.A_HEAVE,
    b: ArrayLike = ellipsoid.B_HEAVE,
    alpha: float | None = None,
) -> DesignResult:
    """The expanded ellipsoid of Section III.B for the fixed gain ``K`` at the given ``tau``.

    ``taus`` holds one value per disturbance and, if ``noise_bound`` is given, ``tau_4`` last.
    ``noise_bound=None`` gives the nominal analysis of eq. 23 for the fixed ``K``.
    Raises :class:`InfeasibleDesign` when ``K`` does not stabilise the plant or the sum of
    ``tau`` is too large for ``A + B K + (sum tau / 2) I`` to be Hurwitz (no ``P`` exists).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[0]
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    if k2.shape != (b.shape[1], n) or not np.all(np.isfinite(k2)):
        raise DesignInputError(f"K={k2.tolist()}: expected {b.shape[1]}x{n} finite numbers")
    ds = check_disturbances(disturbances, n)
    e = None if noise_bound is None else check_noise_bound(noise_bound, n)
    cols = analysis_columns(k2, ds, e, b)
    tt = check_taus(taus, len(cols))
    a_cl = ellipsoid.closed_loop(k2, a, b)
    sa = ellipsoid.spectral_abscissa(a_cl)
    if sa >= 0.0:
        raise InfeasibleDesign(f"K={k2.ravel().tolist()} does not stabilise the plant "
                               f"(max Re eig(A + B K) = {sa:.6g} >= 0)", status="infeasible", taus=tt)
    if sum(tt) >= -2.0 * sa:
        raise InfeasibleDesign(
            f"noise analysis infeasible at tau={list(tt)}: their sum {sum(tt):.6g} must be below "
            f"{-2.0 * sa:.6g} = -2 max Re eig(A + B K)", status="infeasible", taus=tt)
    t0 = time.perf_counter()
    if method == "lyapunov":
        p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(cols, tt, n), sum(tt))
        solver = "lyapunov"
    elif method == "sdp":
        sdp = _SDP_CACHE.get(n) or _SDP_CACHE.setdefault(n, NoiseAnalysisSDP(n))
        p, solver = sdp.solve(a_cl, cols, tt)
    else:
        raise DesignInputError(f"method={method!r}: expected 'lyapunov' or 'sdp'")
    elapsed = time.perf_counter() - t0
    cert = ellipsoid.check_certificate(k2, p, cols, tt, a=a, b=b)
    if not cert.ok:
        raise SynthesisError(f"noise-expanded ellipsoid at tau={list(tt)} fails the numpy re-check: "
                             f"{cert.describe_failure()}", status="certificate_failed", solver=solver)
    return make_result(k2, p, float(np.linalg.eigvalsh(p)[-1]), tt, alpha=alpha, u_max=None,
                       status="optimal", solver=solver, certificate=cert, a=a, b=b,
                       objective="lambda_max", solve_time_s=elapsed)


def _collinear(cols: Sequence[Array]) -> bool:
    nz = [c for c in cols if np.linalg.norm(c) > 0]
    if len(nz) <= 1:
        return True
    s = np.linalg.svd(np.hstack(nz), compute_uv=False)
    return bool(s[1] <= 1e-12 * s[0]) if s.size > 1 else True


def _split(cols: Sequence[Array], beta: float, weights: Array | None = None) -> tuple[float, ...]:
    """``tau_i = beta w_i`` with ``w_i`` proportional to ``|D_i|`` (optimal for collinear ``D_i``:
    ``sum d_i^2 / tau_i`` at fixed ``sum tau_i = beta`` is smallest at ``tau_i ~ d_i``, where
    it equals ``(sum d_i)^2 / beta``). Zero columns get a negligible ``tau``."""
    if weights is None:
        norms = np.array([float(np.linalg.norm(c, 2)) for c in cols])
        weights = norms / norms.sum()
    weights = np.maximum(np.asarray(weights, dtype=float), 1e-9)
    weights = weights / weights.sum()
    return tuple(float(beta * w) for w in weights)


def tight_ellipsoid(
    k: ArrayLike,
    disturbances: Sequence[ArrayLike],
    noise_bound: ArrayLike | None,
    *,
    objective: str = "lambda_max",
    a: ArrayLike = ellipsoid.A_HEAVE,
    b: ArrayLike = ellipsoid.B_HEAVE,
) -> DesignResult:
    """The smallest certified ellipsoid for the fixed ``K``, minimised over the analysis ``tau``.

    For fixed ``tau`` the Section III.B LMI is solved exactly by the Lyapunov equation, so the
    search is over ``tau`` only: ``beta = sum tau`` in ``(0, -2 max Re eig(A + B K))`` with
    ``tau_i`` proportional to ``|D_i|`` (exact when every column is parallel, as in the heave
    system where ``D_1``, ``D_2`` and ``B K E`` all point along ``B``: the disturbance term is
    then ``(|D_1| + |D_2| + |K E|)^2 / beta B B^T``), refined by Nelder-Mead over all ``tau_i``
    otherwise. ``objective`` is ``"lambda_max"`` or ``"velocity"`` (``P[-1, -1]``).
    ``noise_bound=None`` gives the tight nominal ellipsoid of eq. 23 for this ``K``.
    """
    _check_objective(objective)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[0]
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    ds = check_disturbances(disturbances, n)
    e = None if noise_bound is None else check_noise_bound(noise_bound, n)
    cols = analysis_columns(k2, ds, e, b)
    a_cl = ellipsoid.closed_loop(k2, a, b)
    sa = ellipsoid.spectral_abscissa(a_cl)
    if sa >= 0.0:
        raise InfeasibleDesign(f"K={k2.ravel().tolist()} does not stabilise the plant "
                               f"(max Re eig(A + B K) = {sa:.6g} >= 0)", status="infeasible")
    beta_max = -2.0 * sa

    def size_at(taus: tuple[float, ...]) -> float:
        try:
            p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(cols, taus, n), sum(taus))
        except (ValueError, np.linalg.LinAlgError):
            return math.inf
        return _size(p, objective)

    # beta = beta_max * x, x in (0, 1): the size blows up at both ends.
    res = minimize_scalar(lambda x: size_at(_split(cols, beta_max * x)), bounds=(1e-9, 1.0 - 1e-9),
                          method="bounded", options={"xatol": 1e-10})
    taus = _split(cols, beta_max * float(res.x))
    if not _collinear(cols):
        z0 = np.log(np.array(taus))

        def f(z: Array) -> float:
            tt = tuple(float(v) for v in np.exp(z))
            return size_at(tt) if sum(tt) < beta_max else math.inf

        nm = minimize(f, z0, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-14, "maxiter": 4000})
        if nm.fun < size_at(taus):
            taus = tuple(float(v) for v in np.exp(nm.x))
    out = noise_expanded_ellipsoid(k2, ds, e, taus, a=a, b=b)
    return make_result(out.k, out.p, _size(out.p, objective), out.taus, alpha=None, u_max=None,
                       status="optimal", solver="lyapunov", certificate=out.certificate, a=a, b=b,
                       objective=objective)


@dataclass(frozen=True)
class NoiseSweepPoint:
    """One alpha of Fig. 4: the nominal design and its noise-expanded ellipsoid (or why not)."""

    alpha: float
    nominal: DesignResult | None
    noise: DesignResult | None
    error: str | None = None

    @property
    def lambda_nominal(self) -> float:
        return self.nominal.lambda_max if self.nominal is not None else math.nan

    @property
    def lambda_noise(self) -> float:
        return self.noise.lambda_max if self.noise is not None else math.nan


def noise_point(
    alpha: float,
    disturbances: Sequence[ArrayLike],
    u_max: float,
    noise_bound: ArrayLike,
    *,
    design: NominalDesign,
    method: str = "lyapunov",
) -> NoiseSweepPoint:
    """Nominal design at ``tau_i = alpha`` and its expansion at ``tau_2 = tau_3 = tau_4 = alpha``."""
    a = _finite_positive("alpha", alpha, "1/s")
    ds = check_disturbances(disturbances, design.n)
    try:
        nom = design.solve(ds, (a,) * len(ds), u_max, alpha=a)
    except SynthesisError as exc:
        return NoiseSweepPoint(a, None, None, str(exc))
    try:
        noi = noise_expanded_ellipsoid(nom.k, ds, noise_bound, (a,) * (len(ds) + 1), method=method,
                                       a=design.a, b=design.b, alpha=a)
    except SynthesisError as exc:
        return NoiseSweepPoint(a, nom, None, str(exc))
    return NoiseSweepPoint(a, nom, noi)


def noise_sweep(
    alphas: Iterable[float],
    disturbances: Sequence[ArrayLike],
    u_max: float,
    noise_bound: ArrayLike,
    *,
    design: NominalDesign | None = None,
    method: str = "lyapunov",
    progress: ProgressCallback | None = None,
) -> list[NoiseSweepPoint]:
    """The paper's Fig. 4: for each alpha, the nominal ``lambda_max(P)`` and the expanded one."""
    design = design or NominalDesign()
    e = check_noise_bound(noise_bound, design.n)
    values = [float(a) for a in alphas]
    out = []
    for i, a in enumerate(values):
        out.append(noise_point(a, disturbances, u_max, e, design=design, method=method))
        if progress is not None:
            progress(i + 1, len(values))
    return out


@dataclass(frozen=True)
class CriticalAlpha:
    """The alpha (and its gain) of the smallest noise-expanded ellipsoid along the sweep."""

    alpha: float
    nominal: DesignResult
    noise: DesignResult
    sweep: list[NoiseSweepPoint]
    at_grid_edge: bool = False
    """True if the smallest expansion is at the first or last feasible alpha of the grid: the
    true minimum may lie outside it (widen the sweep)."""


def critical_alpha(
    alphas: Iterable[float],
    disturbances: Sequence[ArrayLike],
    u_max: float,
    noise_bound: ArrayLike,
    *,
    design: NominalDesign | None = None,
    refine: bool = True,
    progress: ProgressCallback | None = None,
) -> CriticalAlpha:
    """Minimise ``lambda_max`` of the expanded ellipsoid over alpha (Section III.B, Fig. 4).

    A grid search over ``alphas``, then (``refine=True``) a bounded scalar search between the
    grid neighbours of the best point. Raises :class:`InfeasibleDesign` if no alpha works.
    """
    design = design or NominalDesign()
    sweep = noise_sweep(alphas, disturbances, u_max, noise_bound, design=design, progress=progress)
    good = [i for i, pt in enumerate(sweep) if pt.noise is not None]
    if not good:
        first = next((pt.error for pt in sweep if pt.error), "no alpha given")
        raise InfeasibleDesign(f"no alpha of the sweep gives a noise-expanded ellipsoid: {first}")
    i = min(good, key=lambda j: sweep[j].lambda_noise)
    best = sweep[i]
    at_edge = i in (good[0], good[-1]) and len(good) > 1
    if at_edge:
        log.warning("critical alpha at the edge of the sweep (alpha = %.4g): widen the sweep", best.alpha)
    if refine and len(sweep) > 2:
        lo = sweep[max(i - 1, 0)].alpha
        hi = sweep[min(i + 1, len(sweep) - 1)].alpha
        if hi > lo:
            def f(a: float) -> float:
                pt = noise_point(a, disturbances, u_max, noise_bound, design=design)
                return pt.lambda_noise if pt.noise is not None else math.inf

            r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * hi})
            cand = noise_point(float(r.x), disturbances, u_max, noise_bound, design=design)
            if cand.noise is not None and cand.lambda_noise < best.lambda_noise:
                best = cand
    assert best.nominal is not None and best.noise is not None
    return CriticalAlpha(best.alpha, best.nominal, best.noise, sweep, at_edge)
