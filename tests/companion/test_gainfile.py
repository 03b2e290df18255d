"""The gain-file loader: the shipped files load; malformed or uncertified files are rejected
with one line naming the file and what is wrong. No cvxpy here (the runtime does not have it)."""

import copy
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion import ellipsoid as el
from companion.errors import ConfigError, GainFileError
from companion.gainfile import (
    GainSet,
    default_gain_file_path,
    load_gain_file,
    sea_state_gain_file_path,
)

ROOT = Path(__file__).resolve().parents[2]
PAPER_FILE = ROOT / "gains" / "paper_ss6.yaml"

GAINSET_FIELDS = {
    "k", "p_nominal", "p_noise", "p_noise_tight", "alpha", "tau", "tau_noise", "tau_noise_tight",
    "delta_ship_m_s2", "delta_wind_m_s2", "u_max_m_s2", "noise_bound", "e1_max_m", "e2_max_m_s",
    "impulse_bound_n_s", "mass_kg", "sea_state", "wind_kt", "objective", "control_bound", "schema",
    "provenance", "path", "sha256",
    # schema 2 (integral action); defaults for a schema-1 file
    "k_integral", "integral_limit_m_s2", "u_feedback_m_s2", "control_rate_hz", "command_delay_s", "p_augmented",
    # schema 2.1 (the control bound counts the noise the relative estimator leaves); None otherwise
    "command_noise_bound",
}


@pytest.fixture(scope="module")
def paper_doc():
    return yaml.safe_load(PAPER_FILE.read_text())


def _write(tmp_path, doc, name="g.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def test_default_path_is_the_paper_file_and_does_not_import_gains():
    assert default_gain_file_path() == PAPER_FILE
    code = ("import sys; from companion.gainfile import default_gain_file_path, load_gain_file; "
            "g = load_gain_file(default_gain_file_path()); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('gains', 'cvxpy')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_paper_file_loads_with_the_papers_numbers():
    g = load_gain_file(PAPER_FILE)
    assert isinstance(g, GainSet)
    assert {f.name for f in dataclasses.fields(g)} == GAINSET_FIELDS
    assert g.k.shape == (2,) and g.noise_bound.shape == (2,)
    assert g.k[0] == pytest.approx(-22.3, abs=0.1) and g.k[1] == pytest.approx(-9.5, abs=0.05)
    np.testing.assert_allclose(g.p_nominal, [[0.0558, -0.1117], [-0.1117, 0.6316]], rtol=3e-3)
    np.testing.assert_allclose(g.p_noise, [[0.5296, -1.5888], [-1.5888, 6.2453]], rtol=3e-3)
    assert g.alpha == 2.0 and g.tau == (2.0, 2.0) and g.tau_noise == (2.0, 2.0, 2.0)
    assert g.sea_state == 6 and g.wind_kt == 30.0 and g.mass_kg == 1.25
    # the tightest certificate gives the bounds, below the paper's ~3 N s
    assert g.e2_max_m_s == pytest.approx(np.sqrt(g.p_noise_tight[1, 1]))
    assert g.impulse_bound_n_s == pytest.approx(g.mass_kg * g.e2_max_m_s)
    assert g.impulse_bound_n_s < 1.25 * np.sqrt(g.p_noise[1, 1]) < 3.2
    assert len(g.sha256) == 64 and g.path == PAPER_FILE
    assert g.provenance["inputs_sha256"] and "cvxpy_version" in g.provenance
    with pytest.raises(ValueError):
        g.k[0] = 1.0  # read-only
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.alpha = 3.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        g.provenance["tool"] = "x"  # type: ignore[index]
    assert g.u_eq(np.array([[0.1, 0.0]])) == pytest.approx([g.k[0] * 0.1])
    assert np.all(g.closed_loop_eigenvalues.real < 0)


@pytest.mark.parametrize("code", [3, 4, 5, 6, 7])
def test_shipped_sea_state_files_load(code):
    path = sea_state_gain_file_path(code)
    if not path.exists():
        pytest.skip(f"{path.name} not generated yet")
    g = load_gain_file(path)
    assert g.sea_state == code and g.wind_kt > 0
    assert g.delta_ship_m_s2 > 0 and g.impulse_bound_n_s > 0


def test_sea_state_path_rejects_unknown_codes():
    with pytest.raises(GainFileError, match="sea_state=9"):
        sea_state_gain_file_path(9)


def _mutate(doc, path, value):
    d = copy.deepcopy(doc)
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


def _scale_p(doc, name, f):
    return _mutate(doc, [name], [[f * v for v in row] for row in doc[name]])


CASES = [
    ("K destabilising", lambda d: _mutate(d, ["K"], [22.3, -9.5]), "does not stabilise"),
    ("K marginal", lambda d: _mutate(d, ["K"], [-22.3, 0.0]), "does not stabilise"),
    ("P indefinite", lambda d: _mutate(d, ["P_noise"], [[1.0, 0.0], [0.0, -1.0]]), "P_noise: not positive definite"),
    ("P asymmetric", lambda d: _mutate(d, ["P_nominal"], [[0.0559, -0.1117], [-0.2, 0.6309]]), "symmetric"),
    ("nominal certificate", lambda d: _scale_p(d, "P_nominal", 0.97), "P_nominal: certificate does not hold"),
    ("noise certificate", lambda d: _scale_p(d, "P_noise", 0.97), "P_noise: certificate does not hold"),
    ("tight certificate", lambda d: _scale_p(d, "P_noise_tight", 0.99), "P_noise_tight: certificate"),
    ("control bound", lambda d: _mutate(d, ["design", "u_max_m_s2"], 5.0), "control bound LMI"),
    ("bigger disturbance", lambda d: _mutate(d, ["design", "delta_ship_m_s2"], 3.2), "certificate does not hold"),
    ("bigger noise", lambda d: _mutate(d, ["design", "noise_bound"], [0.2, 0.2]), "certificate does not hold"),
    ("tau", lambda d: _mutate(d, ["design", "tau"], [1.0, 1.0]), "P_nominal: certificate does not hold"),
    ("over-claimed bound", lambda d: _mutate(d, ["bounds", "e2_max_m_s"], 0.5), "smaller than the certified"),
    ("over-claimed impulse", lambda d: _mutate(d, ["bounds", "impulse_bound_n_s"], 0.3), "impulse_bound_n_s"),
    ("schema", lambda d: _mutate(d, ["schema"], "shipdeck-gains/3"), "key schema"),  # 2 is the integral schema
    ("missing K", lambda d: _mutate(d, ["K"], KeyError), "key K is missing"),
    ("missing design key", lambda d: _mutate(d, ["design", "alpha"], KeyError), "key design.alpha is missing"),
    ("K length", lambda d: _mutate(d, ["K"], [-1.0, -2.0, -3.0]), "key K: expected a list of 2"),
    ("K type", lambda d: _mutate(d, ["K"], ["a", -2.0]), r"key K\[0\]"),
    ("P shape", lambda d: _mutate(d, ["P_noise"], [1.0, 2.0]), "2x2"),
    ("tau length", lambda d: _mutate(d, ["design", "tau_noise"], [2.0, 2.0]), "design.tau_noise"),
    ("tau negative", lambda d: _mutate(d, ["design", "tau"], [2.0, -2.0]), r"design.tau\[1\]"),
    ("negative delta", lambda d: _mutate(d, ["design", "delta_wind_m_s2"], -0.1), "delta_wind_m_s2"),
    ("zero deltas", lambda d: _mutate(_mutate(d, ["design", "delta_wind_m_s2"], 0.0),
                                      ["design", "delta_ship_m_s2"], 0.0), "both 0"),
    ("nan", lambda d: _mutate(d, ["design", "u_max_m_s2"], float("nan")), "u_max_m_s2"),
    ("sea state", lambda d: _mutate(d, ["design", "sea_state"], 12), "design.sea_state"),
    ("provenance", lambda d: _mutate(d, ["provenance"], "today"), "key provenance: expected a mapping"),
    ("not a mapping", lambda d: [1, 2, 3], "expected a YAML mapping"),
]


@pytest.mark.parametrize("name, mutate, match", CASES, ids=[c[0] for c in CASES])
def test_bad_files_are_rejected_with_one_line(tmp_path, paper_doc, name, mutate, match):
    path = _write(tmp_path, mutate(paper_doc))
    with pytest.raises(GainFileError, match=match) as info:
        load_gain_file(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path))
    assert isinstance(info.value, ConfigError)


def test_unmodified_copy_loads(tmp_path, paper_doc):
    g = load_gain_file(_write(tmp_path, paper_doc))
    np.testing.assert_array_equal(g.k, paper_doc["K"])


def test_malformed_yaml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema: [unclosed\n")
    with pytest.raises(GainFileError, match=r"bad.yaml: malformed YAML at line \d+") as info:
        load_gain_file(bad)
    assert "\n" not in str(info.value)
    with pytest.raises(GainFileError, match="file not found"):
        load_gain_file(tmp_path / "nope.yaml")
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(GainFileError, match="UTF-8"):
        load_gain_file(binary)


def test_certificate_recheck_uses_the_shared_helpers(paper_doc):
    """The loader's re-check is companion.ellipsoid.check_certificate on the stored numbers."""
    d = paper_doc["design"]
    k = np.array(paper_doc["K"])
    ds = el.heave_disturbances(d["delta_ship_m_s2"], d["delta_wind_m_s2"])
    cols = ds + [el.noise_input_matrix(k, d["noise_bound"])]
    assert el.check_certificate(k, np.array(paper_doc["P_nominal"]), ds, d["tau"], u_max=d["u_max_m_s2"]).ok
    assert el.check_certificate(k, np.array(paper_doc["P_noise"]), cols, d["tau_noise"]).ok
    assert el.check_certificate(k, np.array(paper_doc["P_noise_tight"]), cols, d["tau_noise_tight"]).ok
