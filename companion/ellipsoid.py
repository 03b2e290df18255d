"""Invariant ellipsoids of the heave error system: values, attraction time, certificate re-check.

numpy only: this module is shared by the gain-file loader of the runtime
(:mod:`companion.gainfile`) and by the design side (:mod:`gains`), which re-checks every
certificate it produces with exactly the same code the companion uses when it loads a file.

The plant (paper eq. 10) is the error double integrator

    e_dot = A e + B u_eq + D_1 w_s + D_2 w_d,   A = [[0, 1], [0, 0]],  B = [0, 1]^T,
    D_1 = -[0, Delta_1]^T (ship heave acceleration), D_2 = [0, Delta_2]^T (wind),

with ``|w_s|, |w_d| <= 1`` and the feedback ``u_eq = K e`` (eq. 11), so that
``e_dot = (A + B K) e + sum_i D_i w_i`` (eq. 12). With measurement noise ``n = E w_n``,
``|w_n|_2 <= 1``, and ``u_eq = K (e + n)`` the noise enters as one more disturbance with the
input matrix ``B K E`` (eq. 30).

Conventions
-----------
The ellipsoid is ``{e : e^T P^-1 e <= 1}`` with the *shape* matrix ``P`` (the variable of the
SDPs, eqs. 21-27), and ``V(e) = e^T P^-1 e`` (eq. 13 with ``Q = P^-1``). ``sqrt(P[i, i])`` is
the largest ``|e_i|`` on the ellipsoid.

The invariance certificate (eq. 23, and its Section III.B form with the noise term) is

    M = A_cl P + P A_cl^T + (sum_i tau_i) P + sum_i (1 / tau_i) D_i D_i^T  <= 0,

which by the S-procedure of eqs. 15-19 (with ``tau_1 = sum_i tau_i``) gives
``V_dot <= -tau_1 (V - 1)`` for every admissible disturbance: ``V >= 1`` implies ``V_dot <= 0``.
The control bound (eq. 27) is ``[[P, (K P)^T], [K P, u_max^2 R^-1]] >= 0``, i.e.
``K P K^T <= u_max^2 R^-1``, so ``|K e|_R <= u_max`` on the ellipsoid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

A_HEAVE: Array = np.array([[0.0, 1.0], [0.0, 0.0]])
"""State matrix ``A`` of the heave error system (eq. 10); state ``e = (e_1, e_2)`` in (m, m/s)."""
A_HEAVE.flags.writeable = False

B_HEAVE: Array = np.array([[0.0], [1.0]])
"""Input matrix ``B`` of eq. 10: ``u_eq`` in m/s^2 enters the velocity error."""
B_HEAVE.flags.writeable = False

DEFAULT_RTOL: float = 1e-6
"""Relative tolerance of the numpy certificate re-check: the largest eigenvalue of an LMI that
must be ``<= 0`` may exceed zero by at most ``DEFAULT_RTOL`` times the size of its terms."""


def heave_disturbances(delta_ship_m_s2: float, delta_wind_m_s2: float) -> list[Array]:
    """The disturbance matrices of eq. 10: ``D_1 = -[0, Delta_1]^T``, ``D_2 = [0, Delta_2]^T``."""
    return [
        np.array([[0.0], [-float(delta_ship_m_s2)]]),
        np.array([[0.0], [float(delta_wind_m_s2)]]),
    ]


def noise_input_matrix(k: ArrayLike, noise_bound: ArrayLike, b: ArrayLike = B_HEAVE) -> Array:
    """The noise input matrix ``B K E`` of eq. 30 (``E = diag(noise_bound)``), shape ``(n, n_e)``."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    e = np.diag(np.asarray(noise_bound, dtype=float).ravel())
    out: Array = np.asarray(b, dtype=float) @ k2 @ e
    return out


def closed_loop(k: ArrayLike, a: ArrayLike = A_HEAVE, b: ArrayLike = B_HEAVE) -> Array:
    """``A + B K`` of eq. 12."""
    out: Array = np.asarray(a, dtype=float) + np.asarray(b, dtype=float) @ np.atleast_2d(np.asarray(k, dtype=float))
    return out


def spectral_abscissa(m: ArrayLike) -> float:
    """Largest real part of the eigenvalues of ``m`` (``< 0``: Hurwitz)."""
    return float(np.max(np.linalg.eigvals(np.asarray(m, dtype=float)).real))


def is_stabilising(k: ArrayLike, a: ArrayLike = A_HEAVE, b: ArrayLike = B_HEAVE) -> bool:
    """True if ``A + B K`` is Hurwitz (every eigenvalue has a negative real part)."""
    return spectral_abscissa(closed_loop(k, a, b)) < 0.0


def lyapunov_value(p: ArrayLike, e: ArrayLike) -> Array:
    """``V = e^T P^-1 e`` (eq. 13 with ``Q = P^-1``) for errors ``e`` of shape ``(..., n)``."""
    p = np.asarray(p, dtype=float)
    e = np.asarray(e, dtype=float)
    q = np.linalg.inv(p)
    out: Array = np.einsum("...i,ij,...j->...", e, q, e)
    return out


def attraction_time_s(p: ArrayLike, e0: ArrayLike, rate_1_s: float, sigma: float = 1.05) -> Array:
    """Bound on the time for ``e0`` to enter ``{V < sigma}`` (eq. 28).

    ``V_dot <= -rate (V - 1)`` gives ``V(t) - 1 <= (V_0 - 1) exp(-rate t)``, hence

        T_{sigma,P} <= (1 / rate) ln((V_0 - 1) / (sigma - 1)),   V_0 = e0^T P^-1 e0 > sigma.

    The certified rate is ``tau_1 = sum_i tau_i`` of the certificate; the paper's eq. 28 writes
    ``1 / alpha`` (with ``tau_2 = tau_3 = alpha`` the certified rate is ``2 alpha``, so eq. 28 as
    printed is the same bound, twice as conservative). Zero where ``V_0 <= sigma``.
    ``e0`` may carry leading batch dimensions.
    """
    if not sigma > 1.0:
        raise ValueError(f"sigma={sigma!r} must be > 1 (typically 1.05)")
    if not rate_1_s > 0.0:
        raise ValueError(f"rate_1_s={rate_1_s!r} must be > 0 (1/s)")
    v0 = lyapunov_value(p, e0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.log((v0 - 1.0) / (sigma - 1.0)) / rate_1_s
    return np.where(v0 > sigma, t, 0.0)


def _as_columns(d: ArrayLike, n: int) -> Array:
    d = np.asarray(d, dtype=float)
    if d.ndim == 1:
        d = d.reshape(n, 1)
    return d


def disturbance_gramian(disturbances: Sequence[ArrayLike], taus: Sequence[float], n: int = 2) -> Array:
    """``W = sum_i (1 / tau_i) D_i D_i^T``: the disturbance term of eqs. 21-24 and III.B."""
    if len(disturbances) != len(taus):
        raise ValueError(f"{len(disturbances)} disturbances but {len(taus)} tau values")
    w = np.zeros((n, n))
    for d, tau in zip(disturbances, taus, strict=True):
        if not tau > 0.0:
            raise ValueError(f"tau={tau!r} must be > 0")
        dc = _as_columns(d, n)
        w += dc @ dc.T / float(tau)
    return w


def invariance_lmi(
    a_cl: ArrayLike, p: ArrayLike, disturbances: Sequence[ArrayLike], taus: Sequence[float]
) -> Array:
    """The matrix of eq. 23 (Section III.B with the noise column among ``disturbances``):

        M = A_cl P + P A_cl^T + (sum_i tau_i) P + sum_i (1 / tau_i) D_i D_i^T,

    which must be negative semidefinite for ``{e^T P^-1 e <= 1}`` to be invariant.
    """
    a_cl = np.asarray(a_cl, dtype=float)
    p = np.asarray(p, dtype=float)
    ap = a_cl @ p
    out: Array = ap + ap.T + float(sum(taus)) * p + disturbance_gramian(disturbances, taus, p.shape[0])
    return out


def invariance_lmi_scale(
    a_cl: ArrayLike, p: ArrayLike, disturbances: Sequence[ArrayLike], taus: Sequence[float]
) -> float:
    """Size of the terms of :func:`invariance_lmi` (spectral norms), for a relative tolerance."""
    a_cl = np.asarray(a_cl, dtype=float)
    p = np.asarray(p, dtype=float)
    return float(
        2.0 * np.linalg.norm(a_cl @ p, 2)
        + float(sum(taus)) * np.linalg.norm(p, 2)
        + np.linalg.norm(disturbance_gramian(disturbances, taus, p.shape[0]), 2)
    )


def control_bound_lmi(p: ArrayLike, k: ArrayLike, u_max: float, r: ArrayLike | None = None) -> Array:
    """The matrix of eq. 27, ``[[P, (K P)^T], [K P, u_max^2 R^-1]]``, which must be ``>= 0``."""
    p = np.asarray(p, dtype=float)
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    m = k2.shape[0]
    r_inv = np.eye(m) if r is None else np.linalg.inv(np.atleast_2d(np.asarray(r, dtype=float)))
    y = k2 @ p
    return np.block([[p, y.T], [y, float(u_max) ** 2 * r_inv]])


def lyapunov_minimal_p(a_cl: ArrayLike, w: ArrayLike, beta: float) -> Array:
    """The smallest ``P`` (Loewner order) with ``A_cl P + P A_cl^T + beta P + W <= 0``.

    With ``F = A_cl + (beta / 2) I`` Hurwitz, the Lyapunov equation ``F P + P F^T + W = 0`` has
    the unique solution ``P* = int_0^inf e^{F t} W e^{F^T t} dt >= 0``, and every feasible
    ``P`` satisfies ``F (P - P*) + (P - P*) F^T <= 0``, hence ``P >= P*``. So for a fixed gain
    the LMI of Section III.B (and eq. 23) is solved exactly by ``P*``: it minimises
    ``lambda_max(P)``, ``P[1, 1]`` and every other monotone size at once. Solved here by the
    Kronecker form ``(I (x) F + F (x) I) vec(P) = -vec(W)`` (small ``n``).

    Raises ``ValueError`` if ``F`` is not Hurwitz (``beta / 2 >= -spectral_abscissa(A_cl)``):
    then no ``P > 0`` satisfies the LMI.
    """
    a_cl = np.asarray(a_cl, dtype=float)
    n = a_cl.shape[0]
    f = a_cl + 0.5 * float(beta) * np.eye(n)
    if spectral_abscissa(f) >= 0.0:
        raise ValueError(
            f"no invariant ellipsoid: sum of tau = {beta:.6g} must be below "
            f"{-2.0 * spectral_abscissa(a_cl):.6g} = -2 max Re eig(A + B K)"
        )
    eye = np.eye(n)
    lhs = np.kron(eye, f) + np.kron(f, eye)
    vec = np.linalg.solve(lhs, -np.asarray(w, dtype=float).reshape(-1, order="F"))
    p = vec.reshape(n, n, order="F")
    out: Array = 0.5 * (p + p.T)
    return out


def component_bounds(p: ArrayLike) -> Array:
    """Largest ``|e_i|`` on ``{e^T P^-1 e <= 1}``: ``sqrt(P[i, i])`` (m, m/s for the heave state)."""
    return np.sqrt(np.diag(np.asarray(p, dtype=float)))


@dataclass(frozen=True)
class CertificateCheck:
    """Result of re-checking one invariant-ellipsoid certificate in numpy.

    ``residuals`` maps each condition to its signed residual, which must be ``<= tolerance``
    for the condition to hold: the largest eigenvalue of the invariance LMI (eq. 23 / III.B),
    minus the smallest eigenvalue of the control-bound block (eq. 27), minus the smallest
    eigenvalue of ``P`` relative to its largest, and the asymmetry of ``P``.
    """

    residuals: dict[str, float]
    tolerances: dict[str, float] = field(default_factory=dict)

    @property
    def failures(self) -> list[str]:
        """Names of the conditions that do not hold."""
        return [k for k, v in self.residuals.items() if not v <= self.tolerances.get(k, 0.0)]

    @property
    def ok(self) -> bool:
        return not self.failures

    def describe_failure(self) -> str:
        """One line naming the first failed condition and its residual against its tolerance."""
        if self.ok:
            return "certificate holds"
        name = self.failures[0]
        return (f"{name} residual {self.residuals[name]:.3g} exceeds its tolerance "
                f"{self.tolerances.get(name, 0.0):.3g}")


def check_certificate(
    k: ArrayLike,
    p: ArrayLike,
    disturbances: Sequence[ArrayLike],
    taus: Sequence[float],
    *,
    u_max: float | None = None,
    r: ArrayLike | None = None,
    a: ArrayLike = A_HEAVE,
    b: ArrayLike = B_HEAVE,
    rtol: float = DEFAULT_RTOL,
) -> CertificateCheck:
    """Re-check in numpy that ``P`` certifies the invariance of ``{e^T P^-1 e <= 1}``.

    Conditions: ``P`` symmetric and positive definite; ``lambda_max(M) <= rtol * scale`` for the
    invariance LMI ``M`` of :func:`invariance_lmi` (eq. 23, or Section III.B when the noise
    column ``B K E`` is one of ``disturbances``); and, if ``u_max`` is given, the control bound
    of eq. 27 ``lambda_min([[P, (KP)^T], [KP, u_max^2 R^-1]]) >= -rtol * scale``.
    """
    p = np.asarray(p, dtype=float)
    residuals: dict[str, float] = {}
    tolerances: dict[str, float] = {}
    pn = float(np.linalg.norm(p, 2)) if np.all(np.isfinite(p)) else math.inf
    residuals["P symmetric"] = float(np.max(np.abs(p - p.T))) if math.isfinite(pn) else math.inf
    tolerances["P symmetric"] = rtol * pn
    if not math.isfinite(pn):
        return CertificateCheck(residuals, tolerances)
    eig_p = np.linalg.eigvalsh(0.5 * (p + p.T))
    residuals["P positive definite"] = -float(eig_p[0]) / max(float(eig_p[-1]), 1e-300)
    tolerances["P positive definite"] = -1e-12  # lambda_min / lambda_max must exceed 1e-12
    a_cl = closed_loop(k, a, b)
    m = invariance_lmi(a_cl, p, disturbances, taus)
    residuals["invariance LMI"] = float(np.max(np.linalg.eigvalsh(0.5 * (m + m.T))))
    tolerances["invariance LMI"] = rtol * invariance_lmi_scale(a_cl, p, disturbances, taus)
    if u_max is not None:
        c = control_bound_lmi(p, k, u_max, r)
        residuals["control bound LMI"] = -float(np.min(np.linalg.eigvalsh(0.5 * (c + c.T))))
        tolerances["control bound LMI"] = rtol * float(np.linalg.norm(c, 2))
    return CertificateCheck(residuals, tolerances)


# -- the augmented (integral-action) heave error system ---------------------------------------
#
# With the integrator ``z_dot = e_1`` of the measured height error and the feedback
# ``u_eq = K_1 e_1 + K_2 e_2 + K_3 z``, a constant vertical specific-force offset ``d`` (a wrong
# hover thrust, payload, battery sag) moves the equilibrium to ``e = 0``, ``z* = -d / K_3``. In
# the shifted state ``x = (e_1, e_2, z - z*)`` the loop is again linear with the same bounded
# disturbances (``d`` is absorbed by the shift):
#
#     x_dot = (A_a + B_a K) x + sum_i D_ai w_i,   A_a = [[0, 1, 0], [0, 0, 0], [1, 0, 0]],
#     B_a = [0, 1, 0]^T,  D_ai = [D_i; 0],
#
# so every certificate above applies with ``(A_a, B_a)``. The measurement noise enters both the
# feedback and the integrator: ``N = B_a K_12 E + [0; 0; 1] [E_1, 0]`` (E = diag(E_1, E_2)).

A_AUG: Array = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
"""State matrix of the augmented heave error system ``x = (e_1, e_2, z - z*)`` (m, m/s, m s)."""
A_AUG.flags.writeable = False

B_AUG: Array = np.array([[0.0], [1.0], [0.0]])
"""Input matrix of the augmented system (``u_eq`` in m/s^2 enters the velocity error)."""
B_AUG.flags.writeable = False


def augmented_disturbances(delta_ship_m_s2: float, delta_wind_m_s2: float) -> list[Array]:
    """``D_a1 = [0, -Delta_1, 0]^T``, ``D_a2 = [0, Delta_2, 0]^T`` (the integrator sees no
    disturbance directly: it integrates the height error)."""
    return [np.vstack([d, [[0.0]]]) for d in heave_disturbances(delta_ship_m_s2, delta_wind_m_s2)]


def augmented_noise_input_matrix(k: ArrayLike, noise_bound: ArrayLike) -> Array:
    """Noise input ``N`` (3, 2) of the augmented loop with ``u_eq = K (x + [n; 0])`` and
    ``z_dot = e_1 + n_1``, ``n = E w_n``, ``|w_n|_2 <= 1``: ``B_a K_12 E + e_3 [E_1, 0]``."""
    k3 = np.asarray(k, dtype=float).ravel()
    e = np.asarray(noise_bound, dtype=float).ravel()
    out: Array = np.zeros((3, 2))
    out[1, 0] = k3[0] * e[0]
    out[1, 1] = k3[1] * e[1]
    out[2, 0] = e[0]
    return out


def project(p: ArrayLike, n: int = 2) -> Array:
    """Shape matrix of the projection of ``{x : x^T P^-1 x <= 1}`` onto its first ``n``
    coordinates: the leading ``n x n`` block of ``P`` (the largest ``|e_i|`` over the ellipsoid is
    ``sqrt(P[i, i])`` either way). For the augmented ellipsoid, the certified set of the heave
    error ``(e_1, e_2)`` whatever the (unmeasurable) integrator offset ``z - z*``."""
    block: Array = np.array(np.asarray(p, dtype=float)[:n, :n])
    out: Array = 0.5 * (block + block.T)
    return out
