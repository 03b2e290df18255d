"""gains.writer: the YAML it writes is exact, re-checked, and loads in the companion."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import yaml

from companion.gainfile import load_gain_file
from gains import paper
from gains.noise import noise_expanded_ellipsoid, tight_ellipsoid
from gains.result import SynthesisError
from gains.writer import (
    SCHEMA,
    GainDocument,
    check_document,
    inputs_sha256,
    provenance,
    to_mapping,
    write_gain_file,
)


@pytest.fixture(scope="module")
def doc(paper_design, paper_disturbances, paper_noise_bound):
    k = paper_design.k_row
    return GainDocument(
        k=k, nominal=paper_design,
        noise=noise_expanded_ellipsoid(k, paper_disturbances, paper_noise_bound, (2.0, 2.0, 2.0)),
        noise_tight=tight_ellipsoid(k, paper_disturbances, paper_noise_bound),
        alpha=2.0, delta_ship_m_s2=paper.PAPER_DELTA_SHIP_M_S2, delta_wind_m_s2=paper.PAPER_DELTA_WIND_M_S2,
        u_max_m_s2=paper.PAPER_U_MAX_M_S2, noise_bound=(0.141, 0.141), mass_kg=1.25, objective="nominal",
        sea_state=6, wind_kt=30.0,
    )


def test_round_trip_is_exact(tmp_path, doc):
    prov = provenance({"alpha": 2.0}, "CLARABEL")
    path = write_gain_file(tmp_path / "sub" / "g.yaml", doc, prov)
    g = load_gain_file(path)
    np.testing.assert_array_equal(g.k, doc.k)
    np.testing.assert_array_equal(g.p_nominal, doc.nominal.p)
    np.testing.assert_array_equal(g.p_noise_tight, doc.noise_tight.p)
    assert g.tau_noise_tight == doc.noise_tight.taus
    assert g.schema == SCHEMA
    text = path.read_text()
    assert text.startswith("# Invariant-ellipsoid heave gains")
    assert "delta_wind_m_s2: 0.084\n" in text  # inputs written at 15 significant digits


def test_bounds_come_from_the_tightest_certificate(doc):
    m = to_mapping(doc, provenance({}, "CLARABEL"))
    b = m["bounds"]
    assert b["from"] == {"e1_max_m": "P_noise_tight", "e2_max_m_s": "P_noise_tight"}
    assert b["e2_max_m_s"] == pytest.approx(np.sqrt(doc.noise_tight.p[1, 1]))
    assert b["paper_form"]["impulse_bound_n_s"] == pytest.approx(1.25 * np.sqrt(doc.noise.p[1, 1]))
    assert b["impulse_bound_n_s"] < b["paper_form"]["impulse_bound_n_s"]
    assert m["design"]["tau"] == [2.0, 2.0] and len(m["K"]) == 2


def test_writer_refuses_an_uncertified_document(tmp_path, doc):
    shrunk = dataclasses.replace(doc.noise, p=0.9 * doc.noise.p)
    bad = dataclasses.replace(doc, noise=shrunk)
    with pytest.raises(SynthesisError, match="P_noise does not pass"):
        check_document(bad)
    with pytest.raises(SynthesisError):
        write_gain_file(tmp_path / "bad.yaml", bad, {})
    assert not (tmp_path / "bad.yaml").exists()
    with pytest.raises(SynthesisError, match="P_nominal"):
        check_document(dataclasses.replace(doc, u_max_m_s2=5.0))


def test_inputs_hash_is_canonical():
    a = inputs_sha256({"alpha": 2.0, "u_max_m_s2": 6.1})
    assert a == inputs_sha256({"u_max_m_s2": 6.1, "alpha": 2.0})
    assert a != inputs_sha256({"alpha": 2.0, "u_max_m_s2": 6.2})
    prov = provenance({"alpha": 2.0}, "CLARABEL", command="synth-gains -o x.yaml")
    assert prov["inputs_sha256"] == inputs_sha256({"alpha": 2.0})
    assert prov["solver_version"] != "not installed" and prov["cvxpy_version"] != "not installed"
    yaml.safe_dump(prov)  # plain data


def test_gains_package_import_does_not_load_cvxpy():
    code = "import sys, gains; print('cvxpy' in sys.modules, gains.PAPER_GAIN_FILE.name)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "paper_ss6.yaml"]
