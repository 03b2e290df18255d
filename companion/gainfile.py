"""Load and re-check a gain file (numpy and yaml only; no cvxpy on the flight computer).

The format is documented in ``docs/gain-file.md`` ("Gain file format") and written by
``synth-gains`` (:mod:`gains.writer`). :func:`load_gain_file` returns a frozen :class:`GainSet`
or raises :class:`companion.errors.GainFileError` with one line naming the file and what is
wrong. A file is rejected if it is malformed, if ``K`` does not stabilise the heave error
system (``A + B K`` not Hurwitz), if a ``P`` is not symmetric positive definite, or if a
certificate does not hold when re-checked in numpy (:func:`companion.ellipsoid.check_certificate`:
the largest eigenvalue of each LMI at the stored solution, with a small relative tolerance):

* ``P_nominal``: eq. 23 with ``D_1``, ``D_2`` and ``design.tau``, and the control bound of eq. 27
  with ``design.u_max_m_s2`` (when ``design.control_bound`` is ``nominal``);
* ``P_noise`` and ``P_noise_tight``: the Section III.B LMI with the noise column ``B K E`` and
  ``design.tau_noise`` / ``design.tau_noise_tight``.

It is also rejected if its ``bounds`` claim more than its certificates give.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import re
import types
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import yaml
from numpy.typing import NDArray

from companion import ellipsoid
from companion.errors import GainFileError

Array = NDArray[np.float64]

SCHEMA_PREFIX = "shipdeck-gains/"
SUPPORTED_MAJOR = 1
INTEGRAL_MAJOR = 2
"""Schema 2: the heave law with integral action (``K_integral``, 3x3 ``P`` of the augmented state)."""
PAPER_GAIN_FILE_NAME = "paper_ss6.yaml"
SEA_STATES = (3, 4, 5, 6, 7)


@dataclass(frozen=True, eq=False)
class GainSet:
    """A loaded, re-checked gain file. Arrays are read-only.

    ``k``: ``(K_1, K_2)`` of ``u_eq = K e`` (units 1/s^2, 1/s); ``p_nominal``, ``p_noise``,
    ``p_noise_tight``: 2x2 shape matrices of the ellipsoids ``{e^T P^-1 e <= 1}`` (m^2, m^2/s,
    m^2/s^2); ``alpha`` the paper's alpha (``None`` if the design has none); ``tau``,
    ``tau_noise``, ``tau_noise_tight`` the S-procedure multipliers of each certificate (1/s);
    the design's disturbance and control bounds (m/s^2) and the noise bound ``diag E`` (m, m/s);
    the bounds the certificates imply: ``e1_max_m``, ``e2_max_m_s`` and the touchdown impulse
    ``impulse_bound_n_s = mass_kg * e2_max_m_s``; the sea state and wind the file was made
    for; ``provenance`` (read-only mapping); the file's ``path`` and the ``sha256`` of its bytes.
    """

    k: Array
    p_nominal: Array
    p_noise: Array
    p_noise_tight: Array
    alpha: float | None
    tau: tuple[float, ...]
    tau_noise: tuple[float, ...]
    tau_noise_tight: tuple[float, ...]
    delta_ship_m_s2: float
    delta_wind_m_s2: float
    u_max_m_s2: float
    noise_bound: Array
    e1_max_m: float
    e2_max_m_s: float
    impulse_bound_n_s: float
    mass_kg: float
    sea_state: int | None
    wind_kt: float | None
    objective: str
    control_bound: str
    schema: str
    provenance: Mapping[str, Any]
    path: Path
    sha256: str
    k_integral: float = 0.0
    """``K_3`` of ``u_eq = K e + K_3 z``, ``z_dot = e_1`` (1/s^3); 0 for a schema-1 file (the paper's law)."""
    integral_limit_m_s2: float = 0.0
    """The constant offset ``|K_3 z|`` the certificate allows (m/s^2; 0 without integral action)."""
    u_feedback_m_s2: float | None = None
    """Schema 2: the feedback's share of the control bound (eq. 27 holds with it)."""
    control_rate_hz: float | None = None
    """Schema 2: the control rate the design was made for (Hz)."""
    command_delay_s: float | None = None
    """Schema 2: the command delay the design was made for (s)."""
    command_noise_bound: Array | None = None
    """Schema 2.1: the noise ``E_c`` (m, m/s) the control bound counts, the 3-sigma the relative
    estimator leaves (None: the certificates' ``noise_bound``); such a file flies only with an
    estimator that leaves at most that (``companion.gain_fit.estimator_loop_refusal``)."""
    p_augmented: Mapping[str, Array] | None = None
    """Schema 2: the 3x3 shape matrices ``nominal``, ``noise``, ``noise_tight`` of the augmented
    state ``(e_1, e_2, z - z*)``; ``p_nominal`` ... are then their (e_1, e_2) projections."""

    @property
    def has_integral(self) -> bool:
        return self.k_integral != 0.0

    @property
    def closed_loop_eigenvalues(self) -> NDArray[np.inexact[Any]]:
        """Eigenvalues of ``A + B K`` (1/s): a complex array, or a real one when all are real."""
        return np.linalg.eigvals(ellipsoid.closed_loop(self.k))

    def u_eq(self, e: Any) -> Array:
        """``u_eq = K e`` (eq. 11) for errors of shape ``(..., 2)`` (m, m/s) -> m/s^2."""
        return np.asarray(e, dtype=float) @ self.k

    def lyapunov_value(self, e: Any, which: str = "noise_tight") -> Array:
        """``V = e^T P^-1 e`` for one of the ellipsoids (``nominal``, ``noise``, ``noise_tight``)."""
        p = {"nominal": self.p_nominal, "noise": self.p_noise, "noise_tight": self.p_noise_tight}[which]
        return ellipsoid.lyapunov_value(p, e)


def _gains_dir() -> Path:
    try:
        spec = importlib.util.find_spec("gains")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise GainFileError("package 'gains' not found: cannot locate the shipped gain files "
                            "(install the project, or pass a gain file path)")
    return Path(list(spec.submodule_search_locations)[0])


def default_gain_file_path() -> Path:
    """``gains/paper_ss6.yaml``, found with ``importlib.util.find_spec`` (no gains code runs)."""
    return _gains_dir() / PAPER_GAIN_FILE_NAME


def sea_state_gain_file_path(sea_state: int) -> Path:
    """The shipped gain file for a WMO sea state 3-7: ``gains/files/ss<N>.yaml``."""
    if isinstance(sea_state, bool) or not isinstance(sea_state, int) or sea_state not in SEA_STATES:
        raise GainFileError(f"sea_state={sea_state!r}: expected one of {', '.join(map(str, SEA_STATES))} "
                            "(gain files are shipped for sea states 3 to 7)")
    return _gains_dir() / "files" / f"ss{sea_state}.yaml"


class _Reader:
    """Typed access to the YAML mapping with one-line errors naming the file and key."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, what: str) -> GainFileError:
        return GainFileError(f"{self.path}: {what}")

    def mapping(self, data: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            raise self.fail(f"key {key}: expected a mapping, got {type(data).__name__}")
        return data

    def get(self, data: Mapping[str, Any], key: str, where: str = "") -> Any:
        if key not in data:
            raise self.fail(f"key {where}{key} is missing")
        return data[key]

    @overload
    def number(self, value: Any, key: str, *, ge: float | None = None, gt: float | None = None,
               unit: str = "", optional: Literal[False] = False) -> float: ...

    @overload
    def number(self, value: Any, key: str, *, ge: float | None = None, gt: float | None = None,
               unit: str = "", optional: bool) -> float | None: ...

    def number(self, value: Any, key: str, *, ge: float | None = None, gt: float | None = None,
               unit: str = "", optional: bool = False) -> float | None:
        if value is None and optional:
            return None
        rng = f" >= {ge:g}" if ge is not None else (f" > {gt:g}" if gt is not None else "")
        expect = f"a finite number{rng}" + (f" ({unit})" if unit else "")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
            raise self.fail(f"key {key}: expected {expect}, got {value!r}")
        v = float(value)
        if (ge is not None and v < ge) or (gt is not None and v <= gt):
            raise self.fail(f"key {key}: expected {expect}, got {value!r}")
        return v

    def vector(self, value: Any, key: str, length: int, *, ge: float | None = None,
               gt: float | None = None, unit: str = "") -> Array:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(f"key {key}: expected a list of {length} numbers" + (f" ({unit})" if unit else "")
                            + f", got {value!r}")
        return np.array([self.number(v, f"{key}[{i}]", ge=ge, gt=gt, unit=unit) for i, v in enumerate(value)])

    def matrix(self, value: Any, key: str, n: int = 2) -> Array:
        if (not isinstance(value, (list, tuple)) or len(value) != n
                or not all(isinstance(r, (list, tuple)) and len(r) == n for r in value)):
            raise self.fail(f"key {key}: expected a {n}x{n} list of lists, got {value!r}")
        return np.array([[self.number(v, f"{key}[{i}][{j}]") for j, v in enumerate(r)]
                         for i, r in enumerate(value)])


def _ro(a: Array) -> Array:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def load_gain_file(path: str | Path, *, rtol: float = ellipsoid.DEFAULT_RTOL) -> GainSet:
    """Read, validate and re-check a gain file; :class:`GainFileError` (one line) if it fails."""
    p = Path(path)
    rd = _Reader(p)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise rd.fail("file not found (expected a gain file written by synth-gains)") from None
    except OSError as exc:
        raise rd.fail(f"cannot read: {exc.strerror}") from None
    digest = hashlib.sha256(raw).hexdigest()
    try:
        data = yaml.safe_load(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise rd.fail("not UTF-8 text (expected a YAML gain file)") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise rd.fail(f"malformed YAML{at}: {getattr(exc, 'problem', None) or 'syntax error'}") from None
    if not isinstance(data, Mapping):
        raise rd.fail(f"expected a YAML mapping (a gain file), got {type(data).__name__}")

    schema = rd.get(data, "schema")
    m = re.fullmatch(re.escape(SCHEMA_PREFIX) + r"(\d+)(\.\d+)*", str(schema)) if isinstance(schema, str) else None
    if m is None or int(m.group(1)) not in (SUPPORTED_MAJOR, INTEGRAL_MAJOR):
        raise rd.fail(f"key schema: expected '{SCHEMA_PREFIX}{SUPPORTED_MAJOR}' or "
                      f"'{SCHEMA_PREFIX}{INTEGRAL_MAJOR}', got {schema!r}")
    integral = int(m.group(1)) == INTEGRAL_MAJOR

    design = rd.mapping(rd.get(data, "design"), "design")

    def dget(key: str) -> Any:
        return rd.get(design, key, "design.")

    alpha = rd.number(dget("alpha"), "design.alpha", gt=0.0, unit="1/s", optional=True)
    tau = tuple(float(x) for x in rd.vector(dget("tau"), "design.tau", 2, gt=0.0, unit="1/s"))
    tau_noise = tuple(float(x) for x in rd.vector(dget("tau_noise"), "design.tau_noise", 3, gt=0.0, unit="1/s"))
    tau_tight = tuple(float(x) for x in rd.vector(dget("tau_noise_tight"), "design.tau_noise_tight", 3, gt=0.0, unit="1/s"))
    d_ship = rd.number(dget("delta_ship_m_s2"), "design.delta_ship_m_s2", ge=0.0, unit="m/s^2")
    d_wind = rd.number(dget("delta_wind_m_s2"), "design.delta_wind_m_s2", ge=0.0, unit="m/s^2")
    assert d_ship is not None and d_wind is not None
    if d_ship == 0.0 and d_wind == 0.0:
        raise rd.fail("keys design.delta_ship_m_s2 and design.delta_wind_m_s2 are both 0: "
                      "expected at least one disturbance bound > 0 (m/s^2)")
    u_max = rd.number(dget("u_max_m_s2"), "design.u_max_m_s2", gt=0.0, unit="m/s^2")
    noise_bound = rd.vector(dget("noise_bound"), "design.noise_bound", 2, ge=0.0, unit="m, m/s")
    sea = dget("sea_state")
    if sea is not None and (isinstance(sea, bool) or not isinstance(sea, int) or not 0 <= sea <= 9):
        raise rd.fail(f"key design.sea_state: expected an integer 0-9 (WMO code) or null, got {sea!r}")
    wind_kt = rd.number(dget("wind_kt"), "design.wind_kt", ge=0.0, unit="kt", optional=True)
    objective = dget("objective")
    if not isinstance(objective, str):
        raise rd.fail(f"key design.objective: expected a string, got {objective!r}")
    control_bound = design.get("control_bound", "nominal")
    if control_bound not in ("nominal", "noise", "none"):
        raise rd.fail(f"key design.control_bound: expected one of nominal, noise, none, got {control_bound!r}")

    k = rd.vector(rd.get(data, "K"), "K", 2, unit="1/s^2, 1/s")
    if integral:
        return _load_integral(rd, data, design, k, raw_meta={
            "alpha": alpha, "tau": tau, "tau_noise": tau_noise, "tau_tight": tau_tight, "d_ship": d_ship,
            "d_wind": d_wind, "u_max": u_max, "noise_bound": noise_bound, "sea": sea, "wind_kt": wind_kt,
            "objective": objective, "control_bound": control_bound, "schema": str(schema), "digest": digest},
            rtol=rtol)
    sa = ellipsoid.spectral_abscissa(ellipsoid.closed_loop(k))
    if not sa < 0.0:
        raise rd.fail(f"key K: K={k.tolist()} does not stabilise the plant "
                      f"(max Re eig(A + B K) = {sa:.6g}, expected < 0: K_1 < 0 and K_2 < 0)")

    mats = {name: rd.matrix(rd.get(data, name), name) for name in ("P_nominal", "P_noise", "P_noise_tight")}
    for name, pm in mats.items():
        scale = float(np.max(np.abs(pm)))
        if float(np.max(np.abs(pm - pm.T))) > 1e-9 * max(scale, 1e-300):
            raise rd.fail(f"key {name}: expected a symmetric matrix, got {pm.tolist()}")
        lam = np.linalg.eigvalsh(pm)
        if not lam[0] > 1e-12 * max(lam[-1], 0.0) or not lam[-1] > 0.0:
            raise rd.fail(f"key {name}: not positive definite (eigenvalues {lam.tolist()})")

    ds = ellipsoid.heave_disturbances(d_ship, d_wind)
    cols = ds + [ellipsoid.noise_input_matrix(k, noise_bound)]
    checks = {
        "P_nominal": ellipsoid.check_certificate(
            k, mats["P_nominal"], ds, tau, u_max=u_max if control_bound == "nominal" else None, rtol=rtol),
        "P_noise": ellipsoid.check_certificate(k, mats["P_noise"], cols, tau_noise, rtol=rtol),
        "P_noise_tight": ellipsoid.check_certificate(k, mats["P_noise_tight"], cols, tau_tight, rtol=rtol),
    }
    tau_key = {"P_nominal": "design.tau", "P_noise": "design.tau_noise", "P_noise_tight": "design.tau_noise_tight"}
    for name, c in checks.items():
        if not c.ok:
            raise rd.fail(f"key {name}: certificate does not hold with K and {tau_key[name]}: "
                          f"{c.describe_failure()}")

    e1, e2, imp, mass = _read_bounds(rd, data, mats)

    prov = rd.mapping(rd.get(data, "provenance"), "provenance")
    return GainSet(
        k=_ro(k), p_nominal=_ro(mats["P_nominal"]), p_noise=_ro(mats["P_noise"]),
        p_noise_tight=_ro(mats["P_noise_tight"]), alpha=alpha, tau=tau, tau_noise=tau_noise,
        tau_noise_tight=tau_tight, delta_ship_m_s2=d_ship, delta_wind_m_s2=d_wind,
        u_max_m_s2=float(u_max), noise_bound=_ro(noise_bound), e1_max_m=e1, e2_max_m_s=e2,
        impulse_bound_n_s=imp, mass_kg=mass, sea_state=sea, wind_kt=wind_kt, objective=objective,
        control_bound=control_bound, schema=str(schema),
        provenance=types.MappingProxyType(dict(prov)), path=p.resolve(), sha256=digest,
    )


def _read_bounds(rd: _Reader, data: Mapping[str, Any], mats: Mapping[str, Array]) -> tuple[float, float, float, float]:
    """The file's ``bounds`` (e1, e2, impulse, mass), each checked against what the certified
    noise ellipsoids give (their (e1, e2) entries: the paper's 2x2 and the augmented 3x3 alike)."""
    bounds = rd.mapping(rd.get(data, "bounds"), "bounds")
    e1 = rd.number(rd.get(bounds, "e1_max_m", "bounds."), "bounds.e1_max_m", gt=0.0, unit="m")
    e2 = rd.number(rd.get(bounds, "e2_max_m_s", "bounds."), "bounds.e2_max_m_s", gt=0.0, unit="m/s")
    imp = rd.number(rd.get(bounds, "impulse_bound_n_s", "bounds."), "bounds.impulse_bound_n_s", gt=0.0, unit="N s")
    mass = rd.number(rd.get(bounds, "mass_kg", "bounds."), "bounds.mass_kg", gt=0.0, unit="kg")
    assert e1 is not None and e2 is not None and imp is not None and mass is not None
    e1_cert = min(math.sqrt(mats[n][0, 0]) for n in ("P_noise", "P_noise_tight"))
    e2_cert = min(math.sqrt(mats[n][1, 1]) for n in ("P_noise", "P_noise_tight"))
    slack = 1.0 - 1e-9
    if e1 < e1_cert * slack:
        raise rd.fail(f"key bounds.e1_max_m: {e1!r} m is smaller than the certified {e1_cert:.6g} m")
    if e2 < e2_cert * slack:
        raise rd.fail(f"key bounds.e2_max_m_s: {e2!r} m/s is smaller than the certified {e2_cert:.6g} m/s")
    if imp < mass * e2 * slack:
        raise rd.fail(f"key bounds.impulse_bound_n_s: {imp!r} N s is below mass_kg * e2_max_m_s = {mass * e2:.6g} N s")
    return e1, e2, imp, mass


def _check_spd(rd: _Reader, name: str, pm: Array) -> None:
    scale = float(np.max(np.abs(pm)))
    if float(np.max(np.abs(pm - pm.T))) > 1e-9 * max(scale, 1e-300):
        raise rd.fail(f"key {name}: expected a symmetric matrix, got {pm.tolist()}")
    lam = np.linalg.eigvalsh(pm)
    if not lam[0] > 1e-12 * max(lam[-1], 0.0) or not lam[-1] > 0.0:
        raise rd.fail(f"key {name}: not positive definite (eigenvalues {lam.tolist()})")


def _load_integral(rd: _Reader, data: Mapping[str, Any], design: Mapping[str, Any], k: Array,
                   raw_meta: dict[str, Any], rtol: float) -> GainSet:
    """The schema-2 part of :func:`load_gain_file`: the augmented certificates re-checked with
    ``(A_AUG, B_AUG)``, the control bound of eq. 27 with the feedback share ``u_feedback_m_s2``,
    and ``u_feedback + integral_limit + |K E|_2 <= u_max`` (the thrust margin shared)."""
    mt = raw_meta
    k3_val = rd.number(rd.get(data, "K_integral"), "K_integral", unit="1/s^3")
    if not k3_val < 0.0:
        raise rd.fail(f"key K_integral: expected a number < 0 (1/s^3), got {k3_val!r}")
    k3 = np.array([k[0], k[1], k3_val])
    sa = ellipsoid.spectral_abscissa(ellipsoid.closed_loop(k3, ellipsoid.A_AUG, ellipsoid.B_AUG))
    if not sa < 0.0:
        raise rd.fail(f"keys K, K_integral: K={k3.tolist()} does not stabilise the augmented plant "
                      f"(max Re eig = {sa:.6g}, expected < 0)")

    def dnum(key: str, **kw: Any) -> float:
        v = rd.number(rd.get(design, key, "design."), f"design.{key}", **kw)
        assert v is not None
        return float(v)

    lim = dnum("integral_limit_m_s2", ge=0.0, unit="m/s^2")
    u_fb = dnum("u_feedback_m_s2", gt=0.0, unit="m/s^2")
    rate = dnum("control_rate_hz", gt=0.0, unit="Hz")
    delay = dnum("command_delay_s", ge=0.0, unit="s")
    e = mt["noise_bound"]
    # schema 2.1: the control bound may count the noise the relative estimator leaves (E_c <= E),
    # valid only with that estimator on (companion.gain_fit.estimator_loop_refusal checks the profile)
    e_cmd: Array | None = None
    if "command_noise_bound" in design:
        e_cmd = rd.vector(design["command_noise_bound"], "design.command_noise_bound", 2, ge=0.0, unit="m, m/s")
        if np.any(e_cmd > e * (1.0 + 1e-12)):
            raise rd.fail(f"key design.command_noise_bound: {e_cmd.tolist()} exceeds design.noise_bound "
                          f"{e.tolist()} (expected E_c <= E)")
    e_c = e if e_cmd is None else e_cmd
    u_noise = float(math.hypot(k3[0] * e_c[0], k3[1] * e_c[1]))
    if u_fb + lim + u_noise > mt["u_max"] * (1.0 + 1e-9):
        which = "E" if e_cmd is None else "E_c"
        raise rd.fail(f"keys design.u_feedback_m_s2 + integral_limit_m_s2 + |K {which}| = {u_fb:.4g} + {lim:.4g} + "
                      f"{u_noise:.4g} m/s^2 exceed design.u_max_m_s2 = {mt['u_max']:.4g} m/s^2")
    mats = {name: rd.matrix(rd.get(data, name), name, 3) for name in ("P_nominal", "P_noise", "P_noise_tight")}
    for name, pm in mats.items():
        _check_spd(rd, name, pm)
    for key, want in (("design.tau", 2), ("design.tau_noise", 3), ("design.tau_noise_tight", 3)):
        got = {"design.tau": mt["tau"], "design.tau_noise": mt["tau_noise"], "design.tau_noise_tight": mt["tau_tight"]}[key]
        if len(got) != want:  # pragma: no cover - the vectors were read with these lengths
            raise rd.fail(f"key {key}: expected {want} values")
    ds = ellipsoid.augmented_disturbances(mt["d_ship"], mt["d_wind"])
    cols = ds + [ellipsoid.augmented_noise_input_matrix(k3, e)]
    a, b = ellipsoid.A_AUG, ellipsoid.B_AUG
    checks = {
        "P_nominal": ellipsoid.check_certificate(k3, mats["P_nominal"], ds, mt["tau"], u_max=u_fb, a=a, b=b, rtol=rtol),
        "P_noise": ellipsoid.check_certificate(k3, mats["P_noise"], cols, mt["tau_noise"], a=a, b=b, rtol=rtol),
        "P_noise_tight": ellipsoid.check_certificate(k3, mats["P_noise_tight"], cols, mt["tau_tight"], a=a, b=b,
                                                     rtol=rtol),
    }
    tau_key = {"P_nominal": "design.tau", "P_noise": "design.tau_noise", "P_noise_tight": "design.tau_noise_tight"}
    for name, c in checks.items():
        if not c.ok:
            raise rd.fail(f"key {name}: augmented certificate does not hold with K, K_integral and "
                          f"{tau_key[name]}: {c.describe_failure()}")
    e1, e2, imp, mass = _read_bounds(rd, data, mats)
    prov = rd.mapping(rd.get(data, "provenance"), "provenance")
    proj = {n: _ro(ellipsoid.project(mats[n])) for n in mats}
    return GainSet(
        k=_ro(k), p_nominal=proj["P_nominal"], p_noise=proj["P_noise"], p_noise_tight=proj["P_noise_tight"],
        alpha=mt["alpha"], tau=mt["tau"], tau_noise=mt["tau_noise"], tau_noise_tight=mt["tau_tight"],
        delta_ship_m_s2=mt["d_ship"], delta_wind_m_s2=mt["d_wind"], u_max_m_s2=float(mt["u_max"]),
        noise_bound=_ro(e), e1_max_m=e1, e2_max_m_s=e2, impulse_bound_n_s=imp, mass_kg=mass,
        sea_state=mt["sea"], wind_kt=mt["wind_kt"], objective=mt["objective"], control_bound=mt["control_bound"],
        schema=mt["schema"], provenance=types.MappingProxyType(dict(prov)), path=rd.path.resolve(),
        sha256=mt["digest"], k_integral=float(k3_val), integral_limit_m_s2=lim, u_feedback_m_s2=u_fb,
        control_rate_hz=rate, command_delay_s=delay, command_noise_bound=None if e_cmd is None else _ro(e_cmd),
        p_augmented=types.MappingProxyType({"nominal": _ro(mats["P_nominal"]), "noise": _ro(mats["P_noise"]),
                                            "noise_tight": _ro(mats["P_noise_tight"])}),
    )
