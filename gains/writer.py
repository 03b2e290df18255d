"""Write the versioned YAML gain file that :func:`companion.gainfile.load_gain_file` reads.

The format is documented in ``docs/gain-file.md`` ("Gain file format"). The writer re-checks
every certificate with :func:`companion.ellipsoid.check_certificate` before writing (the loader
repeats the same checks), and takes the touchdown bounds from the tightest noise certificate it
writes.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import platform
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from companion import ellipsoid
from companion.constants import KNOT_M_S
from gains import __version__ as GAINS_VERSION
from gains.result import DesignResult, SynthesisError

SCHEMA = "shipdeck-gains/1"
"""Schema id: ``shipdeck-gains/<major>``. The loader accepts major version 1."""


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def inputs_sha256(inputs: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON of the design inputs (sorted keys, floats as repr)."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def provenance(inputs: Mapping[str, Any], solver: str, command: str | None = None) -> dict[str, Any]:
    """Tool and library versions, the UTC date and the hash of the inputs."""
    solver_dist = {"CLARABEL": "clarabel", "SCS": "scs"}.get(solver.upper(), solver.lower())
    out: dict[str, Any] = {
        "tool": f"synth-gains {GAINS_VERSION} (tools.synth_gains)",
        "gains_version": GAINS_VERSION,
        "cvxpy_version": _version("cvxpy"),
        "solver": solver,
        "solver_version": _version(solver_dist),
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "date_utc": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
        "inputs_sha256": inputs_sha256(inputs),
        "inputs": dict(inputs),
    }
    if command:
        out["command"] = command
    return out


def _mat(p: Any) -> list[list[float]]:
    a = np.asarray(p, dtype=float)
    return [[float(v) for v in row] for row in a]


def _floats(v: Iterable[float]) -> list[float]:
    return [float(x) for x in v]


def _clean(x: float) -> float:
    """An input value at 15 significant digits (0.084, not 0.08399999999999999)."""
    return float(f"{float(x):.15g}")


@dataclass(frozen=True)
class GainDocument:
    """Everything a gain file holds, before it is turned into YAML."""

    k: np.ndarray
    nominal: DesignResult
    noise: DesignResult
    noise_tight: DesignResult
    alpha: float | None
    delta_ship_m_s2: float
    delta_wind_m_s2: float
    u_max_m_s2: float
    noise_bound: tuple[float, float]
    mass_kg: float
    objective: str
    sea_state: int | None = None
    wind_kt: float | None = None
    control_bound: str = "nominal"
    notes: str = ""


def check_document(doc: GainDocument) -> None:
    """Re-check every certificate of the document in numpy; raise :class:`SynthesisError`."""
    ds = ellipsoid.heave_disturbances(doc.delta_ship_m_s2, doc.delta_wind_m_s2)
    if not ellipsoid.is_stabilising(doc.k):
        raise SynthesisError(f"K={np.ravel(doc.k).tolist()} does not stabilise the plant")
    cols = ds + [ellipsoid.noise_input_matrix(doc.k, doc.noise_bound)]
    u = doc.u_max_m_s2 if doc.control_bound == "nominal" else None
    checks = {
        "P_nominal": ellipsoid.check_certificate(doc.k, doc.nominal.p, ds, doc.nominal.taus, u_max=u),
        "P_noise": ellipsoid.check_certificate(doc.k, doc.noise.p, cols, doc.noise.taus),
        "P_noise_tight": ellipsoid.check_certificate(doc.k, doc.noise_tight.p, cols, doc.noise_tight.taus),
    }
    for name, c in checks.items():
        if not c.ok:
            raise SynthesisError(f"{name} does not pass the numpy re-check: {c.describe_failure()}")


def tightest_bounds(doc: GainDocument) -> dict[str, Any]:
    """Bounds on ``|e_1|``, ``|e_2|`` and the touchdown impulse ``m |e_2|`` from the noise
    certificates (the flown loop has noise): the smallest ``sqrt(P[i, i])`` of ``P_noise`` and
    ``P_noise_tight``, each certified invariant."""
    cands = {"P_noise": doc.noise.p, "P_noise_tight": doc.noise_tight.p}
    e1_name = min(cands, key=lambda n: cands[n][0, 0])
    e2_name = min(cands, key=lambda n: cands[n][1, 1])
    e1 = math.sqrt(float(cands[e1_name][0, 0]))
    e2 = math.sqrt(float(cands[e2_name][1, 1]))
    pn = doc.nominal.p
    return {
        "e1_max_m": e1,
        "e2_max_m_s": e2,
        "impulse_bound_n_s": doc.mass_kg * e2,
        "mass_kg": float(doc.mass_kg),
        "from": {"e1_max_m": e1_name, "e2_max_m_s": e2_name},
        "paper_form": {
            "e1_max_m": math.sqrt(float(doc.noise.p[0, 0])),
            "e2_max_m_s": math.sqrt(float(doc.noise.p[1, 1])),
            "impulse_bound_n_s": doc.mass_kg * math.sqrt(float(doc.noise.p[1, 1])),
        },
        "nominal": {
            "e1_max_m": math.sqrt(float(pn[0, 0])),
            "e2_max_m_s": math.sqrt(float(pn[1, 1])),
        },
    }


def to_mapping(doc: GainDocument, prov: Mapping[str, Any]) -> dict[str, Any]:
    """The YAML mapping of a gain file (names as documented in docs/gain-file.md)."""
    check_document(doc)
    design: dict[str, Any] = {
        "objective": doc.objective,
        "alpha": None if doc.alpha is None else float(doc.alpha),
        "tau": _floats(doc.nominal.taus),
        "tau_noise": _floats(doc.noise.taus),
        "tau_noise_tight": _floats(doc.noise_tight.taus),
        "delta_ship_m_s2": _clean(doc.delta_ship_m_s2),
        "delta_wind_m_s2": _clean(doc.delta_wind_m_s2),
        "u_max_m_s2": _clean(doc.u_max_m_s2),
        "control_bound": doc.control_bound,
        "noise_bound": [_clean(v) for v in doc.noise_bound],
        "sea_state": doc.sea_state,
        "wind_kt": None if doc.wind_kt is None else float(doc.wind_kt),
        "wind_m_s": None if doc.wind_kt is None else float(doc.wind_kt) * KNOT_M_S,
    }
    if doc.notes:
        design["notes"] = doc.notes
    eig = np.linalg.eigvals(ellipsoid.closed_loop(doc.k))
    return {
        "schema": SCHEMA,
        "design": design,
        "K": _floats(np.ravel(doc.k)),
        "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in sorted(eig, key=lambda z: z.real)],
        "P_nominal": _mat(doc.nominal.p),
        "P_noise": _mat(doc.noise.p),
        "P_noise_tight": _mat(doc.noise_tight.p),
        "bounds": tightest_bounds(doc),
        "provenance": dict(prov),
    }


_HEADER = """\
# Invariant-ellipsoid heave gains for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Gain file format").
# u_eq = K e with e = (e1 [m], e2 [m/s]); ellipsoids {e : e^T P^-1 e <= 1} (P is the SDP variable).
# The companion re-checks every certificate below when it loads this file.
"""


def dump_yaml(mapping: Mapping[str, Any]) -> str:
    """YAML text of a gain file (matrices in flow style, floats at full precision)."""
    return _HEADER + yaml.safe_dump(dict(mapping), sort_keys=False, default_flow_style=None, width=100)


def write_gain_file(path: str | Path, doc: GainDocument, prov: Mapping[str, Any]) -> Path:
    """Re-check the document's certificates and write it as YAML to ``path``."""
    text = dump_yaml(to_mapping(doc, prov))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)
    return out


# -- schema 2: the heave law with integral action (gains/integral.py) --------------------------

SCHEMA_INTEGRAL = "shipdeck-gains/2"
SCHEMA_INTEGRAL_COMMAND_NOISE = "shipdeck-gains/2.1"
"""Schema 2 with ``design.command_noise_bound``: the control bound counts the noise the relative
estimator leaves (docs/gain-file.md); a 2.0 reader re-checks it with the raw ``E`` and refuses."""
"""Schema id of a gain file with integral action: ``K`` stays ``(K_1, K_2)``, ``K_integral`` is
``K_3`` and the three ``P`` are 3x3 (the augmented state ``(e_1, e_2, z - z*)``); the loader
accepts majors 1 and 2 (a major-1 file flies the paper's law)."""


def integral_mapping(res: Any, *, delta_ship_m_s2: float, delta_wind_m_s2: float, u_max_m_s2: float,
                     noise_bound: tuple[float, float], mass_kg: float, sea_state: int | None,
                     wind_kt: float | None, phase_budget_rad: float, notes: str,
                     prov: Mapping[str, Any], objective: str = "integral",
                     command_noise_from: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The YAML mapping of a schema-2 gain file for a :class:`gains.integral.IntegralResult`
    (every certificate re-checked in numpy first, as the loader will)."""
    k3 = np.asarray(res.k, dtype=float).ravel()
    ds = ellipsoid.augmented_disturbances(delta_ship_m_s2, delta_wind_m_s2)
    cols = ds + [ellipsoid.augmented_noise_input_matrix(k3, noise_bound)]
    a, b = ellipsoid.A_AUG, ellipsoid.B_AUG
    checks = {
        "P_nominal": ellipsoid.check_certificate(k3, res.nominal.p, ds, res.nominal.taus, u_max=res.u_fb_m_s2, a=a, b=b),
        "P_noise": ellipsoid.check_certificate(k3, res.noise.p, cols, res.noise.taus, a=a, b=b),
        "P_noise_tight": ellipsoid.check_certificate(k3, res.noise_tight.p, cols, res.noise_tight.taus, a=a, b=b),
    }
    for name, c in checks.items():
        if not c.ok:
            raise SynthesisError(f"{name} does not pass the numpy re-check: {c.describe_failure()}")
    pn, pz, pt = (np.asarray(x.p, dtype=float) for x in (res.nominal, res.noise, res.noise_tight))
    cands = {"P_noise": pz, "P_noise_tight": pt}
    e1_name = min(cands, key=lambda n: cands[n][0, 0])
    e2_name = min(cands, key=lambda n: cands[n][1, 1])
    e1 = math.sqrt(float(cands[e1_name][0, 0]))
    e2 = math.sqrt(float(cands[e2_name][1, 1]))
    design: dict[str, Any] = {
        "objective": "integral",
        "alpha": float(res.alpha),
        "tau": _floats(res.nominal.taus),
        "tau_noise": _floats(res.noise.taus),
        "tau_noise_tight": _floats(res.noise_tight.taus),
        "delta_ship_m_s2": _clean(delta_ship_m_s2),
        "delta_wind_m_s2": _clean(delta_wind_m_s2),
        "u_max_m_s2": _clean(u_max_m_s2),
        "control_bound": "nominal",
        "noise_bound": [_clean(v) for v in noise_bound],
        "sea_state": sea_state,
        "wind_kt": None if wind_kt is None else float(wind_kt),
        "wind_m_s": None if wind_kt is None else float(wind_kt) * KNOT_M_S,
        "integral_limit_m_s2": float(res.integral_limit_m_s2),
        "u_feedback_m_s2": float(res.u_fb_m_s2),
        "noise_command_m_s2": float(res.noise_command_m_s2),
        "control_rate_hz": float(res.control_rate_hz),
        "command_delay_s": float(res.command_delay_s),
        "phase_budget_rad": float(phase_budget_rad),
        "bandwidth_rad_s": float(res.bandwidth_rad_s),
        "discrete_spectral_radius": float(res.discrete_spectral_radius),
    }
    if notes:
        design["notes"] = notes
    schema = SCHEMA_INTEGRAL
    e_c = getattr(res, "command_noise_bound", None)
    if e_c is not None and all(math.isfinite(v) for v in e_c) and any(
            abs(float(x) - float(y)) > 0.0 for x, y in zip(e_c, noise_bound, strict=True)):
        # schema 2.1: the control bound counts the noise the relative estimator leaves (E_c < E)
        schema = SCHEMA_INTEGRAL_COMMAND_NOISE
        design["command_noise_bound"] = [float(v) for v in e_c]
        if command_noise_from:
            design["command_noise_from"] = dict(command_noise_from)
    design["objective"] = str(objective)
    eig = np.linalg.eigvals(ellipsoid.closed_loop(k3, a, b))
    return {
        "schema": schema,
        "design": design,
        "K": _floats(k3[:2]),
        "K_integral": float(k3[2]),
        "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in sorted(eig, key=lambda z: z.real)],
        "P_nominal": _mat(pn),
        "P_noise": _mat(pz),
        "P_noise_tight": _mat(pt),
        "bounds": {
            "e1_max_m": e1, "e2_max_m_s": e2, "impulse_bound_n_s": float(mass_kg) * e2, "mass_kg": float(mass_kg),
            "from": {"e1_max_m": e1_name, "e2_max_m_s": e2_name},
            "paper_form": {"e1_max_m": math.sqrt(float(pz[0, 0])), "e2_max_m_s": math.sqrt(float(pz[1, 1])),
                           "impulse_bound_n_s": float(mass_kg) * math.sqrt(float(pz[1, 1]))},
            "nominal": {"e1_max_m": math.sqrt(float(pn[0, 0])), "e2_max_m_s": math.sqrt(float(pn[1, 1]))},
        },
        "provenance": dict(prov),
    }


_HEADER_INTEGRAL = """\
# Invariant-ellipsoid heave gains WITH INTEGRAL ACTION for the ship-deck landing companion.
# Written by synth-gains (tools/synth_gains.py); format: docs/gain-file.md ("Schema 2").
# u_eq = K e + K_integral z, z_dot = e1; ellipsoids {x : x^T P^-1 x <= 1} of x = (e1, e2, z - z*).
# The companion re-checks every certificate below when it loads this file.
"""


def write_mapping(path: str | Path, mapping: Mapping[str, Any]) -> Path:
    """Write an already checked mapping (schema 1 or 2) as YAML to ``path``."""
    header = _HEADER_INTEGRAL if mapping.get("schema") in (SCHEMA_INTEGRAL, SCHEMA_INTEGRAL_COMMAND_NOISE) else _HEADER
    text = header + yaml.safe_dump(dict(mapping), sort_keys=False, default_flow_style=None, width=100)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)
    return out
