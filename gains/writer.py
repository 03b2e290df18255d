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
