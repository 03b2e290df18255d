"""The nominal invariant-ellipsoid design of Section III.A (eqs. 24 and 27) as an SDP.

For the error system ``e_dot = A e + B u_eq + sum_i D_i w_i`` with ``|w_i|_2 <= 1`` (eq. 10,
generalised to any number of bounded disturbances, each with its own S-procedure multiplier
``tau_i``), and the feedback ``u_eq = K e`` (eq. 11), the design is (with ``Y = K P``)

    minimise    t
    subject to  A P + P A^T + B Y + Y^T B^T + (sum_i tau_i) P + sum_i (1/tau_i) D_i D_i^T <= 0   (24)
                [[P, Y^T], [Y, u_max^2 R^-1]] >= 0                                           (27)
                P <= t I,  P >= 0,

and ``K = Y P^-1``. ``{e^T P^-1 e <= 1}`` is then invariant (``V_dot <= -(sum tau)(V - 1)``)
and ``|K e|_R <= u_max`` on it (eq. 25-26). The paper's sweep sets ``tau_2 = tau_3 = alpha``.

The problem is built once with cvxpy Parameters (DPP): ``tau_sum = sum_i tau_i``,
``W = sum_i D_i D_i^T / tau_i`` and ``U = u_max^2 R^-1`` are parameters, so a sweep re-solves
the same canonicalised problem instead of rebuilding it. Inputs are normalised by the size
``s`` of the disturbances before solving, using the preserved optimality of Section III.A.1
(``D -> D / s``, ``u_max -> u_max / s`` gives the same ``K`` and ``P / s^2``), which keeps the
solver well conditioned whatever the units.

CLARABEL is the default solver, SCS the fallback when CLARABEL fails. A solve that does not end
``optimal`` raises :class:`gains.result.SynthesisError`; an infeasible one raises
:class:`gains.result.InfeasibleDesign` with the smallest feasible ``u_max`` (a second SDP:
minimise ``s = u_max^2`` subject to eqs. 24 and 27).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import cast

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import ellipsoid
from gains.result import (
    DesignInputError,
    DesignResult,
    InfeasibleDesign,
    SynthesisError,
    make_result,
)

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

DEFAULT_SOLVER = "CLARABEL"
FALLBACK_SOLVER = "SCS"
_SCS_OPTIONS = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000}

ProgressCallback = Callable[[int, int], None]
"""``progress(done, total)`` called after each point of a sweep."""


def _finite_positive(name: str, value: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DesignInputError(f"{name}={value!r}: expected a finite number > 0 ({unit})") from None
    if not (math.isfinite(v) and v > 0.0):
        raise DesignInputError(f"{name}={value!r}: expected a finite number > 0 ({unit})")
    return v


def _finite_nonnegative(name: str, value: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DesignInputError(f"{name}={value!r}: expected a finite number >= 0 ({unit})") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise DesignInputError(f"{name}={value!r}: expected a finite number >= 0 ({unit})")
    return v


def heave_disturbances(delta_ship_m_s2: float, delta_wind_m_s2: float) -> list[Array]:
    """Validated ``D_1 = -[0, Delta_1]^T`` (ship) and ``D_2 = [0, Delta_2]^T`` (wind) of eq. 10."""
    d1 = _finite_nonnegative("delta_ship_m_s2", delta_ship_m_s2, "m/s^2")
    d2 = _finite_nonnegative("delta_wind_m_s2", delta_wind_m_s2, "m/s^2")
    if d1 == 0.0 and d2 == 0.0:
        raise DesignInputError(
            "delta_ship_m_s2=0 and delta_wind_m_s2=0: expected at least one disturbance bound > 0 "
            "(m/s^2); without disturbance the minimum ellipsoid is the point e = 0"
        )
    return ellipsoid.heave_disturbances(d1, d2)


def check_disturbances(disturbances: Sequence[ArrayLike], n: int) -> list[Array]:
    """Validate a list of disturbance input matrices ``D_i`` (each ``(n,)`` or ``(n, k_i)``)."""
    if len(disturbances) == 0:
        raise DesignInputError("disturbances=[]: expected at least one disturbance matrix D_i")
    out = []
    for i, d in enumerate(disturbances):
        arr = np.asarray(d, dtype=float)
        if arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        if arr.ndim != 2 or arr.shape[0] != n:
            raise DesignInputError(f"disturbance D_{i + 1} has shape {arr.shape}: expected ({n}, k)")
        if not np.all(np.isfinite(arr)):
            raise DesignInputError(f"disturbance D_{i + 1} = {arr.ravel().tolist()}: expected finite numbers")
        out.append(arr)
    if all(np.linalg.norm(d) == 0.0 for d in out):
        raise DesignInputError("every disturbance matrix is zero: expected at least one D_i != 0")
    return out


def check_taus(taus: Sequence[float], count: int) -> tuple[float, ...]:
    """Validate the S-procedure multipliers: ``count`` finite numbers > 0 (1/s)."""
    try:
        values = tuple(float(t) for t in taus)
    except (TypeError, ValueError):
        raise DesignInputError(f"tau={taus!r}: expected {count} finite numbers > 0 (1/s)") from None
    if len(values) != count:
        raise DesignInputError(f"tau={list(values)}: expected {count} values (one per disturbance), "
                               f"got {len(values)}")
    for t in values:
        if not (math.isfinite(t) and t > 0.0):
            raise DesignInputError(f"tau={list(values)}: expected finite numbers > 0 (1/s)")
    return values


class NominalDesign:
    """The SDP of eqs. 24 and 27, built once, re-solved for new ``tau``, ``D_i`` and ``u_max``.

    Parameters
    ----------
    a, b : the plant (default the heave error system of eq. 10).
    r : the control scaling matrix ``R`` of eq. 25 (default ``I``).
    solver : cvxpy solver name, default ``"CLARABEL"``; ``fallback`` (default ``"SCS"``) is tried
        when the first solver fails or ends with an inaccurate status. ``None`` disables it.
    """

    def __init__(
        self,
        *,
        a: ArrayLike = ellipsoid.A_HEAVE,
        b: ArrayLike = ellipsoid.B_HEAVE,
        r: ArrayLike | None = None,
        solver: str = DEFAULT_SOLVER,
        fallback: str | None = FALLBACK_SOLVER,
    ):
        self.a = np.array(a, dtype=float)
        self.b = np.array(b, dtype=float)
        n, m = self.b.shape
        if self.a.shape != (n, n):
            raise DesignInputError(f"A has shape {self.a.shape} and B {self.b.shape}: expected (n, n) and (n, m)")
        self.n, self.m = n, m
        self.r = np.eye(m) if r is None else np.atleast_2d(np.array(r, dtype=float))
        if self.r.shape != (m, m) or np.any(np.linalg.eigvalsh(0.5 * (self.r + self.r.T)) <= 0):
            raise DesignInputError(f"R = {self.r.tolist()}: expected a symmetric positive definite ({m}, {m}) matrix")
        self.r_inv = np.linalg.inv(self.r)
        self.solver = solver.upper()
        self.fallback = fallback.upper() if fallback else None
        if self.solver not in cp.installed_solvers():
            raise DesignInputError(f"solver={solver!r}: expected one of the installed solvers "
                                   f"{', '.join(cp.installed_solvers())}")
        # Variables and parameters (DPP: parameters enter affinely, times variables at most).
        self._p = cp.Variable((n, n), symmetric=True, name="P")
        self._y = cp.Variable((m, n), name="Y")
        self._t = cp.Variable(name="t")
        self._tau_sum = cp.Parameter(nonneg=True, name="tau_sum")
        self._w = cp.Parameter((n, n), symmetric=True, name="W")
        self._u = cp.Parameter((m, m), symmetric=True, name="U")
        self._problem: cp.Problem | None = None
        self._min_u_problem: cp.Problem | None = None
        self._s = cp.Variable(name="s")

    # -- problem construction ---------------------------------------------------------------

    def _lmi24(self) -> cp.Expression:
        ap = self.a @ self._p + self.b @ self._y
        lmi: cp.Expression = ap + ap.T + self._tau_sum * self._p + self._w
        return lmi

    def _build(self) -> cp.Problem:
        if self._problem is None:
            cons = [
                self._lmi24() << 0,
                cp.bmat([[self._p, self._y.T], [self._y, self._u]]) >> 0,
                self._p << self._t * np.eye(self.n),
                self._p >> 0,
            ]
            self._problem = cp.Problem(cp.Minimize(self._t), cons)
            assert self._problem.is_dpp()
        return self._problem

    def _build_min_u(self) -> cp.Problem:
        if self._min_u_problem is None:
            u_block = self._s * self.r_inv if self.m > 1 else cp.reshape(self._s, (1, 1), order="C")
            cons = [
                self._lmi24() << 0,
                cp.bmat([[self._p, self._y.T], [self._y, u_block]]) >> 0,
                self._p >> 0,
            ]
            self._min_u_problem = cp.Problem(cp.Minimize(self._s), cons)
        return self._min_u_problem

    def _set(self, disturbances: Sequence[Array], taus: tuple[float, ...], scale: float) -> None:
        self._tau_sum.value = float(sum(taus))
        w = ellipsoid.disturbance_gramian([d / scale for d in disturbances], taus, self.n)
        self._w.value = 0.5 * (w + w.T)

    def _run(self, problem: cp.Problem) -> tuple[str, str]:
        """Solve with the primary solver, then the fallback; return (status, solver name)."""
        tried = []
        for name in (self.solver, self.fallback):
            if name is None or name in tried:
                continue
            tried.append(name)
            opts = _SCS_OPTIONS if name == "SCS" else {}
            try:
                problem.solve(solver=name, **opts)
            except cp.error.SolverError as exc:
                log.warning("solver %s failed: %s", name, exc)
                continue
            status = problem.status
            if status in (cp.OPTIMAL, cp.INFEASIBLE, cp.UNBOUNDED):
                return status, name
            log.warning("solver %s ended with status %s", name, status)
        return (problem.status or "solver_error"), tried[-1]

    # -- public API ---------------------------------------------------------------------------

    def _scale(self, disturbances: Sequence[Array]) -> float:
        return max(float(np.linalg.norm(d, 2)) for d in disturbances)

    def solve(
        self,
        disturbances: Sequence[ArrayLike],
        taus: Sequence[float],
        u_max: float,
        *,
        alpha: float | None = None,
    ) -> DesignResult:
        """Solve eqs. 24 + 27 for the given ``D_i``, ``tau_i`` and ``u_max`` (m/s^2).

        Returns a :class:`DesignResult` whose certificate has been re-checked in numpy; raises
        :class:`InfeasibleDesign` (with the smallest feasible ``u_max``) or
        :class:`SynthesisError` instead of returning an uncertified gain.
        """
        ds = check_disturbances(disturbances, self.n)
        tt = check_taus(taus, len(ds))
        u = _finite_positive("u_max_m_s2", u_max, "m/s^2")
        scale = self._scale(ds)
        self._set(ds, tt, scale)
        self._u.value = (u / scale) ** 2 * 0.5 * (self.r_inv + self.r_inv.T)
        problem = self._build()
        t0 = time.perf_counter()
        status, solver = self._run(problem)
        elapsed = time.perf_counter() - t0
        if status == cp.INFEASIBLE:
            u_min = self.min_feasible_u_max(ds, tt)
            raise InfeasibleDesign(
                f"design infeasible at tau={_fmt(tt)}: u_max_m_s2={u:.6g} is below the smallest "
                f"feasible {u_min:.6g} m/s^2 for these disturbance bounds (raise u_max or lower "
                f"the bounds; at equal tau it does not depend on alpha)",
                status=status, solver=solver, min_feasible_u_max_m_s2=u_min, u_max_m_s2=u, taus=tt,
            )
        if status != cp.OPTIMAL:
            raise SynthesisError(
                f"SDP of eqs. 24 and 27 not solved to optimality at tau={_fmt(tt)}, "
                f"u_max_m_s2={u:.6g}: status {status} ({solver})", status=status, solver=solver)
        p = scale**2 * np.array(self._p.value)
        p = 0.5 * (p + p.T)
        y = scale**2 * np.array(self._y.value)
        k = np.linalg.solve(p.T, y.T).T  # K = Y P^-1
        cert = ellipsoid.check_certificate(k, p, ds, tt, u_max=u, r=self.r, a=self.a, b=self.b)
        if not cert.ok:
            raise SynthesisError(
                f"solution of eqs. 24 and 27 at tau={_fmt(tt)} fails the numpy re-check: "
                f"{cert.describe_failure()} ({solver})", status="certificate_failed", solver=solver)
        return make_result(
            k, p, float(np.linalg.eigvalsh(p)[-1]), tt, alpha=alpha, u_max=u, status=status,
            solver=solver, certificate=cert, a=self.a, b=self.b, objective="lambda_max",
            solve_time_s=elapsed,
        )

    def min_feasible_u_max(self, disturbances: Sequence[ArrayLike], taus: Sequence[float]) -> float:
        """Smallest ``u_max`` (m/s^2) for which eqs. 24 + 27 are feasible at these ``tau_i``.

        The SDP ``minimise s`` subject to eq. 24 and ``[[P, Y^T], [Y, s R^-1]] >= 0`` gives
        ``u_min = sqrt(s*)``. It scales linearly with the disturbances (Section III.A.1).
        """
        ds = check_disturbances(disturbances, self.n)
        tt = check_taus(taus, len(ds))
        scale = self._scale(ds)
        self._set(ds, tt, scale)
        problem = self._build_min_u()
        status, solver = self._run(problem)
        if status != cp.OPTIMAL:
            raise SynthesisError(f"smallest feasible u_max not found at tau={_fmt(tt)}: status {status} ({solver})",
                                 status=status, solver=solver)
        # status OPTIMAL: the variable has a value
        return scale * math.sqrt(max(float(cast("NDArray[np.float64]", self._s.value)), 0.0))


def _fmt(values: Iterable[float]) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def design_heave(
    alpha: float = 2.0,
    *,
    delta_ship_m_s2: float,
    delta_wind_m_s2: float,
    u_max_m_s2: float,
    taus: Sequence[float] | None = None,
    design: NominalDesign | None = None,
) -> DesignResult:
    """The paper's heave design: eqs. 24 + 27 with ``tau_2 = tau_3 = alpha`` (or given ``taus``)."""
    ds = heave_disturbances(delta_ship_m_s2, delta_wind_m_s2)
    a = _finite_positive("alpha", alpha, "1/s")
    tt = (a, a) if taus is None else check_taus(taus, 2)
    return (design or NominalDesign()).solve(ds, tt, u_max_m_s2, alpha=a if taus is None else None)


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: the design, or the reason it has none (infeasible, not optimal)."""

    taus: tuple[float, ...]
    result: DesignResult | None
    error: str | None = None

    @property
    def alpha(self) -> float:
        return self.taus[0]


def sweep_taus(
    tau_sets: Iterable[Sequence[float]],
    disturbances: Sequence[ArrayLike],
    u_max: float,
    *,
    design: NominalDesign | None = None,
    equal_alpha: bool = False,
    progress: ProgressCallback | None = None,
) -> list[SweepPoint]:
    """Solve eqs. 24 + 27 for each set of independent ``tau_i``, re-using one built problem.

    Points without a certified design carry the error's one-line message instead of a result.
    """
    design = design or NominalDesign()
    sets = [tuple(float(x) for x in s) for s in tau_sets]
    out: list[SweepPoint] = []
    for i, tt in enumerate(sets):
        try:
            res = design.solve(disturbances, tt, u_max, alpha=tt[0] if equal_alpha else None)
            out.append(SweepPoint(tt, res))
        except SynthesisError as exc:
            out.append(SweepPoint(tt, None, str(exc)))
        if progress is not None:
            progress(i + 1, len(sets))
    return out


def sweep_alpha(
    alphas: Iterable[float],
    disturbances: Sequence[ArrayLike],
    u_max: float,
    *,
    design: NominalDesign | None = None,
    progress: ProgressCallback | None = None,
) -> list[SweepPoint]:
    """The paper's Fig. 2 sweep: eqs. 24 + 27 with every ``tau_i = alpha``."""
    design = design or NominalDesign()
    ds = check_disturbances(disturbances, design.n)
    sets = []
    for a in alphas:
        sets.append((_finite_positive("alpha", a, "1/s"),) * len(ds))
    return sweep_taus(sets, ds, u_max, design=design, equal_alpha=True, progress=progress)


def parse_sweep(spec: str) -> Array:
    """``"A0:A1:N"`` -> ``N`` values of alpha from ``A0`` to ``A1`` inclusive (``0 < A0 <= A1``)."""
    parts = str(spec).split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        a0, a1, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise DesignInputError(f"sweep={spec!r}: expected A0:A1:N, e.g. 0.2:6:200") from None
    if not (math.isfinite(a0) and math.isfinite(a1) and 0.0 < a0 <= a1 and n >= 1):
        raise DesignInputError(f"sweep={spec!r}: expected 0 < A0 <= A1 and N >= 1 (alpha in 1/s)")
    if n == 1 and a0 != a1:
        raise DesignInputError(f"sweep={spec!r}: N=1 needs A0 == A1")
    return np.linspace(a0, a1, n)
