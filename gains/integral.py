"""Beyond the paper: the invariant-ellipsoid design of the heave law with integral action.

The augmented error system (:mod:`companion.ellipsoid`, ``A_AUG``, ``B_AUG``): ``x = (e_1, e_2,
z - z*)`` with the integrator ``z_dot = e_1`` and ``u_eq = K_1 e_1 + K_2 e_2 + K_3 z``; a constant
vertical specific-force offset ``d`` (a hover thrust wrong by a fixed fraction, payload, battery
sag) only shifts the equilibrium of ``z`` to ``z* = -d / K_3``, so the shifted loop is the paper's
eq. 12 with a third state and the same bounded disturbances. The design is the paper's SDP
(eqs. 24 and 27) on that system, with three changes that make it fly as sampled:

1. **Objective**: minimise ``t`` with ``P[:2, :2] <= t I``: the projection of the ellipsoid onto
   the heave error ``(e_1, e_2)`` (what the touchdown bounds and the monitor use); the integrator
   coordinate is left free (its size is in m s and says nothing about the landing).
2. **Bandwidth limit from the control rate and the command delay**: every closed-loop
   eigenvalue inside the disk ``|lambda| <= r`` (the LMI region of Chilali and Gahinet,
   ``[[-r P, A P + B Y], [(A P + B Y)^T, -r P]] <= 0``), with
   ``r = phase_budget / (T_s / 2 + tau_cmd)``: the zero-order hold of a ``T_s`` control period
   and the command delay ``tau_cmd`` (the autopilot's thrust response, the motor time constant)
   lag the loop by ``omega (T_s / 2 + tau_cmd)`` rad at ``omega``; the budget (default 0.35 rad,
   20 degrees) keeps that lag small at the fastest pole, where the continuous-time certificate
   stops describing the sampled loop. :func:`discrete_spectral_radius` checks the sampled loop
   itself (ZOH plant, the delay as whole periods) for the file's record.
3. **Control bound counting the noise and the integrator**: ``|K x| <= u_fb`` on the ellipsoid
   (eq. 27) with ``u_fb = u_max - integral_limit - |K_12 E|_2``: the constant the integrator
   may hold (at most ``integral_limit``, the hover-thrust error it is sized for) and the
   command the measurement noise drives through ``K_12`` (its bound ``E``) come out of the
   same thrust margin ``u_max``. ``u_fb`` is found by bisection (``K`` depends on it).

Two options for a loop that flies on the relative-state estimator (``relative_estimator``,
issue 14; docs/control.md section 9): ``command_noise_bound`` ``E_c`` counts the noise the gain
amplifies as it reaches the gain, the 3-sigma of what the estimator's filter leaves (the paper's
``E`` is the 3-sigma of the raw data's white noise, ``E_c`` the same rule after the filter); the
error certificates keep the raw ``E``, and the loop with the filter inside is checked against them
by its exact worst case (:mod:`companion.estimator_loop`). ``rate_weight`` ``w`` weights the rate in
the objective, ``P[:2, :2] <= t diag(1, 1 / w^2)`` (the touchdown impulse is the rate's).

Measurement noise enters the feedback and the integrator (``N``,
:func:`companion.ellipsoid.augmented_noise_input_matrix`); the noise-expanded ellipsoids are the
exact Lyapunov solutions for the fixed ``K`` (as :mod:`gains.noise`), the tight one minimised over
the analysis ``tau`` by Nelder-Mead (the columns are not collinear).
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm
from scipy.optimize import minimize, minimize_scalar

from companion import ellipsoid
from gains.design import (
    DEFAULT_SOLVER,
    FALLBACK_SOLVER,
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

A = ellipsoid.A_AUG
B = ellipsoid.B_AUG
N_STATE = 3
DEFAULT_PHASE_BUDGET_RAD = 0.35
"""Phase the sampling and the command delay may cost at the fastest closed-loop pole (rad)."""
DEFAULT_HOVER_ERROR = 0.3
"""The hover-thrust error (fraction, either way) the integrator is sized for by default."""
_SCS = {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000}


def bandwidth_limit_rad_s(control_rate_hz: float, command_delay_s: float,
                          phase_budget_rad: float = DEFAULT_PHASE_BUDGET_RAD) -> float:
    """``r = phase_budget / (T_s / 2 + tau_cmd)`` (rad/s): see the module notes, item 2."""
    f = _finite_positive("control_rate_hz", control_rate_hz, "Hz")
    d = float(command_delay_s)
    if not (math.isfinite(d) and d >= 0.0):
        raise DesignInputError(f"command_delay_s={command_delay_s!r}: expected a finite number >= 0 (s)")
    phi = _finite_positive("phase_budget_rad", phase_budget_rad, "rad")
    return phi / (0.5 / f + d)


def integral_limit_for_hover_error(fraction: float, gravity_m_s2: float = 9.80665) -> float:
    """The constant ``u`` (m/s^2) that holds a hover when the hover thrust the companion uses is
    ``(1 - fraction)`` of the true one: ``g (1 / (1 - fraction) - 1)`` (the larger side)."""
    f = float(fraction)
    if not (math.isfinite(f) and 0.0 <= f < 1.0):
        raise DesignInputError(f"hover_error={fraction!r}: expected a fraction in [0, 1)")
    return gravity_m_s2 * (1.0 / (1.0 - f) - 1.0)


def noise_command_m_s2(k: ArrayLike, noise_bound: ArrayLike) -> float:
    """``|K_12 E|_2``: the largest feedback command the bounded noise ``n = E w``, ``|w|_2 <= 1``,
    drives through the proportional gains (m/s^2)."""
    k3 = np.asarray(k, dtype=float).ravel()
    e = np.asarray(noise_bound, dtype=float).ravel()
    return float(math.hypot(k3[0] * e[0], k3[1] * e[1]))


def discrete_spectral_radius(k: ArrayLike, control_rate_hz: float, delay_ticks: int = 1) -> float:
    """Spectral radius of the sampled loop: the augmented plant under a zero-order hold of period
    ``T_s = 1 / rate``, the integrator as the sum ``z += e_1 T_s``, and the command applied
    ``delay_ticks`` periods after the measurement (< 1: the control rate carries the loop)."""
    k3 = np.asarray(k, dtype=float).ravel()
    n = k3.size
    ts = 1.0 / float(control_rate_hz)
    a2 = np.array([[0.0, 1.0], [0.0, 0.0]])
    m = np.zeros((3, 3))
    m[:2, :2] = a2
    m[:2, 2] = [0.0, 1.0]
    em = expm(m * ts)
    ad, bd = em[:2, :2], em[:2, 2:3]
    d = max(int(delay_ticks), 0)
    # state: (e_1, e_2[, z], u_{k-1}, ..., u_{k-d})
    nx = 2 + (1 if n == 3 else 0)
    size = nx + d
    f = np.zeros((size, size))
    f[:2, :2] = ad
    if n == 3:
        f[2, 0] = ts
        f[2, 2] = 1.0
    kx = np.zeros(size)
    kx[:nx] = k3[:nx]
    if d == 0:
        f[:2, :] += bd @ kx[None, :]
    else:
        f[:2, nx + d - 1:nx + d] += bd
        f[nx, :] = kx
        for j in range(1, d):
            f[nx + j, nx + j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(f))))


class IntegralDesign:
    """The augmented SDP (module notes), built once with cvxpy parameters (DPP)."""

    def __init__(self, solver: str = DEFAULT_SOLVER, fallback: str | None = FALLBACK_SOLVER, rate_weight: float = 1.0):
        self.rate_weight = _finite_positive("rate_weight", rate_weight, "")
        self.solver = solver.upper()
        self.fallback = fallback.upper() if fallback else None
        if self.solver not in cp.installed_solvers():
            raise DesignInputError(f"solver={solver!r}: expected one of the installed solvers "
                                   f"{', '.join(cp.installed_solvers())}")
        n = N_STATE
        self._p = cp.Variable((n, n), symmetric=True, name="P")
        self._y = cp.Variable((1, n), name="Y")
        self._t = cp.Variable(name="t")
        self._tau_sum = cp.Parameter(nonneg=True, name="tau_sum")
        self._w = cp.Parameter((n, n), symmetric=True, name="W")
        self._u = cp.Parameter((1, 1), nonneg=True, name="U")
        self._r = cp.Parameter(nonneg=True, name="r")
        ap = A @ self._p + B @ self._y
        cons = [
            ap + ap.T + self._tau_sum * self._p + self._w << 0,
            cp.bmat([[self._p, self._y.T], [self._y, self._u]]) >> 0,
            self._p[:2, :2] << self._t * np.diag([1.0, 1.0 / self.rate_weight**2]),
            cp.bmat([[-self._r * self._p, ap], [ap.T, -self._r * self._p]]) << 0,
            self._p >> 0,
        ]
        self._problem = cp.Problem(cp.Minimize(self._t), cons)

    def _run(self) -> tuple[str, str]:
        tried: list[str] = []
        for name in (self.solver, self.fallback):
            if name is None or name in tried:
                continue
            tried.append(name)
            try:
                with warnings.catch_warnings():  # "inaccurate" is judged by the status below
                    warnings.simplefilter("ignore", UserWarning)
                    self._problem.solve(solver=name, **(_SCS if name == "SCS" else {}))
            except cp.error.SolverError as exc:
                log.warning("solver %s failed: %s", name, exc)
                continue
            if self._problem.status in (cp.OPTIMAL, cp.INFEASIBLE, cp.UNBOUNDED):
                return str(self._problem.status), name
        return str(self._problem.status or "solver_error"), tried[-1]

    def solve(self, disturbances: Sequence[ArrayLike], taus: Sequence[float], u_fb_m_s2: float,
              bandwidth_rad_s: float, *, alpha: float | None = None) -> DesignResult:
        """``K`` (1, 3) and ``P`` (3, 3) for the augmented ``D_ai``, ``tau_i``, the feedback share
        ``u_fb`` of the control bound and the disk radius ``r``; certificate re-checked in numpy."""
        ds = check_disturbances(disturbances, N_STATE)
        tt = check_taus(taus, len(ds))
        u = _finite_positive("u_fb_m_s2", u_fb_m_s2, "m/s^2")
        r = _finite_positive("bandwidth_rad_s", bandwidth_rad_s, "rad/s")
        scale = max(float(np.linalg.norm(d, 2)) for d in ds)
        self._tau_sum.value = float(sum(tt))
        w = ellipsoid.disturbance_gramian([d / scale for d in ds], tt, N_STATE)
        self._w.value = 0.5 * (w + w.T)
        self._u.value = np.array([[(u / scale) ** 2]])
        self._r.value = r
        t0 = time.perf_counter()
        status, solver = self._run()
        elapsed = time.perf_counter() - t0
        if status == cp.INFEASIBLE:
            raise InfeasibleDesign(
                f"augmented design infeasible at tau={[round(x, 6) for x in tt]}, u_fb_m_s2={u:.4g}, "
                f"bandwidth {r:.4g} rad/s (raise the thrust margin, lower the integral limit or the "
                f"disturbance bounds)", status=status, solver=solver, u_max_m_s2=u, taus=tt)
        if status != cp.OPTIMAL:
            raise SynthesisError(f"augmented SDP not solved to optimality: status {status} ({solver})",
                                 status=status, solver=solver)
        p = scale**2 * np.array(self._p.value)
        p = 0.5 * (p + p.T)
        y = scale**2 * np.array(self._y.value)
        k = np.linalg.solve(p.T, y.T).T
        cert = ellipsoid.check_certificate(k, p, ds, tt, u_max=u, a=A, b=B)
        if not cert.ok:
            raise SynthesisError(f"augmented solution fails the numpy re-check: {cert.describe_failure()} "
                                 f"({solver})", status="certificate_failed", solver=solver)
        return make_result(k, p, float(np.linalg.eigvalsh(p[:2, :2])[-1]), tt, alpha=alpha, u_max=u,
                           status=status, solver=solver, certificate=cert, a=A, b=B,
                           objective="projected_lambda_max", solve_time_s=elapsed)


def noise_columns(k: ArrayLike, disturbances: Sequence[ArrayLike], noise_bound: ArrayLike) -> list[Array]:
    """The disturbance columns of the augmented noise analysis: ``D_a1``, ``D_a2``, ``N``."""
    return [np.asarray(d, dtype=float).reshape(N_STATE, -1) for d in disturbances] + [
        ellipsoid.augmented_noise_input_matrix(k, noise_bound)]


def noise_ellipsoid(k: ArrayLike, disturbances: Sequence[ArrayLike], noise_bound: ArrayLike,
                    taus: Sequence[float], *, alpha: float | None = None) -> DesignResult:
    """The noise-expanded invariant ellipsoid of the fixed augmented ``K`` at the given ``tau``
    (one per disturbance, then the noise's): the exact Lyapunov solution, re-checked."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    cols = noise_columns(k2, disturbances, noise_bound)
    tt = check_taus(taus, len(cols))
    a_cl = ellipsoid.closed_loop(k2, A, B)
    try:
        p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(cols, tt, N_STATE), sum(tt))
    except ValueError as exc:
        raise InfeasibleDesign(f"augmented noise analysis infeasible: {exc}", taus=tt) from None
    cert = ellipsoid.check_certificate(k2, p, cols, tt, a=A, b=B)
    if not cert.ok:
        raise SynthesisError(f"augmented noise ellipsoid fails the numpy re-check: {cert.describe_failure()}",
                             status="certificate_failed", solver="lyapunov")
    return make_result(k2, p, float(np.linalg.eigvalsh(p[:2, :2])[-1]), tt, alpha=alpha, u_max=None,
                       status="optimal", solver="lyapunov", certificate=cert, a=A, b=B,
                       objective="projected_lambda_max")


def tight_noise_ellipsoid(k: ArrayLike, disturbances: Sequence[ArrayLike], noise_bound: ArrayLike) -> DesignResult:
    """The smallest (projected ``lambda_max``) certified noise-expanded ellipsoid of ``K`` over
    the analysis ``tau``: a bounded search on their sum, then Nelder-Mead on all of them."""
    k2 = np.atleast_2d(np.asarray(k, dtype=float))
    cols = noise_columns(k2, disturbances, noise_bound)
    a_cl = ellipsoid.closed_loop(k2, A, B)
    sa = ellipsoid.spectral_abscissa(a_cl)
    if sa >= 0.0:
        raise InfeasibleDesign(f"K={k2.ravel().tolist()} does not stabilise the augmented plant")
    beta_max = -2.0 * sa
    norms = np.array([float(np.linalg.norm(c, 2)) for c in cols])
    wts = np.maximum(norms / norms.sum(), 1e-9)

    def size(tt: Sequence[float]) -> float:
        if min(tt) <= 0.0 or sum(tt) >= beta_max:
            return math.inf
        try:
            p = ellipsoid.lyapunov_minimal_p(a_cl, ellipsoid.disturbance_gramian(cols, tt, N_STATE), sum(tt))
        except (ValueError, np.linalg.LinAlgError):
            return math.inf
        return float(np.linalg.eigvalsh(p[:2, :2])[-1])

    r = minimize_scalar(lambda x: size(tuple(beta_max * x * wts)), bounds=(1e-6, 1.0 - 1e-6),
                        method="bounded", options={"xatol": 1e-8})
    taus = tuple(float(v) for v in beta_max * float(r.x) * wts)
    nm = minimize(lambda z: size(tuple(np.exp(z))), np.log(np.array(taus)), method="Nelder-Mead",
                  options={"xatol": 1e-8, "fatol": 1e-12, "maxiter": 3000})
    if nm.fun < size(taus):
        taus = tuple(float(v) for v in np.exp(nm.x))
    return noise_ellipsoid(k2, disturbances, noise_bound, taus)


@dataclass(frozen=True)
class IntegralResult:
    """An augmented design and every certificate its gain file holds."""

    k: Array
    """``(K_1, K_2, K_3)`` (1/s^2, 1/s, 1/s^3)."""
    alpha: float
    nominal: DesignResult
    noise: DesignResult
    noise_tight: DesignResult
    u_fb_m_s2: float
    integral_limit_m_s2: float
    bandwidth_rad_s: float
    noise_command_m_s2: float
    control_rate_hz: float
    command_delay_s: float
    discrete_spectral_radius: float
    command_noise_bound: tuple[float, float] = (math.nan, math.nan)
    """The noise ``|K_12 E_c|`` was counted with (``E`` unless the design was told otherwise)."""
    rate_weight: float = 1.0


def _alpha_grid(bandwidth: float, count: int = 24) -> Array:
    hi = max(min(bandwidth / 4.0, 6.0), 0.3)
    return np.geomspace(0.15, hi, count)


def design_integral(
    delta_ship_m_s2: float,
    delta_wind_m_s2: float,
    noise_bound: ArrayLike,
    u_max_m_s2: float,
    *,
    control_rate_hz: float,
    command_delay_s: float,
    integral_limit_m_s2: float | None = None,
    phase_budget_rad: float = DEFAULT_PHASE_BUDGET_RAD,
    alpha: float | None = None,
    design: IntegralDesign | None = None,
    command_noise_bound: ArrayLike | None = None,
) -> IntegralResult:
    """The augmented design (module notes). ``alpha=None``: the ``alpha`` (``tau_2 = tau_3``) of the
    smallest tight noise-expanded projection over a grid, as the paper's critical alpha.
    ``command_noise_bound``: the noise the control bound counts in ``|K_12 E_c|_2`` (default: ``E``);
    with the relative estimator, the 3-sigma of the noise left in its estimates (module notes)."""
    design = design or IntegralDesign()
    ds = ellipsoid.augmented_disturbances(delta_ship_m_s2, delta_wind_m_s2)
    e_cert = np.asarray(noise_bound, dtype=float).ravel()
    e = e_cert if command_noise_bound is None else np.asarray(command_noise_bound, dtype=float).ravel()
    if e.shape != (2,) or not np.all(np.isfinite(e)) or np.any(e < 0.0) or np.any(e > e_cert * (1.0 + 1e-12)):
        raise DesignInputError(f"command_noise_bound={command_noise_bound!r}: expected two numbers in [0, E] "
                               f"(E = {e_cert.tolist()})")
    u_max = _finite_positive("u_max_m_s2", u_max_m_s2, "m/s^2")
    lim = integral_limit_for_hover_error(DEFAULT_HOVER_ERROR) if integral_limit_m_s2 is None else float(integral_limit_m_s2)
    if not (math.isfinite(lim) and 0.0 <= lim < u_max):
        raise DesignInputError(f"integral_limit_m_s2={integral_limit_m_s2!r}: expected 0 <= limit < "
                               f"u_max_m_s2={u_max:.4g} (the integrator shares the thrust margin)")
    r = bandwidth_limit_rad_s(control_rate_hz, command_delay_s, phase_budget_rad)
    room = u_max - lim

    def at(a: float, u_fb: float) -> DesignResult | None:
        try:
            return design.solve(ds, (a, a), u_fb, r, alpha=a)
        except SynthesisError:
            return None

    def largest_u_fb(a: float) -> tuple[float, DesignResult] | None:
        """Largest ``u_fb`` with ``u_fb + |K_12 E| <= room`` (bisection: below the smallest feasible
        ``u_fb`` the SDP is infeasible, above the largest the noise-driven command does not fit)."""
        lo, hi = 0.0, room
        best: DesignResult | None = None
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            res = at(a, mid)
            if res is None:  # below the smallest feasible u_fb: more
                lo = mid
            elif mid + noise_command_m_s2(res.k_row, e) <= room:
                lo, best = mid, res
            else:  # the noise-driven command does not fit: less
                hi = mid
        return None if best is None else (lo, best)

    alphas = [float(alpha)] if alpha is not None else [float(x) for x in _alpha_grid(r)]
    best_key = math.inf
    chosen: tuple[float, float, DesignResult, DesignResult] | None = None
    u_ref: float | None = None
    for a in alphas:
        nom_opt = at(a, u_ref) if u_ref is not None else None
        if nom_opt is None or u_ref is None or u_ref + noise_command_m_s2(nom_opt.k_row, e) > room:
            found = largest_u_fb(a)  # this alpha's own largest feedback share
            if found is None:
                continue
            u_a, nom = found
            u_ref = u_a if u_ref is None else u_ref
        else:
            u_a, nom = u_ref, nom_opt
        try:
            tight = tight_noise_ellipsoid(nom.k, ds, e_cert)
        except SynthesisError:
            continue
        if tight.t < best_key:
            best_key = tight.t
            chosen = (a, u_a, nom, tight)
    if chosen is None:
        raise InfeasibleDesign(
            f"no augmented design: the thrust margin u_max_m_s2={u_max:.4g} less the integral limit "
            f"{lim:.4g} m/s^2 leaves too little for the disturbances (Delta_1={delta_ship_m_s2:.4g}, "
            f"Delta_2={delta_wind_m_s2:.4g} m/s^2) and the noise at the bandwidth limit {r:.4g} rad/s")
    a, u_fb, nom, tight = chosen
    if alpha is None:  # the chosen alpha with its own largest feedback share
        found = largest_u_fb(a)
        if found is not None and found[0] > u_fb:
            u_fb, nom = found
            tight = tight_noise_ellipsoid(nom.k, ds, e_cert)
    assert u_fb + noise_command_m_s2(nom.k_row, e) <= room * (1 + 1e-12)
    k = nom.k_row
    try:
        noise = noise_ellipsoid(nom.k, ds, e_cert, (a, a, a), alpha=a)
    except SynthesisError:  # the paper's form tau_i = alpha has no ellipsoid here: the tight one
        noise = tight
    return IntegralResult(
        k=np.array(k, dtype=float), alpha=a, nominal=nom, noise=noise, noise_tight=tight, u_fb_m_s2=float(u_fb),
        integral_limit_m_s2=float(lim), bandwidth_rad_s=float(r), noise_command_m_s2=noise_command_m_s2(k, e),
        command_noise_bound=(float(e[0]), float(e[1])), rate_weight=float(design.rate_weight),
        control_rate_hz=float(control_rate_hz), command_delay_s=float(command_delay_s),
        discrete_spectral_radius=discrete_spectral_radius(k, control_rate_hz, 1),
    )
