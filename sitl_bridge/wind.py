"""Wind of the paper's eqs. 34-35: a constant part plus a smooth, hard-bounded random part.

Eq. 35: V_wind = V_const + V_rand, with ||V_rand||_inf = sup_t |V_rand(t)|_2 < 0.5 m/s (paper).

Conventions
-----------
* ``velocity_ned_m_s`` is the **air velocity**: the direction the air moves TOWARD, in NED.
  ``direction_from_rad`` is the meteorological direction the wind comes FROM, clockwise from
  north (0 = from the north, pi/2 = from the east), so
  V_const = -U (cos psi_from, sin psi_from, 0).
* Force (eq. 34's aerodynamic term): the paper writes m v' = ... - K_w V_wind with K_w > 0; a
  wind blowing toward +x must push a vehicle toward +x, so the paper's V_wind points where the
  wind comes from. Here, with V_wind the air velocity, the same force is
  ``force_ned_n = +K_w V_wind`` (or +K_w (V_wind - v_vehicle) when the vehicle's velocity is
  passed: the drag of the relative air speed, an option the paper does not use).
* K_w from the paper's mean lean (:func:`k_w_from_lean`): in a steady hover against a steady wind
  U the thrust T tilts by theta with T cos theta = m g and T sin theta = K_w U, so
  K_w = m g tan(theta) / U; theta = 15 deg at U = 15.4 m/s, m = 1.25 kg gives 0.21 N s/m.

Random part
-----------
A smooth vector process g(t) (per NED axis a sum of M sinusoids, g_i = sum_j c sin(w_j t + phi_ij),
c = gain sqrt(2/M) so each axis has variance gain^2; one frequency drawn uniformly in each of M
equal bins of (0, bandwidth], shared by the axes and the batch; phases independent) is mapped
through the smooth radial saturation

    V_rand = bound * g / sqrt(1 + |g|^2),

so |V_rand| < bound strictly at every time, V_rand is C-infinity and its spectrum lies essentially
within the band (the map only adds weak harmonics). ``vertical=False`` zeroes the down axis of g.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.constants import GRAVITY_M_S2
from companion.errors import ShipLandingError

__all__ = ["WindModelError", "Wind", "k_w_from_lean"]

_EVAL_CHUNK = 8192
_BLOCK_STEPS = 1024


class WindModelError(ShipLandingError, ValueError):
    """Bad input to the wind model: the message names the value and its valid range."""


def _num(
    name: str,
    value: Any,
    unit: str,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
    hi_open: bool = False,
) -> float:
    rng_txt = []
    if lo is not None:
        rng_txt.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        rng_txt.append(f"{'<' if hi_open else '<='} {hi:g}")
    expect = f"expected a finite value {' and '.join(rng_txt)} {unit}".rstrip()
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WindModelError(f"{name}={value!r} is not a number: {expect}") from None
    bad = not math.isfinite(v)
    if lo is not None:
        bad |= v <= lo if lo_open else v < lo
    if hi is not None:
        bad |= v >= hi if hi_open else v > hi
    if bad:
        raise WindModelError(f"{name}={v} {unit} is out of range: {expect}".replace("  ", " "))
    return v


def k_w_from_lean(mass_kg: float, wind_m_s: float, lean_deg: float = 15.0) -> float:
    """Aerodynamic coefficient K_w = m g tan(lean) / U (N s/m) from a steady-wind mean lean.

    Paper: 15 deg mean pitch at 15.4 m/s (30 kt) with m = 1.25 kg -> K_w = 0.21 N s/m.

    Raises:
        WindModelError: mass or wind <= 0, lean outside (0, 90) deg.
    """
    m = _num("mass_kg", mass_kg, "kg", lo=0.0, lo_open=True)
    u = _num("wind_m_s", wind_m_s, "m/s", lo=0.0, lo_open=True)
    lean = _num("lean_deg", lean_deg, "deg", lo=0.0, lo_open=True, hi=90.0, hi_open=True)
    return m * GRAVITY_M_S2 * math.tan(math.radians(lean)) / u


class Wind:
    """Wind V_wind(t) = V_const + V_rand(t) in NED (air velocity, toward; module docstring).

    Shapes: for times of shape S, :meth:`velocity_ned_m_s` returns S + (3,) (one wind) or
    S + (B, 3) (a batch of B independent random parts sharing the constant part).
    Immutable after construction; all randomness is drawn from ``rng`` in the constructor
    (M uniforms for the in-bin frequencies, then (B|1, 3, M) uniform phases).
    """

    def __init__(
        self,
        mean_speed_m_s: float,
        direction_from_rad: float,
        rand_bound_m_s: float = 0.5,
        rng: np.random.Generator | None = None,
        *,
        bandwidth_hz: float = 0.5,
        n_modes: int = 24,
        gain: float = 1.0,
        vertical: bool = True,
        batch: int | None = None,
    ) -> None:
        """Args:
            mean_speed_m_s: U of V_const (m/s), >= 0 (paper: 15.4 m/s).
            direction_from_rad: where the wind comes from, clockwise from north (rad).
            rand_bound_m_s: strict bound on |V_rand| (m/s), > 0 (paper: 0.5 m/s).
            rng: seeded numpy Generator (required).
            bandwidth_hz: upper edge of the random part's band (Hz), > 0.
            n_modes: sinusoids per axis M >= 1.
            gain: RMS of each axis of g before the saturation, > 0 (1 -> |V_rand| ~ 0.8 bound).
            vertical: include the down axis in the random part (the source of Delta_2).
            batch: None or B >= 1.

        Raises:
            WindModelError: any argument out of range, or no generator.
        """
        if not isinstance(rng, np.random.Generator):
            raise WindModelError(
                f"rng={rng!r} is not a numpy.random.Generator: pass numpy.random.default_rng(seed)"
            )
        self.mean_speed_m_s = _num("mean_speed_m_s", mean_speed_m_s, "m/s", lo=0.0)
        self.direction_from_rad = _num("direction_from_rad", direction_from_rad, "rad")
        self.rand_bound_m_s = _num("rand_bound_m_s", rand_bound_m_s, "m/s", lo=0.0, lo_open=True)
        self.bandwidth_hz = _num("bandwidth_hz", bandwidth_hz, "Hz", lo=0.0, lo_open=True)
        self.gain = _num("gain", gain, "", lo=0.0, lo_open=True)
        if (
            isinstance(n_modes, bool)
            or not isinstance(n_modes, (int, np.integer))
            or int(n_modes) < 1
        ):
            raise WindModelError(f"n_modes={n_modes!r} is out of range: expected an integer >= 1")
        if batch is not None and (
            isinstance(batch, bool) or not isinstance(batch, (int, np.integer)) or int(batch) < 1
        ):
            raise WindModelError(
                f"batch={batch!r} is out of range: expected None or an integer >= 1"
            )
        self.batch = None if batch is None else int(batch)
        self.vertical = bool(vertical)
        m = int(n_modes)
        b1 = self.batch or 1
        df = self.bandwidth_hz / m
        f = df * (np.arange(m) + rng.uniform(0.0, 1.0, m))
        self._w = 2.0 * math.pi * f  # (M,)
        phase = rng.uniform(0.0, 2.0 * math.pi, (b1, 3, m))
        c = self.gain * math.sqrt(2.0 / m)
        amp = np.full((b1, 3, m), c)
        if not self.vertical:
            amp[:, 2, :] = 0.0
        # g_i(t) = sum_j sin(w_j t) (c cos phi) + cos(w_j t) (c sin phi): (M, 3*B1) coefficients.
        self._r_sin = (amp * np.cos(phase)).transpose(2, 0, 1).reshape(m, b1 * 3)
        self._r_cos = (amp * np.sin(phase)).transpose(2, 0, 1).reshape(m, b1 * 3)
        psi = self.direction_from_rad
        self.const_ned_m_s = -self.mean_speed_m_s * np.array([math.cos(psi), math.sin(psi), 0.0])
        self.const_ned_m_s.setflags(write=False)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """The random part's frequencies (M,), Hz."""
        return self._w / (2.0 * math.pi)

    def _saturate(self, g: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
        """(T, 3*B1) raw g -> V_rand = bound g / sqrt(1 + |g|^2), shape + (3,) or shape + (B, 3)."""
        b1 = self.batch or 1
        g = g.reshape(-1, b1, 3)
        v = self.rand_bound_m_s * g / np.sqrt(1.0 + np.einsum("...i,...i->...", g, g))[..., None]
        v = v.reshape(shape + (b1, 3))
        return v[..., 0, :] if self.batch is None else v

    def random_ned_m_s(self, t_s: Any) -> np.ndarray:
        """V_rand(t) (m/s), shape S + (3,) or S + (B, 3); |V_rand| < rand_bound_m_s strictly."""
        t = np.asarray(t_s, dtype=float)
        if not np.all(np.isfinite(t)):
            raise WindModelError("t_s has non-finite values: expected finite times in s")
        tf = t.reshape(-1)
        b1 = self.batch or 1
        g = np.empty((tf.size, b1 * 3))
        for i in range(0, tf.size, _EVAL_CHUNK):
            ph = np.multiply.outer(tf[i : i + _EVAL_CHUNK], self._w)
            g[i : i + _EVAL_CHUNK] = np.sin(ph) @ self._r_sin + np.cos(ph) @ self._r_cos
        return self._saturate(g, t.shape)

    def random_block_ned_m_s(self, t0_s: float, dt_s: float, n_steps: int) -> np.ndarray:
        """V_rand at t0 + k dt, k = 0..n-1: (n, 3) or (n, B, 3).

        Angle addition over blocks of K steps starting at T_b: sin(w(T_b + k dt)) =
        sin(w T_b) cos(w k dt) + cos(w T_b) sin(w k dt), one matrix product per group of blocks.
        """
        t0 = _num("t0_s", t0_s, "s")
        dt = _num("dt_s", dt_s, "s", lo=0.0, lo_open=True)
        if (
            isinstance(n_steps, bool)
            or not isinstance(n_steps, (int, np.integer))
            or int(n_steps) < 1
        ):
            raise WindModelError(f"n_steps={n_steps!r} is out of range: expected an integer >= 1")
        n = int(n_steps)
        k = min(n, _BLOCK_STEPS)
        nb = -(-n // k)
        ph_k = np.multiply.outer(dt * np.arange(k), self._w)
        tab = np.hstack([np.cos(ph_k), np.sin(ph_k)])  # (K, 2M)
        m = self._w.size
        cols = self._r_sin.shape[1]
        tb = t0 + dt * k * np.arange(nb)
        ph = np.multiply.outer(tb, self._w)  # (nb, M)
        st, ct = np.sin(ph)[:, :, None], np.cos(ph)[:, :, None]
        u = st * self._r_sin + ct * self._r_cos  # multiplies cos(w k dt)
        v = ct * self._r_sin - st * self._r_cos  # multiplies sin(w k dt)
        rhs = np.concatenate([u, v], axis=1).transpose(1, 0, 2).reshape(2 * m, nb * cols)
        g = (tab @ rhs).reshape(k, nb, cols).transpose(1, 0, 2).reshape(nb * k, cols)[:n]
        return self._saturate(g, (n,))

    def velocity_ned_m_s(self, t_s: Any) -> np.ndarray:
        """Air velocity V_wind = V_const + V_rand in NED (m/s, toward), S + (3,) or S + (B, 3)."""
        return self.const_ned_m_s + self.random_ned_m_s(t_s)

    def velocity_block_ned_m_s(self, t0_s: float, dt_s: float, n_steps: int) -> np.ndarray:
        """V_wind at t0 + k dt, k = 0..n-1: (n, 3) or (n, B, 3)."""
        return self.const_ned_m_s + self.random_block_ned_m_s(t0_s, dt_s, n_steps)

    def force_ned_n(
        self, t_s: Any, k_w_n_s_m: float, vehicle_vel_ned_m_s: Any = None
    ) -> np.ndarray:
        """Aerodynamic force of eq. 34, F = +K_w V_wind in NED (N) (sign: module docstring).

        With ``vehicle_vel_ned_m_s`` (broadcastable to the output) the force is
        K_w (V_wind - v_vehicle) instead. Shapes as :meth:`velocity_ned_m_s`.

        Raises:
            WindModelError: K_w < 0 or not finite.
        """
        k = _num("k_w_n_s_m", k_w_n_s_m, "N s/m", lo=0.0)
        v = self.velocity_ned_m_s(t_s)
        if vehicle_vel_ned_m_s is not None:
            v = v - np.asarray(vehicle_vel_ned_m_s, dtype=float)
        return k * v

    def force_block_ned_n(
        self, t0_s: float, dt_s: float, n_steps: int, k_w_n_s_m: float
    ) -> np.ndarray:
        """+K_w V_wind at t0 + k dt: (n, 3) or (n, B, 3) (N)."""
        k = _num("k_w_n_s_m", k_w_n_s_m, "N s/m", lo=0.0)
        return k * self.velocity_block_ned_m_s(t0_s, dt_s, n_steps)
