"""The certificate of the heave loop with the relative-state estimator inside (issue 14 item 2).

The flown loop (``relative_estimator: true``) is the discrete-time system ``x' = F x + G w`` of
:mod:`companion.estimator_loop`: the true heave error, the integrator (schema 2), the vertical
channel's and the deck filter's estimation errors, driven by the four bounded inputs (deck heave
acceleration, vehicle acceleration, deck height noise, deck rate noise; ``|w_m| <= 1`` each). Its
invariant ellipsoid ``{x' P^-1 x <= 1}`` is the solution of the discrete-time S-procedure LMI

    [[lam P, 0, P F'], [0, diag(tau), G'], [F P, G, P]] >= 0,   lam + sum(tau) <= 1,

linear in ``(P, tau)`` for a fixed ``lam`` (a line search over ``lam`` in ``(0, 1)``, golden section
on ``-log(1 - lam)`` after a coarse grid). The objective is the size of the projection on the
true heave error ``e`` against a reference shape ``R`` (the gain file's ``P_noise``):
``P[:2, :2] <= t R``, ``t`` minimised, so ``t <= 1`` says the file's own certified set holds with the
estimator in the loop; whatever ``t``, ``P[:2, :2]`` itself is the certified set of ``e`` (its bounds
``sqrt(P[i, i])``), and ``M P M'`` that of the estimate the monitor sees.

The companion re-checks the stored ``P``, ``lam``, ``tau`` in numpy
(:func:`companion.estimator_loop.check_loop_certificate`) against the loop it rebuilds from the
profile's estimator models: the certificate is of what is flown.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import estimator_loop as el
from gains.design import DEFAULT_SOLVER, FALLBACK_SOLVER
from gains.result import SynthesisError

log = logging.getLogger(__name__)

Array = NDArray[np.float64]

MARGIN = 1e-3
"""The shape matrix is grown by this fraction after the solve: the solver's tolerance."""


@dataclass(frozen=True)
class LoopCertificate:
    """An invariant ellipsoid of the flown loop (module notes)."""

    p: Array
    """``(n, n)`` shape matrix of the loop state."""
    lam: float
    taus: tuple[float, float, float, float]
    ratio: float
    """``t``: ``P[:2, :2] <= t R`` (``<= 1``: inside the reference)."""
    p_error: Array
    """``P[:2, :2]``: the certified set of the true heave error."""
    p_estimate: Array
    """``M P M'``: the certified set of the estimated heave error (what the monitor sees)."""
    solver: str


class LoopSDP:
    """The LMI of the module notes for one loop (cvxpy, ``lam`` a parameter)."""

    def __init__(self, loop: el.LoopMatrices, reference: ArrayLike, solver: str = DEFAULT_SOLVER,
                 fallback: str | None = FALLBACK_SOLVER) -> None:
        self.loop = loop
        n, m = loop.n, el.N_INPUTS
        # a diagonal state scaling (a congruence) from the steady-state Gramian, for conditioning
        s = self._scales(loop)
        self.scale = s
        f = np.diag(1.0 / s) @ loop.f @ np.diag(s)
        g = np.diag(1.0 / s) @ loop.g
        r = np.asarray(reference, dtype=float)
        r_s = np.diag(1.0 / s[:2]) @ r @ np.diag(1.0 / s[:2])
        self.solvers = [x for x in dict.fromkeys([solver.upper(), (fallback or solver).upper()])]
        self._p = cp.Variable((n, n), symmetric=True)
        self._tau = cp.Variable(m, nonneg=True)
        self._t = cp.Variable()
        self._lam = cp.Parameter(nonneg=True)
        fp = f @ self._p
        z = np.zeros((n, m))
        lmi = cp.bmat([[self._lam * self._p, z, fp.T], [z.T, cp.diag(self._tau), g.T], [fp, g, self._p]])
        cons = [0.5 * (lmi + lmi.T) >> 0, self._lam + cp.sum(self._tau) <= 1.0,
                self._p[:2, :2] << self._t * (0.5 * (r_s + r_s.T)), self._p >> 1e-9 * np.eye(n)]
        self._problem = cp.Problem(cp.Minimize(self._t), cons)

    @staticmethod
    def _scales(loop: el.LoopMatrices) -> Array:
        x = np.zeros((loop.n, loop.n))
        a = loop.g @ loop.g.T
        for _ in range(4000):  # sum of F^k G G' F'^k (the white-input covariance), enough to converge
            x = loop.f @ x @ loop.f.T + a
        return np.sqrt(np.maximum(np.diag(x), 1e-12 * max(float(np.max(np.diag(x))), 1e-300)))

    def solve_at(self, lam: float) -> float:
        """``t`` at a fixed ``lam`` (inf: infeasible or not solved)."""
        self._lam.value = float(lam)
        for name in self.solvers:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    self._problem.solve(solver=name)
            except cp.error.SolverError as exc:
                log.debug("solver %s failed at lam=%g: %s", name, lam, exc)
                continue
            if self._problem.status == cp.OPTIMAL:
                self.solver_used = name
                return float(np.asarray(self._t.value))
            if self._problem.status == cp.INFEASIBLE:
                return math.inf
        return math.inf

    def _unscaled(self) -> tuple[Array, Array]:
        s = self.scale
        p = np.diag(s) @ np.asarray(self._p.value) @ np.diag(s)
        return 0.5 * (p + p.T), np.maximum(np.asarray(self._tau.value, dtype=float), 0.0)


def certify_loop(loop: el.LoopMatrices, reference: ArrayLike, *, solver: str = DEFAULT_SOLVER) -> LoopCertificate:
    """The smallest (against ``reference``) invariant ellipsoid of ``loop`` over ``lam``, re-checked
    in numpy; :class:`gains.result.SynthesisError` if none is found (the loop is not stable, or the
    solver fails)."""
    rho = float(np.max(np.abs(np.linalg.eigvals(loop.f))))
    if not rho < 1.0:
        raise SynthesisError(f"the loop with the estimator is not stable (spectral radius {rho:.6g})",
                             status="unstable", solver="numpy")
    sdp = LoopSDP(loop, reference, solver=solver)
    # lam = 1 - beta: beta from (1 - rho^2) / 100 to 1 - rho^2 ... 0.9 (log grid), then golden section
    lo_b = max((1.0 - rho * rho) * 1e-3, 1e-7)
    grid = np.geomspace(lo_b, 0.9, 18)
    vals = [sdp.solve_at(1.0 - b) for b in grid]
    j = int(np.argmin(vals))
    if not math.isfinite(vals[j]):
        raise SynthesisError("no invariant ellipsoid of the loop with the estimator was found "
                             f"(spectral radius {rho:.6g})", status="infeasible", solver=sdp.solvers[0])
    a = math.log(grid[max(j - 1, 0)])
    b = math.log(grid[min(j + 1, len(grid) - 1)])
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - gr * (b - a), a + gr * (b - a)
    fc, fd = sdp.solve_at(1.0 - math.exp(c)), sdp.solve_at(1.0 - math.exp(d))
    for _ in range(14):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - gr * (b - a)
            fc = sdp.solve_at(1.0 - math.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + gr * (b - a)
            fd = sdp.solve_at(1.0 - math.exp(d))
    candidates = [(vals[j], float(grid[j])), (fc, math.exp(c)), (fd, math.exp(d))]
    best_t, best_b = min(candidates)
    lam = 1.0 - best_b
    sdp.solve_at(lam)
    p, tau = sdp._unscaled()
    # numpy re-check; a solver's last digits can leave a tiny violation: grow P by the smallest
    # factor that restores the strict inequality (the tau do not change; lam + sum(tau) <= 1 kept)
    taus = tuple(float(x) for x in tau)
    sum_ok = lam + sum(taus) <= 1.0
    if not sum_ok:
        k = (1.0 - lam) / sum(taus)
        taus = tuple(x * k for x in taus)
    chk = el.check_loop_certificate(loop, p, lam, taus)
    grow = 1.0
    while not chk.ok and grow < 1.1:
        grow *= 1.0 + 1e-4
        chk = el.check_loop_certificate(loop, p * grow, lam, taus)
    if not chk.ok:
        raise SynthesisError(f"the loop certificate fails the numpy re-check: {chk.why}",
                             status="certificate_failed", solver=getattr(sdp, "solver_used", sdp.solvers[0]))
    # a margin for the solver's tolerance (1e-3 of the shape; with the same lam, tau the LMI holds
    # for c P, c >= 1: [F G]' (c P)^-1 [F G] <= diag(lam (c P)^-1, tau / c) <= diag(lam (c P)^-1, tau))
    p = p * grow * (1.0 + MARGIN)
    if not el.check_loop_certificate(loop, p, lam, taus).ok:  # pragma: no cover - implied by the algebra above
        raise SynthesisError("the loop certificate fails the numpy re-check after the margin",
                             status="certificate_failed", solver=getattr(sdp, "solver_used", sdp.solvers[0]))
    r = np.asarray(reference, dtype=float)
    pe = p[:2, :2]
    ratio = float(np.max(np.linalg.eigvals(np.linalg.solve(r, pe)).real))
    return LoopCertificate(p=p, lam=float(lam), taus=taus, ratio=ratio, p_error=pe,  # type: ignore[arg-type]
                           p_estimate=el.estimate_projection(loop, p), solver=getattr(sdp, "solver_used", sdp.solvers[0]))


__all__ = ["LoopCertificate", "LoopSDP", "certify_loop"]
