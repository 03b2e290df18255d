"""Results and typed errors of the gain synthesis (no cvxpy here).

A design function either returns a result whose certificate has been re-checked in numpy
(:func:`companion.ellipsoid.check_certificate`) or raises:

* :class:`DesignInputError` (a :class:`companion.errors.ConfigError`, hence a ``ValueError``):
  a malformed input, with a one-line message naming the value and its valid range;
* :class:`SynthesisError` (``RuntimeError``): the SDP was not solved to optimality, or its
  solution does not pass the numpy re-check; never a gain;
* :class:`InfeasibleDesign` (a :class:`SynthesisError`): no invariant ellipsoid exists for the
  inputs, with the reason (for example the smallest ``u_max`` that is feasible).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion import ellipsoid
from companion.errors import ConfigError

Array = NDArray[np.float64]


class DesignInputError(ConfigError):
    """A design input is malformed or out of range (one line: the value and its valid range)."""


class SynthesisError(RuntimeError):
    """The synthesis did not produce a certified optimum; no gain is returned."""

    def __init__(self, message: str, *, status: str | None = None, solver: str | None = None):
        super().__init__(message)
        self.status = status
        self.solver = solver


class InfeasibleDesign(SynthesisError):
    """No invariant ellipsoid satisfies the constraints for these inputs.

    ``min_feasible_u_max_m_s2`` is the smallest ``u_max`` for which the design is feasible at
    the same ``tau`` values and disturbance bounds (``None`` if not computed): by the preserved
    optimality of Section III.A.1 it scales linearly with the disturbance bounds.
    """

    def __init__(
        self,
        message: str,
        *,
        status: str | None = None,
        solver: str | None = None,
        min_feasible_u_max_m_s2: float | None = None,
        u_max_m_s2: float | None = None,
        taus: tuple[float, ...] | None = None,
    ):
        super().__init__(message, status=status, solver=solver)
        self.min_feasible_u_max_m_s2 = min_feasible_u_max_m_s2
        self.u_max_m_s2 = u_max_m_s2
        self.taus = taus


def _ro(a: Any) -> Array:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True)
class DesignResult:
    """A certified state-feedback design (eqs. 24 and 27, or an analysis of a fixed gain).

    Attributes
    ----------
    k : (m, n) gain of ``u_eq = K e`` (eq. 11); :attr:`k_row` is its first row.
    p : (n, n) shape matrix of the invariant ellipsoid ``{e^T P^-1 e <= 1}``.
    t : the objective value (``lambda_max(P)`` for the paper's objective ``P <= t I``).
    taus : the S-procedure multipliers ``tau_i`` (one per disturbance column block).
    alpha : the paper's ``alpha`` when ``tau_2 = tau_3 = alpha``, else ``None``.
    u_max : the control bound of eq. 27 (m/s^2), or ``None`` for an analysis without it.
    status, solver : solver status (always ``"optimal"`` here) and the solver's name.
    closed_loop_eigenvalues : eigenvalues of ``A + B K``.
    certificate : the numpy re-check of the certificate at the solution.
    objective : name of what was minimised.
    """

    k: Array
    p: Array
    t: float
    taus: tuple[float, ...]
    alpha: float | None
    u_max: float | None
    status: str
    solver: str
    closed_loop_eigenvalues: NDArray[np.inexact[Any]]
    certificate: ellipsoid.CertificateCheck
    objective: str = "lambda_max"
    solve_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def k_row(self) -> Array:
        """The gain as a 1-D array (single-input plant): ``(K_1, K_2)``."""
        row: Array = np.asarray(self.k)[0]
        return row

    @property
    def lambda_max(self) -> float:
        """``lambda_1(P)``, the paper's size of the ellipsoid (Fig. 2b)."""
        return float(np.linalg.eigvalsh(self.p)[-1])

    @property
    def decay_rate_1_s(self) -> float:
        """Certified rate ``tau_1 = sum_i tau_i`` of ``V_dot <= -tau_1 (V - 1)``."""
        return float(sum(self.taus))

    @property
    def bounds(self) -> Array:
        """Largest ``|e_1|`` (m) and ``|e_2|`` (m/s) on the ellipsoid: ``sqrt(diag P)``."""
        return ellipsoid.component_bounds(self.p)

    def attraction_time_s(self, e0: Any, sigma: float = 1.05) -> Array:
        """Eq. 28: time bound for ``e0`` to enter ``{V < sigma}``, at the certified rate."""
        return ellipsoid.attraction_time_s(self.p, e0, self.decay_rate_1_s, sigma)


def make_result(
    k: Any,
    p: Any,
    t: float,
    taus: tuple[float, ...],
    *,
    alpha: float | None,
    u_max: float | None,
    status: str,
    solver: str,
    certificate: ellipsoid.CertificateCheck,
    a: Any = ellipsoid.A_HEAVE,
    b: Any = ellipsoid.B_HEAVE,
    objective: str = "lambda_max",
    solve_time_s: float = 0.0,
    extra: dict[str, Any] | None = None,
) -> DesignResult:
    """Build a :class:`DesignResult` with read-only arrays and its closed-loop eigenvalues."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    eig = np.linalg.eigvals(ellipsoid.closed_loop(k2, a, b))
    eig = eig[np.argsort(eig.real)]
    eig.flags.writeable = False
    return DesignResult(
        k=_ro(k2), p=_ro(p), t=float(t), taus=tuple(float(x) for x in taus), alpha=alpha,
        u_max=u_max, status=status, solver=solver, closed_loop_eigenvalues=eig,
        certificate=certificate, objective=objective, solve_time_s=solve_time_s,
        extra=dict(extra or {}),
    )
