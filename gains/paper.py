"""The paper's Section IV.B design: its printed numbers and the recovery of its unprinted inputs.

Printed (alpha = tau_2 = tau_3 = 2, E = diag(0.141, 0.141)):
``K = (-22.3, -9.5)``, ``P1 = [[0.0558, -0.1117], [-0.1117, 0.6316]]`` (garbled in the text,
which shows ``0.01117`` in the upper right; the matrix is symmetric) and
``P2 = [[0.5296, -1.5888], [-1.5888, 6.2453]]``.

The printed matrices are the SDP's ``P`` (the ellipsoid is ``e^T P^-1 e <= 1``), not its inverse,
although the paper writes ``V = e^T P_1 e = 1``:

1. every optimum of eq. 24 + 27 with ``tau_2 = tau_3 = alpha`` has ``P_12 = -alpha P_11`` (the
   (1,1) entry of eq. 24 is ``2 (P_12 + alpha P_11) <= 0`` and is tight), and every Section III.B
   ellipsoid at ``tau_2 = tau_3 = tau_4 = alpha`` has ``P_12 = -(3 alpha / 2) P_11``: the printed
   ``-0.1117 = -2 x 0.0558`` and ``-1.5888 = -3 x 0.5296`` hold exactly; the inverses do not
   have this structure;
2. noise expands the ellipsoid, so the noise-expanded ``P2`` must exceed ``P1``: it does, while
   ``P2^-1`` would be the smaller one;
3. the paper's "at most approximately 3 N s" is ``m sqrt(P2[2,2]) = 1.25 x 2.499 = 3.12 N s``
   (with ``P2^-1`` it would be 1.03 N s).

Recovery of ``Delta`` and ``u_max`` (:func:`recover_paper_bounds`): with ``tau_2 = tau_3``
only ``Delta^2 = Delta_1^2 + Delta_2^2`` enters eq. 24, and by the preserved optimality of
Section III.A.1 the gain depends only on the ratio ``rho = u_max / Delta`` while ``P`` scales
with ``Delta^2``. So (1) ``rho`` is fitted to the printed ``K`` with ``Delta = 1``; (2) ``Delta^2``
is the least-squares scale of the ``Delta = 1`` ellipsoid onto ``P1``; (3) both are refined
together to minimise the largest relative deviation over all eight printed numbers (``K``,
``P1``, ``P2``). ``Delta_2`` comes from the wind model, ``K_w * 0.5 m/s / m`` (the random wind
component of eq. 35 is bounded by 0.5 m/s), and ``Delta_1 = sqrt(Delta^2 - Delta_2^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize, minimize_scalar

from companion import ellipsoid
from gains.design import NominalDesign

PAPER_ALPHA = 2.0
PAPER_K = (-22.3, -9.5)
PAPER_P1 = ((0.0558, -0.1117), (-0.1117, 0.6316))
PAPER_P2 = ((0.5296, -1.5888), (-1.5888, 6.2453))
PAPER_NOISE_BOUND = (0.141, 0.141)
PAPER_MASS_KG = 1.25
PAPER_K_W_N_S_M = 0.21
PAPER_WIND_RANDOM_BOUND_M_S = 0.5
PAPER_SEA_STATE = 6
PAPER_WIND_KT = 30.0
PAPER_IMPULSE_BOUND_N_S = 3.0  # "at most approximately 3 N s"

PAPER_DELTA_WIND_M_S2 = PAPER_K_W_N_S_M * PAPER_WIND_RANDOM_BOUND_M_S / PAPER_MASS_KG
"""``Delta_2 = K_w |V_rand|_inf / m = 0.21 * 0.5 / 1.25 = 0.084 m/s^2`` (eqs. 34-35)."""

# The recovered inputs (5 significant figures; see docs/reproduction.md and the tests, which
# re-run the recovery): Delta = 2.9959, rho = u_max / Delta = 2.0422.
PAPER_DELTA_M_S2 = 2.9959
PAPER_U_MAX_M_S2 = 6.1184
PAPER_DELTA_SHIP_M_S2 = 2.9948


def _printed() -> tuple[np.ndarray, np.ndarray]:
    vals = np.array([PAPER_K[0], PAPER_K[1], PAPER_P1[0][0], PAPER_P1[0][1], PAPER_P1[1][1],
                     PAPER_P2[0][0], PAPER_P2[0][1], PAPER_P2[1][1]])
    names = np.array(["K1", "K2", "P1_11", "P1_12", "P1_22", "P2_11", "P2_12", "P2_22"])
    return vals, names


@dataclass(frozen=True)
class RecoveredBounds:
    """The recovered inputs of the paper's design and how well they reproduce its numbers."""

    ratio: float
    delta_m_s2: float
    delta_ship_m_s2: float
    delta_wind_m_s2: float
    u_max_m_s2: float
    stage1_ratio: float
    stage2_delta_m_s2: float
    reproduced: dict[str, float] = field(default_factory=dict)
    printed: dict[str, float] = field(default_factory=dict)

    @property
    def max_relative_deviation(self) -> float:
        return max(abs(self.reproduced[k] - v) / abs(v) for k, v in self.printed.items())


def reproduce(ratio: float, delta_sq: float, *, alpha: float = PAPER_ALPHA,
              noise_bound: ArrayLike = PAPER_NOISE_BOUND, design: NominalDesign | None = None) -> np.ndarray:
    """``K``, ``P1`` (eqs. 24 + 27) and ``P2`` (Section III.B at tau = alpha) as the 8 printed
    numbers, for ``u_max / Delta = ratio`` and ``Delta^2 = delta_sq`` at ``tau_2 = tau_3 = alpha``."""
    design = design or NominalDesign()
    unit = [np.array([[0.0], [-1.0]]), np.array([[0.0], [0.0]])]  # Delta = 1 (tau_2 = tau_3)
    res = design.solve(unit, (alpha, alpha), ratio)
    k = res.k
    p1 = delta_sq * res.p
    d = math.sqrt(delta_sq)
    cols = [np.array([[0.0], [-d]]), np.array([[0.0], [0.0]]), ellipsoid.noise_input_matrix(k, noise_bound)]
    taus = (alpha, alpha, alpha)
    p2 = ellipsoid.lyapunov_minimal_p(ellipsoid.closed_loop(k), ellipsoid.disturbance_gramian(cols, taus), sum(taus))
    return np.array([k[0, 0], k[0, 1], p1[0, 0], p1[0, 1], p1[1, 1], p2[0, 0], p2[0, 1], p2[1, 1]])


def recover_paper_bounds(*, alpha: float = PAPER_ALPHA, joint: bool = True,
                         delta_wind_m_s2: float = PAPER_DELTA_WIND_M_S2) -> RecoveredBounds:
    """Recover ``Delta``, ``u_max`` (and the split into ship and wind) from the printed numbers."""
    design = NominalDesign()
    printed, names = _printed()
    kp = printed[:2]
    unit = [np.array([[0.0], [-1.0]]), np.array([[0.0], [0.0]])]

    def k_of(r: float) -> np.ndarray:
        return design.solve(unit, (alpha, alpha), r).k_row

    # Stage 1: the ratio from K alone (K depends only on u_max / Delta).
    s1 = minimize_scalar(lambda r: float(np.sum(((k_of(r) - kp) / kp) ** 2)), bounds=(2.0 + 1e-6, 3.0),
                         method="bounded", options={"xatol": 1e-9})
    r1 = float(s1.x)
    # Stage 2: Delta^2 as the least-squares scale of the Delta = 1 ellipsoid onto P1.
    p_unit = design.solve(unit, (alpha, alpha), r1).p
    p1 = np.array(PAPER_P1)
    g1 = float(np.sum(p_unit * p1) / np.sum(p_unit * p_unit))
    r, g = r1, g1
    if joint:
        def worst(x: np.ndarray) -> float:
            try:
                ours = reproduce(float(x[0]), float(x[1]), alpha=alpha, design=design)
            except Exception:  # infeasible ratio
                return math.inf
            return float(np.max(np.abs(ours - printed) / np.abs(printed)))

        s3 = minimize(worst, np.array([r1, g1]), method="Nelder-Mead",
                      options={"xatol": 1e-9, "fatol": 1e-10, "initial_simplex":
                               np.array([[r1, g1], [r1 + 2e-4, g1], [r1, g1 * 1.002]])})
        if s3.fun < worst(np.array([r1, g1])):
            r, g = float(s3.x[0]), float(s3.x[1])
    ours = reproduce(r, g, alpha=alpha, design=design)
    delta = math.sqrt(g)
    return RecoveredBounds(
        ratio=r, delta_m_s2=delta, delta_ship_m_s2=math.sqrt(max(g - delta_wind_m_s2**2, 0.0)),
        delta_wind_m_s2=delta_wind_m_s2, u_max_m_s2=r * delta, stage1_ratio=r1,
        stage2_delta_m_s2=math.sqrt(g1),
        reproduced={str(n): float(v) for n, v in zip(names, ours, strict=True)},
        printed={str(n): float(v) for n, v in zip(names, printed, strict=True)},
    )
