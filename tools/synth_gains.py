"""``synth-gains``: design invariant-ellipsoid heave gains and write the gain file.

Examples::

    synth-gains --output gains/paper_ss6.yaml                  # the paper's Section IV.B design
    synth-gains --sea-state 6 --objective critical-alpha --output gains/files/ss6.yaml
    synth-gains --sea-state 6 --wind-kt 30 --objective noise-optimal --json
    synth-gains --sweep 0.2:6:200 --plot figs/                 # the paper's Figs. 2 and 4

Inputs are resolved in this order, later ones winning: the paper's recovered design
(alpha = 2, Delta_1 = 2.9948, Delta_2 = 0.084, u_max = 6.1184 m/s^2, E = diag(0.141, 0.141),
m = 1.25 kg, sea state 6 at 30 kt), then ``--config FILE.yaml``, then the sea model's bounds if a
sea state is given (``--sea-state N``: the most probable sea of code N; with ``--wind-kt W`` the
fully developed sea of that wind, which must be of state N; the vehicle file gives the mass,
``K_w`` and ``u_max = (T/W - 1) g``), then the explicit options ``--alpha``, ``--delta-ship``,
``--delta-wind``, ``--u-max``, ``--noise``, ``--mass``.

Objectives: ``nominal`` (eqs. 24 + 27 at ``--alpha``), ``critical-alpha`` (Section III.B: the
alpha of the smallest noise-expanded ellipsoid along the sweep), ``noise-optimal`` and
``touchdown`` (the outer search over ``K`` of :mod:`gains.optimize`), ``integral`` (beyond the
paper, :mod:`gains.integral`: integral action, a bandwidth limit from ``--control-rate-hz`` and
``--command-delay-s``, the control bound counting the noise-driven command and the integrator's
share ``--hover-error``; a schema-2 gain file). The default objective is ``nominal`` with the
paper's inputs (the reproduction) and ``integral`` with ``--sea-state`` (a design that flies).

Exit status: 0 on success, 2 with one line on stderr for bad input (including an infeasible
design, whose message gives the smallest feasible ``u_max``), 1 if the solver fails.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import yaml

from companion.constants import GRAVITY_M_S2, KNOT_M_S
from companion.errors import ShipLandingError

log = logging.getLogger(__name__)

OBJECTIVE_CHOICES = ("nominal", "critical-alpha", "noise-optimal", "touchdown", "integral", "integral-noise-optimal")
INTEGRAL_OBJECTIVES = ("integral", "integral-noise-optimal")
DEFAULT_CONTROL_RATE_HZ = 50.0
"""The profile's control rate (companion/data/profile_paper.yaml ``control_rate_hz``)."""
DEFAULT_COMMAND_DELAY_S = 0.02
"""The command delay: the vehicle's motor time constant (vehicle_table1.yaml ``motor_time_constant_s``);
the zero-order hold's half period is added by the bandwidth rule (gains/integral.py)."""
DEFAULT_DESIGN_HOVER_ERROR = 0.1
"""The hover-thrust error (fraction) whose feed-forward offset the integral design certifies."""
DEFAULT_SWEEP = "0.2:6:59"
PLOT_SWEEP = "0.2:6:200"


class InputError(ValueError):
    """Bad command-line or config input (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (no usage block)
        sys.stderr.write(f"synth-gains: error: {message} (see synth-gains --help)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="synth-gains", description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, help="YAML file of design inputs (keys as the long options, "
                   "e.g. alpha, delta_ship_m_s2, delta_wind_m_s2, u_max_m_s2, noise_bound, sea_state, wind_kt)")
    p.add_argument("--alpha", type=float, help="tau_2 = tau_3 = alpha of eq. 24 (1/s), default 2")
    p.add_argument("--delta-ship", type=float, help="Delta_1, ship heave acceleration bound (m/s^2)")
    p.add_argument("--delta-wind", type=float, help="Delta_2, wind acceleration bound (m/s^2)")
    p.add_argument("--u-max", type=float, help="control bound u_max of eq. 27 (m/s^2)")
    p.add_argument("--noise", type=float, nargs=2, metavar=("E1", "E2"),
                   help="measurement noise bound diag(E): height (m) and vertical speed (m/s)")
    p.add_argument("--mass", type=float, help="vehicle mass for the impulse bound (kg)")
    p.add_argument("--sea-state", type=int, help="WMO sea state: take Delta_1, Delta_2 from the sea model")
    p.add_argument("--wind-kt", type=float, help="with --sea-state: the fully developed sea of this wind (kt)")
    p.add_argument("--k-sigma", type=float, help="sigma multiple of the heave acceleration bound (default 3)")
    p.add_argument("--vehicle", type=Path, help="vehicle parameter file (default companion/data/vehicle_table1.yaml)")
    p.add_argument("--objective", choices=OBJECTIVE_CHOICES, help="what to minimise (default nominal)")
    p.add_argument("--control-bound", choices=("nominal", "noise", "none"),
                   help="control bound of the optimized objectives (default nominal, as the paper)")
    p.add_argument("--solver", choices=("CLARABEL", "SCS"), help="SDP solver (default CLARABEL, SCS fallback)")
    p.add_argument("--control-rate-hz", type=float, help=f"integral: the control rate (default {DEFAULT_CONTROL_RATE_HZ:g} Hz)")
    p.add_argument("--command-delay-s", type=float,
                   help=f"integral: the command delay (default {DEFAULT_COMMAND_DELAY_S:g} s, the motor time constant)")
    p.add_argument("--hover-error", type=float,
                   help=f"integral: hover-thrust error (fraction) the certificate absorbs (default {DEFAULT_DESIGN_HOVER_ERROR:g})")
    p.add_argument("--estimator-profile", type=Path, metavar="PROFILE",
                   help="integral objectives: the control bound counts the noise this landing profile's relative "
                        "estimator leaves (3 sigma of its deck filter, E / 3 white noise in), not the raw E; the file "
                        "(schema 2.1) then flies only with that estimator (docs/gain-file.md)")
    p.add_argument("--sweep", metavar="A0:A1:N", help="sweep alpha (nominal and noise-expanded), with a progress bar")
    p.add_argument("--output", "-o", type=Path, help="write the gain file here")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write the paper's Fig. 2 and Fig. 4 as PNG into DIR")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    return p


# -- inputs ---------------------------------------------------------------------------------

def paper_defaults() -> dict[str, Any]:
    from gains import paper

    return {
        "alpha": paper.PAPER_ALPHA,
        "delta_ship_m_s2": paper.PAPER_DELTA_SHIP_M_S2,
        "delta_wind_m_s2": paper.PAPER_DELTA_WIND_M_S2,
        "u_max_m_s2": paper.PAPER_U_MAX_M_S2,
        "noise_bound": list(paper.PAPER_NOISE_BOUND),
        "mass_kg": paper.PAPER_MASS_KG,
        "sea_state": paper.PAPER_SEA_STATE,
        "wind_kt": paper.PAPER_WIND_KT,
        "objective": "nominal",
        "control_bound": "nominal",
        "solver": "CLARABEL",
        "k_sigma": 3.0,
        "source": "paper Section IV.B (recovered bounds, docs/reproduction.md)",
    }


_CONFIG_KEYS = {
    "alpha": ("number", "1/s"), "delta_ship_m_s2": ("number", "m/s^2"), "delta_wind_m_s2": ("number", "m/s^2"),
    "u_max_m_s2": ("number", "m/s^2"), "noise_bound": ("pair", "m, m/s"), "mass_kg": ("number", "kg"),
    "sea_state": ("int", "-"), "wind_kt": ("number", "kt"), "k_sigma": ("number", "-"),
    "objective": ("choice", OBJECTIVE_CHOICES), "control_bound": ("choice", ("nominal", "noise", "none")),
    "solver": ("choice", ("CLARABEL", "SCS")), "sweep": ("str", "A0:A1:N"), "vehicle": ("str", "path"),
}


def read_config(path: Path) -> dict[str, Any]:
    """Read and type-check a config file (one-line :class:`InputError` naming file and key)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: config file not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError(f"{path}: malformed YAML{at} (expected a mapping of design inputs)") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of design inputs, got {type(data).__name__}")
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in _CONFIG_KEYS:
            raise InputError(f"{path}: unknown key {key!r} (expected one of: {', '.join(_CONFIG_KEYS)})")
        kind, unit = _CONFIG_KEYS[key]
        bad = InputError(f"{path}: key {key}: expected "
                         + {"number": f"a finite number ({unit})", "int": "an integer",
                            "pair": f"a list of 2 numbers ({unit})", "str": f"a string ({unit})",
                            "choice": f"one of {', '.join(unit) if isinstance(unit, tuple) else unit}"}[kind]
                         + f", got {value!r}")
        if kind == "number":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise bad
            value = float(value)
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad
        elif kind == "pair":
            if (not isinstance(value, list) or len(value) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
                raise bad
            value = [float(v) for v in value]
        elif kind == "choice":
            if value not in unit:
                raise bad
        elif not isinstance(value, str):
            raise bad
        out[key] = value
    return out


def sea_bounds(code: int, wind_kt: float | None, k_sigma: float, vehicle_path: Path | None) -> dict[str, Any]:
    """Delta_1, Delta_2 from the sea model, and u_max, m from the vehicle (lazy imports)."""
    try:
        from sitl_bridge.bounds import design_bounds
        from sitl_bridge.sea import fully_developed_sea, sea_state
    except ImportError as exc:  # pragma: no cover - the sea model is part of the project
        raise InputError(f"--sea-state needs the sea model (sitl_bridge.sea, sitl_bridge.bounds): {exc}") from None
    from companion.params import load_vehicle

    if wind_kt is not None:
        if not (math.isfinite(wind_kt) and wind_kt > 0):
            raise InputError(f"wind_kt={wind_kt!r}: expected a finite number > 0 (kt)")
        sea = fully_developed_sea(wind_kt * KNOT_M_S)
        if sea.code != code:
            raise InputError(f"wind_kt={wind_kt:g}: its fully developed sea (Hs {sea.hs_m:.2f} m) is sea "
                             f"state {sea.code}, not {code} (give a matching --wind-kt or omit it)")
    else:
        sea = sea_state(code)
    vehicle = load_vehicle(vehicle_path)
    bounds = design_bounds(sea, vehicle.k_w_n_s_m, vehicle.mass_kg, k_sigma=k_sigma)
    return {
        "delta_ship_m_s2": float(bounds["delta_ship_m_s2"]),
        "delta_wind_m_s2": float(bounds["delta_wind_m_s2"]),
        "u_max_m_s2": (vehicle.thrust_to_weight - 1.0) * GRAVITY_M_S2,
        "mass_kg": vehicle.mass_kg,
        "sea_state": code,
        "wind_kt": float(sea.wind_kt),
        "hs_m": float(sea.hs_m),
        "t1_s": float(sea.t1_s),
        "k_sigma": float(k_sigma),
        "source": (f"sea model: {'fully developed sea of ' + format(wind_kt, 'g') + ' kt' if wind_kt else 'sea state ' + str(code)}"
                   f" (Hs {sea.hs_m:.3g} m, T1 {sea.t1_s:.3g} s), {k_sigma:g}-sigma heave acceleration; "
                   f"vehicle {vehicle_path or 'vehicle_table1.yaml'}: u_max = (T/W - 1) g with T/W = {vehicle.thrust_to_weight:g}"),
    }


def resolve_inputs(args: argparse.Namespace) -> dict[str, Any]:
    """Merge defaults, config file, sea model and explicit options (see the module docstring)."""
    inputs = paper_defaults()
    cfg = read_config(args.config) if args.config else {}
    inputs.update({k: v for k, v in cfg.items() if k not in ("sea_state", "wind_kt")})
    sea = args.sea_state if args.sea_state is not None else cfg.get("sea_state")
    wind = args.wind_kt if args.wind_kt is not None else cfg.get("wind_kt")
    if args.k_sigma is not None:
        inputs["k_sigma"] = args.k_sigma
    if args.wind_kt is not None and sea is None:
        raise InputError("--wind-kt needs --sea-state N (the wind sets the fully developed sea of state N)")
    if sea is not None:
        vehicle = args.vehicle or (Path(cfg["vehicle"]) if "vehicle" in cfg else None)
        inputs.update(sea_bounds(int(sea), wind, float(inputs["k_sigma"]), vehicle))
    if sea is not None and args.objective is None and "objective" not in cfg:
        inputs["objective"] = "integral"  # a new user's design: the one that flies (issue 14)
    overrides = {"alpha": args.alpha, "delta_ship_m_s2": args.delta_ship, "delta_wind_m_s2": args.delta_wind,
                 "u_max_m_s2": args.u_max, "mass_kg": args.mass, "objective": args.objective,
                 "control_bound": args.control_bound, "solver": args.solver}
    explicit = {k: v for k, v in overrides.items() if v is not None}
    inputs.update(explicit)
    if "alpha" in explicit or "alpha" in cfg:
        inputs["alpha_explicit"] = True
    if args.noise is not None:
        inputs["noise_bound"] = [float(v) for v in args.noise]
    if any(k in explicit for k in ("delta_ship_m_s2", "delta_wind_m_s2", "u_max_m_s2")) or args.noise:
        inputs["source"] = str(inputs.get("source", "")) + "; overridden on the command line"
    if args.sweep is not None:
        inputs["sweep"] = args.sweep
    if inputs["objective"] in INTEGRAL_OBJECTIVES:
        if args.estimator_profile is not None:
            inputs["estimator_profile"] = str(args.estimator_profile)
        for key, opt, default in (("control_rate_hz", args.control_rate_hz, DEFAULT_CONTROL_RATE_HZ),
                                  ("command_delay_s", args.command_delay_s, DEFAULT_COMMAND_DELAY_S),
                                  ("hover_error", args.hover_error, DEFAULT_DESIGN_HOVER_ERROR)):
            v = default if opt is None else float(opt)
            if not (math.isfinite(v) and v >= 0 and (key != "control_rate_hz" or v > 0)):
                raise InputError(f"--{key.replace('_', '-')} {v!r}: expected a finite number >= 0")
            inputs[key] = v
    for key, unit in (("alpha", "1/s"), ("u_max_m_s2", "m/s^2"), ("mass_kg", "kg")):
        v = inputs[key]
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{key}={v!r}: expected a finite number > 0 ({unit})")
    for key in ("delta_ship_m_s2", "delta_wind_m_s2"):
        v = inputs[key]
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InputError(f"{key}={v!r}: expected a finite number >= 0 (m/s^2)")
    e = inputs["noise_bound"]
    if not all(math.isfinite(v) and v >= 0 for v in e):
        raise InputError(f"noise_bound={e!r}: expected two finite numbers >= 0 (m, m/s)")
    return inputs


# -- design -----------------------------------------------------------------------------------

class Progress:
    """A text progress bar on stderr (nothing if quiet)."""

    def __init__(self, label: str, quiet: bool):
        self.label = label
        self.quiet = quiet

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        width = 30
        filled = int(width * done / max(total, 1))
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def synthesise(inputs: dict[str, Any], *, quiet: bool = True):
    """Run the chosen objective; return a :class:`gains.writer.GainDocument`."""
    from gains.design import NominalDesign, heave_disturbances, parse_sweep
    from gains.noise import critical_alpha, noise_expanded_ellipsoid, tight_ellipsoid
    from gains.optimize import optimize_gain
    from gains.writer import GainDocument

    ds = heave_disturbances(inputs["delta_ship_m_s2"], inputs["delta_wind_m_s2"])
    e = np.asarray(inputs["noise_bound"], dtype=float)
    u = float(inputs["u_max_m_s2"])
    objective = inputs["objective"]
    design = NominalDesign(solver=inputs["solver"])
    control_bound = "nominal"
    if objective in ("nominal", "critical-alpha"):
        if objective == "nominal":
            alpha = float(inputs["alpha"])
            nominal = design.solve(ds, (alpha, alpha), u, alpha=alpha)
            noise = noise_expanded_ellipsoid(nominal.k, ds, e, (alpha,) * 3, alpha=alpha)
        else:
            alphas = parse_sweep(inputs.get("sweep") or DEFAULT_SWEEP)
            crit = critical_alpha(alphas, ds, u, e, design=design,
                                  progress=Progress("critical alpha", quiet))
            alpha, nominal, noise = crit.alpha, crit.nominal, crit.noise
        k = nominal.k_row
        tight = tight_ellipsoid(k, ds, e, objective="lambda_max")
    else:
        control_bound = inputs.get("control_bound", "nominal")
        opt = optimize_gain(ds, e, u, objective=objective, control_bound=control_bound)
        k, nominal, noise, tight, alpha = opt.k, opt.nominal, opt.noise_paper, opt.noise_tight, opt.alpha
    return GainDocument(
        k=np.asarray(k, dtype=float).ravel(), nominal=nominal, noise=noise, noise_tight=tight, alpha=alpha,
        delta_ship_m_s2=float(inputs["delta_ship_m_s2"]), delta_wind_m_s2=float(inputs["delta_wind_m_s2"]),
        u_max_m_s2=u, noise_bound=(float(e[0]), float(e[1])), mass_kg=float(inputs["mass_kg"]),
        objective=objective, sea_state=inputs.get("sea_state"), wind_kt=inputs.get("wind_kt"),
        control_bound=control_bound, notes=str(inputs.get("source", "")),
    )


def command_noise(inputs: dict[str, Any]) -> tuple[list[float] | None, dict[str, Any] | None]:
    """``(E_c, where from)`` of ``--estimator-profile`` (None, None without it): the 3-sigma the
    profile's deck filter leaves of white noise ``E / 3`` at the design's control rate."""
    path = inputs.get("estimator_profile")
    if path is None:
        return None, None
    from companion.control.estimator import EstimatorParams
    from companion.errors import ConfigError
    from companion.estimator_loop import filtered_noise_3sigma
    from companion.profile import load_profile

    try:
        prof = load_profile(Path(path))
    except ConfigError as exc:
        raise InputError(f"--estimator-profile {path}: {exc}") from None
    if prof.relative_estimator is not True:
        raise InputError(f"--estimator-profile {path}: relative_estimator is off (expected a profile that flies the "
                         f"estimator, e.g. companion/data/profile_beyond.yaml)")
    e = np.asarray(inputs["noise_bound"], dtype=float)
    e_c = filtered_noise_3sigma(EstimatorParams.from_profile(prof), 1.0 / float(inputs["control_rate_hz"]), e / 3.0)
    e_c = np.minimum(np.ceil(e_c * 1e6) / 1e6, e)  # rounded up (a reader recomputes it and compares)
    return [float(v) for v in e_c], {"profile": Path(path).name,
                                     "estimator_deck": [float(v) for v in prof.estimator_deck],
                                     "control_rate_hz": float(inputs["control_rate_hz"])}


def synthesise_integral(inputs: dict[str, Any], command: str) -> dict[str, Any]:
    """The ``integral`` objectives (:func:`gains.integral.design_integral`; ``integral-noise-optimal``:
    :func:`gains.integral_search.design_integral_noise_optimal` started from the schema-1
    noise-optimal gain with an integrator, else from the ``integral`` design): the schema-2 mapping."""
    from gains.integral import IntegralDesign, design_integral, integral_limit_for_hover_error
    from gains.writer import integral_mapping, provenance

    e_c, e_from = command_noise(inputs)
    lim = integral_limit_for_hover_error(float(inputs["hover_error"]))
    common: dict[str, Any] = dict(control_rate_hz=float(inputs["control_rate_hz"]), command_delay_s=float(inputs["command_delay_s"]),
                  integral_limit_m_s2=lim, command_noise_bound=e_c)
    args = (inputs["delta_ship_m_s2"], inputs["delta_wind_m_s2"], inputs["noise_bound"], float(inputs["u_max_m_s2"]))

    def sdp_design() -> Any:
        return design_integral(*args, **common, alpha=float(inputs["alpha"]) if inputs.get("alpha_explicit") else None,
                               design=IntegralDesign(solver=inputs["solver"]))

    if inputs["objective"] == "integral":
        res = sdp_design()
    else:
        from gains.design import heave_disturbances
        from gains.integral_search import design_integral_noise_optimal
        from gains.optimize import optimize_gain
        from gains.result import InfeasibleDesign

        k12 = optimize_gain(heave_disturbances(inputs["delta_ship_m_s2"], inputs["delta_wind_m_s2"]),
                            inputs["noise_bound"], float(inputs["u_max_m_s2"]), objective="noise-optimal").k
        try:
            res = design_integral_noise_optimal(*args, **common, k0=[k12[0], k12[1], 0.7 * k12[0]])
        except InfeasibleDesign:  # that start does not fit the thrust margin: start from the SDP design
            res = design_integral_noise_optimal(*args, **common, k0=sdp_design().k)
    prov = provenance(dict(inputs), res.nominal.solver, command=command)
    e = inputs["noise_bound"]
    return integral_mapping(
        res, delta_ship_m_s2=float(inputs["delta_ship_m_s2"]), delta_wind_m_s2=float(inputs["delta_wind_m_s2"]),
        u_max_m_s2=float(inputs["u_max_m_s2"]), noise_bound=(float(e[0]), float(e[1])), mass_kg=float(inputs["mass_kg"]),
        sea_state=inputs.get("sea_state"), wind_kt=inputs.get("wind_kt"), phase_budget_rad=0.35,
        notes=str(inputs.get("source", "")), prov=prov, objective=str(inputs["objective"]), command_noise_from=e_from)


def integral_summary(mapping: dict[str, Any], inputs: dict[str, Any]) -> dict[str, Any]:
    d = mapping["design"]
    return {
        "objective": d["objective"], "alpha": d["alpha"], "K": mapping["K"], "K_integral": mapping["K_integral"],
        "closed_loop_eigenvalues": mapping["closed_loop_eigenvalues"], "P_nominal": mapping["P_nominal"],
        "P_noise": mapping["P_noise"], "P_noise_tight": mapping["P_noise_tight"], "tau": d["tau"],
        "tau_noise": d["tau_noise"], "tau_noise_tight": d["tau_noise_tight"], "bounds": mapping["bounds"],
        "integral_limit_m_s2": d["integral_limit_m_s2"], "u_feedback_m_s2": d["u_feedback_m_s2"],
        "noise_command_m_s2": d["noise_command_m_s2"], "bandwidth_rad_s": d["bandwidth_rad_s"],
        "discrete_spectral_radius": d["discrete_spectral_radius"], "inputs": dict(inputs),
    }


def run_sweep(inputs: dict[str, Any], spec: str, quiet: bool):
    from gains.design import NominalDesign, heave_disturbances, parse_sweep
    from gains.noise import noise_sweep

    alphas = parse_sweep(spec)
    ds = heave_disturbances(inputs["delta_ship_m_s2"], inputs["delta_wind_m_s2"])
    return noise_sweep(alphas, ds, float(inputs["u_max_m_s2"]), inputs["noise_bound"],
                       design=NominalDesign(solver=inputs["solver"]), progress=Progress("sweep", quiet))


def sweep_rows(points) -> list[dict[str, Any]]:
    rows = []
    for pt in points:
        row: dict[str, Any] = {"alpha": pt.alpha}
        if pt.nominal is not None:
            row.update(K1=float(pt.nominal.k_row[0]), K2=float(pt.nominal.k_row[1]),
                       lambda_max_nominal=pt.lambda_nominal)
        if pt.noise is not None:
            row["lambda_max_noise"] = pt.lambda_noise
        if pt.error:
            row["error"] = pt.error
        rows.append(row)
    return rows


def plot_figures(points, out_dir: Path) -> list[Path]:
    """The paper's Fig. 2 (K1, K2 and lambda_max(P) against alpha) and Fig. 4 (lambda_max
    before and after noise against alpha) as PNG files in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    ok = [p for p in points if p.nominal is not None]
    a = np.array([p.alpha for p in ok])
    k1 = np.array([p.nominal.k_row[0] for p in ok])
    k2 = np.array([p.nominal.k_row[1] for p in ok])
    lam = np.array([p.lambda_nominal for p in ok])
    lam_n = np.array([p.lambda_noise for p in ok])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    ax1.plot(a, k1, label="$K_1$")
    ax1.plot(a, k2, label="$K_2$")
    ax1.set_ylabel("gain")
    ax1.legend()
    ax1.set_title("Fig. 2: gain and $\\lambda_1(P)$ against $\\alpha$")
    ax2.semilogy(a, lam)
    ax2.set_xlabel("$\\alpha$ (1/s)")
    ax2.set_ylabel("$\\lambda_1(P)$")
    fig.tight_layout()
    p2 = out_dir / "fig2_gain_vs_alpha.png"
    fig.savefig(p2, dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(a, lam, "--", label="before noise (eqs. 24, 27)")
    ax.semilogy(a, lam_n, "-", label="after noise (Section III.B)")
    if np.any(np.isfinite(lam_n)):
        i = int(np.nanargmin(lam_n))
        ax.plot(a[i], lam_n[i], "o", label=f"critical $\\alpha$ = {a[i]:.3g}")
    ax.set_xlabel("$\\alpha$ (1/s)")
    ax.set_ylabel("$\\lambda_1(P)$")
    ax.set_title("Fig. 4: invariant ellipsoid before and after noise")
    ax.legend()
    fig.tight_layout()
    p4 = out_dir / "fig4_noise_vs_alpha.png"
    fig.savefig(p4, dpi=120)
    plt.close(fig)
    return [p2, p4]


def summary(doc, inputs: dict[str, Any], mapping: dict[str, Any]) -> dict[str, Any]:
    return {
        "objective": doc.objective,
        "alpha": doc.alpha,
        "K": mapping["K"],
        "closed_loop_eigenvalues": mapping["closed_loop_eigenvalues"],
        "P_nominal": mapping["P_nominal"],
        "P_noise": mapping["P_noise"],
        "P_noise_tight": mapping["P_noise_tight"],
        "tau": mapping["design"]["tau"],
        "tau_noise": mapping["design"]["tau_noise"],
        "tau_noise_tight": mapping["design"]["tau_noise_tight"],
        "bounds": mapping["bounds"],
        "inputs": {k: v for k, v in inputs.items()},
    }


def _print_text(s: dict[str, Any]) -> None:
    b = s["bounds"]
    print(f"objective {s['objective']}, alpha = {s['alpha']}")
    print(f"K = ({s['K'][0]:.6g}, {s['K'][1]:.6g})")
    if "K_integral" in s:
        print(f"K_integral = {s['K_integral']:.6g} (integrator limit {s['integral_limit_m_s2']:.4g} m/s^2, feedback "
              f"share {s['u_feedback_m_s2']:.4g} m/s^2, noise-driven command {s['noise_command_m_s2']:.4g} m/s^2, "
              f"bandwidth limit {s['bandwidth_rad_s']:.4g} rad/s, sampled spectral radius "
              f"{s['discrete_spectral_radius']:.4f})")
        print(f"|e1| <= {b['e1_max_m']:.4g} m, |e2| <= {b['e2_max_m_s']:.4g} m/s, touchdown impulse <= "
              f"{b['impulse_bound_n_s']:.4g} N s at {b['mass_kg']:g} kg (augmented certificates, 3x3 P)")
        return
    for name in ("P_nominal", "P_noise", "P_noise_tight"):
        m = s[name]
        print(f"{name:14s} = [[{m[0][0]:.6g}, {m[0][1]:.6g}], [{m[1][0]:.6g}, {m[1][1]:.6g}]]")
    print(f"|e1| <= {b['e1_max_m']:.4g} m, |e2| <= {b['e2_max_m_s']:.4g} m/s, "
          f"touchdown impulse <= {b['impulse_bound_n_s']:.4g} N s at {b['mass_kg']:g} kg "
          f"(paper-form P_noise: {b['paper_form']['impulse_bound_n_s']:.4g} N s)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``synth-gains``; returns the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from gains.result import InfeasibleDesign, SynthesisError

    argv_list = list(sys.argv[1:] if argv is None else argv)
    try:
        inputs = resolve_inputs(args)
        points = None
        if args.sweep is not None or args.plot is not None:
            points = run_sweep(inputs, args.sweep or PLOT_SWEEP, args.quiet or args.json)
        written = None
        result: dict[str, Any] = {}
        make_design = args.output is not None or args.sweep is None or args.objective is not None
        if make_design and inputs["objective"] in INTEGRAL_OBJECTIVES:
            mapping = synthesise_integral(inputs, "synth-gains " + shlex.join(argv_list))
            if args.output is not None:
                from gains.writer import write_mapping

                written = write_mapping(args.output, mapping)
            result = integral_summary(mapping, inputs)
            if written is not None:
                result["output"] = str(written)
        elif make_design:
            from gains.writer import provenance, to_mapping, write_gain_file

            doc = synthesise(inputs, quiet=args.quiet or args.json)
            prov = provenance({k: v for k, v in inputs.items()}, doc.nominal.solver if doc.nominal.solver != "lyapunov"
                              else inputs["solver"], command="synth-gains " + shlex.join(argv_list))
            mapping = to_mapping(doc, prov)
            if args.output is not None:
                written = write_gain_file(args.output, doc, prov)
            result = summary(doc, inputs, mapping)
            if written is not None:
                result["output"] = str(written)
        if points is not None:
            result["sweep"] = sweep_rows(points)
        if args.plot is not None and points is not None:
            result["plots"] = [str(p) for p in plot_figures(points, args.plot)]
    except (InputError, ShipLandingError, InfeasibleDesign) as exc:
        # ShipLandingError covers ConfigError, GainFileError, DesignInputError and the sea model's errors.
        sys.stderr.write(f"synth-gains: error: {str(exc).splitlines()[0]}\n")
        return 2
    except SynthesisError as exc:
        sys.stderr.write(f"synth-gains: solver failure: {str(exc).splitlines()[0]}\n")
        return 1
    except ValueError as exc:  # e.g. a sea-model check raising a plain ValueError subclass
        sys.stderr.write(f"synth-gains: error: {str(exc).splitlines()[0]}\n")
        return 2
    if args.json:
        print(json.dumps(result, indent=1, default=float))
    else:
        if "K" in result:
            _print_text(result)
        if "sweep" in result:
            good = [r for r in result["sweep"] if "lambda_max_noise" in r]
            print(f"sweep: {len(result['sweep'])} alpha values, {len(good)} with a noise-expanded ellipsoid")
            if good:
                best = min(good, key=lambda r: r["lambda_max_noise"])
                print(f"  smallest noise-expanded lambda_max {best['lambda_max_noise']:.4g} at alpha {best['alpha']:.4g} "
                      f"(K = ({best['K1']:.4g}, {best['K2']:.4g}))")
        if written is not None:
            print(f"wrote {written}")
        for p in result.get("plots", []):
            print(f"wrote {p}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
