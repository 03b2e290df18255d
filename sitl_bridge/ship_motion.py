"""The ship's six wave motions from its RAO table and the seeded wave components of the deck.

The waves are those of :class:`sitl_bridge.deck.DeckHeave` (the same frequencies w_j, amplitudes
a_j and phases eps_j drawn from the same seed: eq. 32 of the paper). A long-crested sea from one
direction (unit vector u of travel, NED): the elevation at the ship's centre of motion is

    eta(t) = sum_j a_j sin(theta_j(t)),   theta_j = w_j t - k_j u . p(t) + eps_j,   k_j = w_j^2 / g

with ``p(t)`` the ship's mean track (:class:`sitl_bridge.ship.ShipTrack`). Its rate is the
encounter frequency ``theta_j' = w_j - k_j u . p'(t)`` (= ``w - w^2 U cos(beta) / g`` on a straight
course) and ``theta_j'' = -k_j u . p''``. Each motion i is

    x_i = sum_j a_j [Re H_ij sin(theta_j) + Im H_ij cos(theta_j)],   H_ij = RAO_i(theta_j', beta(t))

(:meth:`sitl_bridge.ship_rao.RaoTable.interpolate`), with the exact first and second time
derivatives for a straight course; on a turn the RAO's slow change with the heading is left out
of the derivatives (quasi-steady: a 3 deg/s turn changes beta by 0.3 deg per 0.1 s knot).

:meth:`ShipWaves.evaluate` returns the six motions and eta as (K, 7 B) arrays (column c B + b:
motion c of member b), the form :class:`sitl_bridge.world_forcing.ForcingSeries` interpolates
between its knots like the heave.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.constants import GRAVITY_M_S2
from sitl_bridge.ship import ShipTrack
from sitl_bridge.ship_rao import RaoTable

__all__ = ["ShipWaves", "N_CHANNELS"]

Array = NDArray[np.float64]

N_CHANNELS = 7
"""surge, sway, heave (up), roll, pitch, yaw, and the wave elevation at the centre of motion."""


class ShipWaves:
    """The six motions and the elevation of a batch of B ships in the seeded waves (module doc).

    Args:
        omega_rad_s: (N,) the waves' frequencies.
        amplitude_m: (N,) or (B, N) amplitudes; phase_rad: (N,) or (B, N) phases.
        table: the ship's RAO table.
        track: the ship's mean track.
        wave_to_rad: the direction the waves travel toward (compass, rad).
        batch: B.
    """

    def __init__(self, omega_rad_s: Any, amplitude_m: Any, phase_rad: Any, table: RaoTable,
                 track: ShipTrack, wave_to_rad: float, batch: int) -> None:
        self.batch = b = int(batch)
        self._w = np.asarray(omega_rad_s, dtype=float)
        n = self._w.size
        self._a = np.array(np.broadcast_to(np.asarray(amplitude_m, dtype=float), (b, n)))
        self._eps = np.array(np.broadcast_to(np.asarray(phase_rad, dtype=float), (b, n)))
        self._k = self._w**2 / GRAVITY_M_S2
        self.table = table
        self.track = track
        self.wave_to_rad = float(wave_to_rad)
        self._u = np.array([math.cos(self.wave_to_rad), math.sin(self.wave_to_rad)])
        self._h_cache: NDArray[np.complex128] | None = None
        self._one: tuple[Array, Array] | None = None  # one ship, straight: (A, C) (21, N) each
        self._ac = np.ascontiguousarray(self._a * np.cos(self._eps))  # (B, N)
        self._as = np.ascontiguousarray(self._a * np.sin(self._eps))

    def beta_rad(self, heading_rad: float) -> float:
        """The relative heading of the waves to the ship's heading (clockwise, 180 deg head seas)."""
        return (self.wave_to_rad - heading_rad) % (2.0 * math.pi)

    def encounter_rad_s(self, t_s: float = 0.0) -> Array:
        """The encounter frequencies theta_j' (N,) at time ``t_s``."""
        _, vel, _, _ = self.track.mean(np.array([t_s]))
        out: Array = self._w - self._k * float(vel[0] @ self._u)
        return out

    def _rao(self, we: Array, heading: float) -> NDArray[np.complex128]:
        if self.track.straight:
            if self._h_cache is None:
                self._h_cache = self.table.interpolate(we, self.beta_rad(heading))
            return self._h_cache
        return self.table.interpolate(we, self.beta_rad(heading))

    def evaluate(self, t_s: Any) -> tuple[Array, Array, Array]:
        """(values, rates, accelerations), each (K, 7 B), at times ``t_s`` (K,) (module doc).

        The track is the batch's own, so the phase splits as ``theta_bj = phi_j(t) + eps_bj``
        with ``phi_j = w_j t - k_j u . p(t)`` shared: by the angle-addition formula each motion is
        ``(a cos eps) @ (Hr sin phi + Hi cos phi) + (a sin eps) @ (Hr cos phi - Hi sin phi)``, two
        (B, N) x (N, 21) products per time and no sine of a (B, N) array."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        if self.batch == 1 and self.track.straight:
            return self._evaluate_one_straight(t)
        return self._evaluate_general(t)

    def _evaluate_general(self, t: Array) -> tuple[Array, Array, Array]:
        """:meth:`evaluate` for any batch and track (the reference of the one-ship form)."""
        pos, vel, acc, psi = self.track.mean(t)
        s0, s1, s2 = pos @ self._u, vel @ self._u, acc @ self._u  # (K,)
        b, kk, n = self.batch, t.size, self._w.size
        val = np.empty((kk, N_CHANNELS, b))
        der = np.empty((kk, N_CHANNELS, b))
        dd = np.empty((kk, N_CHANNELS, b))
        um = np.empty((N_CHANNELS, 3, n))
        vm = np.empty((N_CHANNELS, 3, n))
        for i in range(kk):
            we = self._w - self._k * s1[i]  # (N,) the encounter frequencies
            wdd = -self._k * s2[i]
            phi = self._w * t[i] - self._k * s0[i]
            sp, cp = np.sin(phi), np.cos(phi)
            h = self._rao(we, float(psi[i]))  # (6, N)
            hr, hi = h.real, h.imag
            u0 = um[:, 0]
            v0 = vm[:, 0]
            u0[:6] = hr * sp + hi * cp
            v0[:6] = hr * cp - hi * sp
            u0[6], v0[6] = sp, cp  # the elevation: H = 1
            we2 = we * we
            um[:, 1] = we * v0
            vm[:, 1] = -we * u0
            um[:, 2] = -we2 * u0 + wdd * v0
            vm[:, 2] = -we2 * v0 - wdd * u0
            res = self._ac @ um.reshape(-1, n).T + self._as @ vm.reshape(-1, n).T  # (B, 21)
            res = res.reshape(b, N_CHANNELS, 3)
            val[i] = res[:, :, 0].T
            der[i] = res[:, :, 1].T
            dd[i] = res[:, :, 2].T
        return val.reshape(kk, -1), der.reshape(kk, -1), dd.reshape(kk, -1)

    def _evaluate_one_straight(self, t: Array) -> tuple[Array, Array, Array]:
        """:meth:`evaluate` for one ship on a straight course: the encounter frequencies, the RAO
        and so the (21, N) weights of sin(phi) and cos(phi) are constant, and all 21 outputs are
        ``A @ sin(phi) + C @ cos(phi)`` (the same sums as :meth:`evaluate`, regrouped per wave:
        ``x = sum_j sin(phi_j) (a cos eps Hr - a sin eps Hi)_j + cos(phi_j) (a cos eps Hi +
        a sin eps Hr)_j``, the rate with ``theta' = w_e``, the acceleration ``-w_e^2 x``:
        ``theta'' = 0``); held to the general form at 1e-12 by the tests."""
        if self._one is None:
            _, vel, _, psi = self.track.mean(t[:1])
            we = self._w - self._k * float(vel[0] @ self._u)
            h = self._rao(we, float(psi[0]))  # (6, N)
            ac, as_ = self._ac[0], self._as[0]
            p = np.vstack([ac * h.real - as_ * h.imag, ac])  # (7, N): the weight of sin(phi)
            q = np.vstack([ac * h.imag + as_ * h.real, as_])  # of cos(phi)
            a_m = np.vstack([p, -we * q, -(we * we) * p])  # (21, N)
            c_m = np.vstack([q, we * p, -(we * we) * q])
            self._one = (np.ascontiguousarray(a_m), np.ascontiguousarray(c_m))
        a_m, c_m = self._one
        tr = self.track  # its straight mean track u . p(t) (ShipTrack.mean's formulas)
        ut = tr.speed_m_s * t
        s0 = ((tr.start_ne_m[0] + ut * math.cos(tr.course_rad)) * self._u[0]
              + (tr.start_ne_m[1] + ut * math.sin(tr.course_rad)) * self._u[1])
        phi = np.multiply.outer(t, self._w) - np.multiply.outer(s0, self._k)  # (K, N)
        res = np.sin(phi) @ a_m.T + np.cos(phi) @ c_m.T  # (K, 21)
        kk = t.size
        return (np.ascontiguousarray(res[:, 0:7]).reshape(kk, 7), np.ascontiguousarray(res[:, 7:14]).reshape(kk, 7),
                np.ascontiguousarray(res[:, 14:21]).reshape(kk, 7))
