"""Regenerate the ships' RAO tables with Capytaine (the BEM solver): ``sitl_bridge/data/rao_*.npz``.

    pip install -e '.[hydro]'          # capytaine (not in .[all]: the run time reads the tables)
    python tools/synth_rao.py [--preset frigate] [--out sitl_bridge/data]

Each preset is a documented hull shape meshed here (no CAD file):

* ``frigate``, ``patrol``, ``workboat``: a Wigley hull ``y = +-B/2 (1 - (2x/L)^2)(1 - (z/T)^2)``
  (Wigley 1934; the ITTC seakeeping benchmark form) of the preset's length, beam and draft:
  block coefficient 4/9, a fine bow and stern, wall sides near the waterline. What is
  approximated: the real hull lines (a frigate's transom stern, its skeg and bilge keels), the
  appendages, the free-surface effect of the forward speed (the tables are at zero speed; the
  world applies them at the encounter frequency), the viscous roll damping (added as a linear
  damping of ``ROLL_DAMPING_RATIO`` of critical, as bilge keels give; potential flow alone has
  almost none and would make a beam-sea roll peak of tens of degrees per metre of wave);
* ``barge``: a box L x B x T (the closed-form oracle of the tests: C33 = rho g L B,
  heave RAO -> 1 as w -> 0).

The mass is the displaced water (free floating); the centre of gravity is set for the preset's
metacentric height GM (from the solve's own hydrostatics: z_G = z_B + BM - GM); the radii of
gyration are 0.40 B (roll) and 0.25 L (pitch, yaw), the usual ship values. Capytaine solves the
radiation (6 DOF) and diffraction problems at every frequency and heading in deep water with
g = 9.80665 m/s^2 and rho = 1025 kg/m^3; the RAOs are ``capytaine.post_pro.rao`` converted to
the conventions of :mod:`sitl_bridge.ship_rao` (e^{+iwt}, FRD DOFs with heave up, beta
clockwise). The wall-clock time of each solve is written into the file's provenance.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.constants import GRAVITY_M_S2
from sitl_bridge.ship_rao import RAO_FORMAT_VERSION

log = logging.getLogger("synth_rao")

RHO_KG_M3 = 1025.0
"""Sea water density of the solves."""
ROLL_DAMPING_RATIO = 0.10
"""The viscous roll damping added to the potential-flow solve, as a fraction of critical."""
HEADINGS_DEG = tuple(range(0, 360, 15))
"""The relative headings of the tables (beta, clockwise, 180 = head seas)."""

# Capytaine (x fwd, y port, z up) to this project's DOFs (x fwd, y stbd, heave up; FRD rotations)
_DOF_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, -1.0])


@dataclass(frozen=True)
class HullSpec:
    """A hull to solve: shape, size (m), stability, mesh and frequency range."""

    preset: str
    shape: str  # "wigley" or "box"
    length_m: float
    beam_m: float
    draft_m: float
    gm_m: float
    n_length: int
    n_depth: int
    n_half_beam: int
    omega_max_rad_s: float
    n_omega: int = 40
    omega_min_rad_s: float = 0.1


HULLS = {
    "frigate": HullSpec("frigate", "wigley", 120.0, 15.0, 4.5, 1.2, 48, 6, 6, 2.0),
    "patrol": HullSpec("patrol", "wigley", 50.0, 8.0, 2.5, 0.9, 40, 5, 5, 3.0),
    "workboat": HullSpec("workboat", "wigley", 15.0, 5.0, 1.0, 0.8, 30, 4, 5, 4.5),
    "barge": HullSpec("barge", "box", 20.0, 8.0, 2.0, 1.0, 20, 4, 4, 4.0),
}
"""The presets' hulls (``docs/world.md`` lists them with their lever arms)."""


def _wigley_mesh(cpt: Any, h: HullSpec) -> Any:
    """Quadrilateral panels on both sides of a Wigley hull (waterline to keel)."""
    xs = np.linspace(-h.length_m / 2, h.length_m / 2, h.n_length + 1)
    # cosine spacing in depth: finer near the waterline, where the pressure varies most
    zs = -h.draft_m * (1.0 - np.cos(np.linspace(0.0, math.pi / 2, h.n_depth + 1)))
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int, int]] = []
    nz = zs.size
    for side in (1.0, -1.0):
        base = len(verts)
        for x in xs:
            for z in zs:
                y = side * h.beam_m / 2 * (1 - (2 * x / h.length_m) ** 2) * (1 - (z / h.draft_m) ** 2)
                verts.append((float(x), float(y), float(z)))
        for i in range(xs.size - 1):
            for j in range(nz - 1):
                a, b = base + i * nz + j, base + (i + 1) * nz + j
                quad = (a, b, b + 1, a + 1) if side > 0 else (a, a + 1, b + 1, b)
                faces.append(quad)
    return cpt.Mesh(vertices=np.array(verts), faces=np.array(faces), name=f"wigley_{h.preset}")


def _box_mesh(cpt: Any, h: HullSpec) -> Any:
    mesh = cpt.mesh_parallelepiped(size=(h.length_m, h.beam_m, 2 * h.draft_m), center=(0, 0, 0),
                                   resolution=(h.n_length, 2 * h.n_half_beam, 2 * h.n_depth))
    return mesh.immersed_part()


def solve(h: HullSpec) -> dict[str, Any]:
    """Solve one hull with Capytaine; the arrays and provenance of its table."""
    cpt: Any = importlib.import_module("capytaine")  # the hydro extra (no type stubs)
    xr: Any = importlib.import_module("xarray")

    t0 = time.perf_counter()
    mesh = _wigley_mesh(cpt, h) if h.shape == "wigley" else _box_mesh(cpt, h)
    lid = mesh.generate_lid(z=-0.01 * h.draft_m) if hasattr(mesh, "generate_lid") else None
    probe = cpt.FloatingBody(mesh=mesh, lid_mesh=lid, dofs=cpt.rigid_body_dofs(rotation_center=(0, 0, 0)),
                             center_of_mass=(0, 0, 0))
    vol = float(probe.volume)
    zb = float(probe.center_of_buoyancy[2])
    wp_area = float(probe.waterplane_area)
    # transverse waterplane inertia in closed form (box: L B^3 / 12; Wigley: 4/105 L B^3): BM = I_T / V
    i_t = h.length_m * h.beam_m**3 * (1.0 / 12.0 if h.shape == "box" else 4.0 / 105.0)
    bm = i_t / vol
    zg = zb + bm - h.gm_m
    cog = (0.0, 0.0, zg)
    mass = RHO_KG_M3 * vol
    kxx, kyy = 0.40 * h.beam_m, 0.25 * h.length_m
    body = cpt.FloatingBody(mesh=mesh, lid_mesh=lid, dofs=cpt.rigid_body_dofs(rotation_center=cog),
                            center_of_mass=cog, name=h.preset)
    inertia = np.diag([mass, mass, mass, mass * kxx**2, mass * kyy**2, mass * kyy**2])
    body.inertia_matrix = body.add_dofs_labels_to_matrix(inertia)
    body.hydrostatic_stiffness = body.compute_hydrostatic_stiffness(rho=RHO_KG_M3, g=GRAVITY_M_S2)
    c = np.asarray(body.hydrostatic_stiffness.values)
    omega = np.linspace(h.omega_min_rad_s, h.omega_max_rad_s, h.n_omega)
    beta_deg = np.array(HEADINGS_DEG, dtype=float)
    beta_cpt = np.radians((-beta_deg) % 360.0)  # clockwise (NED) to Capytaine's counter-clockwise
    order = np.argsort(beta_cpt)
    test = xr.Dataset(coords={"omega": omega, "wave_direction": beta_cpt[order],
                              "radiating_dof": list(body.dofs), "water_depth": [np.inf],
                              "rho": [RHO_KG_M3], "g": [GRAVITY_M_S2]})
    t1 = time.perf_counter()
    ds = cpt.BEMSolver().fill_dataset(test, body)
    t_solve = time.perf_counter() - t1
    c44 = float(c[3, 3])
    a44 = float(ds["added_mass"].sel(radiating_dof="Roll", influenced_dof="Roll").values.squeeze().mean())
    b44 = 2.0 * ROLL_DAMPING_RATIO * math.sqrt(max(c44, 0.0) * (inertia[3, 3] + a44))
    diss = body.add_dofs_labels_to_matrix(np.diag([0, 0, 0, b44, 0, 0]).astype(float))
    rao = cpt.post_pro.rao(ds, dissipation=diss)  # (omega, wave_direction, radiating_dof)
    arr = np.asarray(rao.squeeze().transpose("radiating_dof", "wave_direction", "omega").values)
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    arr = arr[:, inv, :]  # back to the clockwise heading order
    ours = np.conj(arr) * _DOF_SIGN[:, None, None]  # e^{-iwt} -> e^{+iwt}, FRD signs
    a33 = np.asarray(ds["added_mass"].sel(radiating_dof="Heave", influenced_dof="Heave").values).squeeze()
    b33 = np.asarray(ds["radiation_damping"].sel(radiating_dof="Heave", influenced_dof="Heave").values).squeeze()
    f3 = ds["excitation_force"].sel(influenced_dof="Heave").squeeze().transpose("wave_direction", "omega")
    f3 = np.conj(np.asarray(f3.values))[inv, :]  # (H, F), e^{+iwt}, heave up
    meta = {
        "preset": h.preset, "solver": "capytaine", "solver_version": cpt.__version__,
        "hull": asdict(h), "n_panels": int(mesh.nb_faces), "lid_panels": int(lid.nb_faces) if lid else 0,
        "rho_kg_m3": RHO_KG_M3, "g_m_s2": GRAVITY_M_S2, "volume_m3": vol, "z_b_m": zb, "bm_m": bm,
        "z_g_m": zg, "waterplane_area_m2": wp_area, "c44_n_m_rad": c44, "c55_n_m_rad": float(c[4, 4]),
        "roll_damping_ratio": ROLL_DAMPING_RATIO, "b44_n_m_s_rad": b44,
        "radii_of_gyration_m": [kxx, kyy, kyy], "solve_wall_s": round(t_solve, 2),
        "total_wall_s": round(time.perf_counter() - t0, 2), "beta_deg": beta_deg.tolist(),
        "conventions": "sitl_bridge.ship_rao: e^{+iwt}; surge, sway(stbd), heave(up), roll, pitch(bow up), "
                       "yaw(bow to stbd); beta clockwise, 180 = head seas",
    }
    return {"format_version": np.array(RAO_FORMAT_VERSION), "meta_json": np.array(json.dumps(meta)),
            "omega_rad_s": omega, "beta_rad": np.radians(beta_deg), "rao_re": ours.real,
            "rao_im": ours.imag, "added_mass_heave_kg": a33.astype(float),
            "damping_heave_n_s_m": b33.astype(float), "excitation_heave_re": f3.real,
            "excitation_heave_im": f3.imag, "mass_kg": np.array(mass),
            "c33_n_m": np.array(float(c[2, 2]))}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="synth_rao", description=__doc__.splitlines()[0])
    p.add_argument("--preset", action="append", choices=sorted(HULLS), help="default: all")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "sitl_bridge" / "data"))
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("capytaine").setLevel(logging.WARNING)
    try:
        importlib.import_module("capytaine")
    except ImportError:
        print("synth_rao: capytaine is not installed: pip install -e '.[hydro]'", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in a.preset or sorted(HULLS):
        data = solve(HULLS[name])
        path = out / f"rao_{name}.npz"
        np.savez_compressed(path, **data)
        meta = json.loads(str(data["meta_json"]))
        log.info("%s: %d panels, solve %.1f s, total %.1f s -> %s", name, meta["n_panels"],
                 meta["solve_wall_s"], meta["total_wall_s"], path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
