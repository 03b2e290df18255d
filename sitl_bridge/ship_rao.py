"""Ship response amplitude operators (RAOs): the tables, their interpolation, the encounter frequency.

A table gives, per wave frequency w (rad/s, at zero speed) and relative wave heading beta, the
complex response of the ship's six rigid-body motions to a unit-amplitude regular wave. It is
computed offline by ``tools/synth_rao.py`` (Capytaine, a BEM potential-flow solver) and stored
as ``sitl_bridge/data/rao_<preset>.npz``; the run time only reads and interpolates it (numpy).

Conventions (the ones of this module's tables, whatever the solver's):

* motions ``(surge_m, sway_m, heave_up_m, roll_rad, pitch_rad, yaw_rad)`` of the centre of
  motion in the ship's FRD axes (x forward, y starboard) with the heave **up** positive (as the
  paper's deck heave d); roll positive starboard down, pitch positive bow up, yaw positive bow to
  starboard (the FRD right-hand rotations);
* ``beta`` = wave propagation direction minus the ship's heading, clockwise (NED), in [0, 2 pi):
  180 deg head seas, 0 deg following seas, 90 deg waves travelling to starboard (from port);
* a wave whose elevation at the centre of motion is ``a sin(theta)`` moves DOF i as
  ``a Re(H_i) sin(theta) + a Im(H_i) cos(theta)`` = ``a |H_i| sin(theta + arg H_i)``
  (the ``e^{+i w t}`` convention; Capytaine's ``e^{-i w t}`` tables are conjugated on import).

Encounter frequency. A ship at speed U on a course at beta to the waves meets a wave of
frequency w (wavenumber k = w^2/g, deep water) at ``w_e = w - w^2 U cos(beta) / g``; the
world computes the phase ``theta = w t - k (u . p_ship(t)) + eps`` along the ship's track
(exact for a turning ship too), whose rate is w_e. The response is the zero-speed RAO at
``|w_e|`` (the encounter-frequency approximation of strip and panel methods at low Froude
number), conjugated when ``w_e < 0`` (a following wave that overtakes the ship: H(-w) = conj H(w)).
Above the table's top frequency the response is zero (the tables end where the hull no longer
follows the waves; ``docs/world.md`` lists each preset's top frequency).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.constants import GRAVITY_M_S2
from companion.errors import ConfigError

__all__ = ["DOF_NAMES", "RaoTable", "encounter_frequency_rad_s", "load_rao_table",
           "rao_table_path", "RAO_FORMAT_VERSION"]

Array = NDArray[np.float64]

DOF_NAMES = ("surge_m", "sway_m", "heave_up_m", "roll_rad", "pitch_rad", "yaw_rad")
"""The six motions of a table, in its order (module docstring)."""

RAO_FORMAT_VERSION = 1
"""The version of the ``.npz`` layout that :func:`load_rao_table` reads."""


def encounter_frequency_rad_s(omega_rad_s: ArrayLike, speed_m_s: float, beta_rad: ArrayLike) -> Array:
    """``w_e = w - w^2 U cos(beta) / g`` (deep water; beta 180 deg = head seas), rad/s."""
    w = np.asarray(omega_rad_s, dtype=float)
    out: Array = w - w * w * float(speed_m_s) * np.cos(np.asarray(beta_rad, dtype=float)) / GRAVITY_M_S2
    return out


@dataclass(frozen=True)
class RaoTable:
    """A ship's RAO table (module docstring) and the hull data it was computed from.

    Attributes:
        name: the preset's name.
        omega_rad_s: (F,) increasing wave frequencies at zero speed.
        beta_rad: (H,) increasing relative headings in [0, 2 pi), evenly spaced, periodic.
        rao: (6, H, F) complex, per unit wave amplitude (m/m for translations, rad/m for rotations).
        added_mass_heave_kg: (F,) the heave added mass A33(w) of the solve.
        mass_kg: the ship's displacement mass.
        c33_n_m: the hydrostatic heave stiffness of the solve (rho g A_wp).
        meta: the provenance (solver, version, hull, mesh, times), from the file.
        damping_heave_n_s_m: (F,) the heave radiation damping B33(w) (None if not stored).
        excitation_heave_n_m: (H, F) complex heave exciting force per metre of wave (None if not
            stored), the same phase convention as ``rao``.
    """

    name: str
    omega_rad_s: Array
    beta_rad: Array
    rao: NDArray[np.complex128]
    added_mass_heave_kg: Array
    mass_kg: float
    c33_n_m: float
    meta: dict[str, Any]
    damping_heave_n_s_m: Array | None = None
    excitation_heave_n_m: NDArray[np.complex128] | None = None

    def __post_init__(self) -> None:
        w, b, r = self.omega_rad_s, self.beta_rad, self.rao
        if w.ndim != 1 or w.size < 2 or not np.all(np.diff(w) > 0) or w[0] <= 0:
            raise ConfigError(f"RAO table {self.name}: omega_rad_s must increase from > 0 rad/s")
        if b.ndim != 1 or b.size < 2 or not np.all(np.diff(b) > 0) or b[0] < 0 or b[-1] >= 2 * math.pi:
            raise ConfigError(f"RAO table {self.name}: beta_rad must increase within [0, 2 pi)")
        if r.shape != (6, b.size, w.size) or not np.all(np.isfinite(r)):
            raise ConfigError(f"RAO table {self.name}: rao has shape {r.shape}, expected finite "
                              f"(6, {b.size}, {w.size})")

    def interpolate(self, omega_rad_s: ArrayLike, beta_rad: float) -> NDArray[np.complex128]:
        """The complex RAO (6, N) at frequencies ``|w_e|`` (N,) and one heading, conjugated where
        ``w_e < 0``; linear in w and in beta (periodic), zero above the top frequency, the
        lowest row below the lowest frequency."""
        we = np.asarray(omega_rad_s, dtype=float)
        wa = np.abs(we)
        b = float(beta_rad) % (2.0 * math.pi)
        bg = self.beta_rad
        nb = bg.size
        # periodic bracket in beta
        j = int(np.searchsorted(bg, b, side="right")) - 1
        if j < 0:
            j = nb - 1
        j1 = (j + 1) % nb
        b0 = bg[j]
        b1 = bg[j1] if j1 > j else bg[j1] + 2.0 * math.pi
        if b < b0:
            b += 2.0 * math.pi
        fb = 0.0 if b1 == b0 else (b - b0) / (b1 - b0)
        rows = (1.0 - fb) * self.rao[:, j, :] + fb * self.rao[:, j1, :]  # (6, F)
        wg = self.omega_rad_s
        out = np.empty((6, wa.size), dtype=complex)
        for i in range(6):
            out[i] = np.interp(wa, wg, rows[i].real) + 1j * np.interp(wa, wg, rows[i].imag)
        out[:, wa > wg[-1]] = 0.0
        neg = we < 0.0
        if neg.any():
            out[:, neg] = np.conj(out[:, neg])
        return out

    def natural_heave_rad_s(self) -> float:
        """The heave natural frequency w_n = sqrt(C33 / (m + A33(w_n))), by fixed-point iteration."""
        w = math.sqrt(self.c33_n_m / self.mass_kg)
        for _ in range(50):
            a33 = float(np.interp(w, self.omega_rad_s, self.added_mass_heave_kg))
            w = math.sqrt(self.c33_n_m / (self.mass_kg + a33))
        return w


def rao_table_path(preset: str) -> Path:
    """The packaged table of a preset: ``sitl_bridge/data/rao_<preset>.npz``."""
    return Path(str(resources.files("sitl_bridge") / "data" / f"rao_{preset}.npz"))


def load_rao_table(path: str | Path, name: str | None = None) -> RaoTable:
    """Read a table written by ``tools/synth_rao.py`` (one-line :class:`ConfigError` if bad)."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            version = int(z["format_version"])
            if version != RAO_FORMAT_VERSION:
                raise ConfigError(f"RAO table {p}: format_version {version}, expected {RAO_FORMAT_VERSION}")
            meta = json.loads(str(z["meta_json"]))
            return RaoTable(
                name=name or str(meta.get("preset", p.stem)),
                omega_rad_s=np.array(z["omega_rad_s"], dtype=float),
                beta_rad=np.array(z["beta_rad"], dtype=float),
                rao=np.array(z["rao_re"], dtype=float) + 1j * np.array(z["rao_im"], dtype=float),
                added_mass_heave_kg=np.array(z["added_mass_heave_kg"], dtype=float),
                mass_kg=float(z["mass_kg"]),
                c33_n_m=float(z["c33_n_m"]),
                meta=meta,
                damping_heave_n_s_m=(np.array(z["damping_heave_n_s_m"], dtype=float)
                                     if "damping_heave_n_s_m" in z else None),
                excitation_heave_n_m=(np.array(z["excitation_heave_re"], dtype=float)
                                      + 1j * np.array(z["excitation_heave_im"], dtype=float)
                                      if "excitation_heave_re" in z else None),
            )
    except FileNotFoundError:
        raise ConfigError(f"RAO table {p}: no such file (regenerate with tools/synth_rao.py)") from None
    except (KeyError, ValueError, OSError) as exc:
        raise ConfigError(f"RAO table {p}: unreadable ({exc}): expected a tools/synth_rao.py .npz") from None
