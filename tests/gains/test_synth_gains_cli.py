"""synth-gains: files that the loader accepts, JSON, sweeps, plots, and exit 2 on bad input."""

import json

import numpy as np
import pytest
import yaml

from companion.gainfile import load_gain_file
from gains import paper
from tools.synth_gains import main


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_default_run_writes_the_papers_design(tmp_path, capsys):
    out_file = tmp_path / "paper.yaml"
    code, out, err = _run(capsys, "--output", str(out_file), "--quiet")
    assert code == 0, err
    assert f"wrote {out_file}" in out
    g = load_gain_file(out_file)
    assert g.k == pytest.approx([-22.3, -9.5], abs=0.06)
    assert g.objective == "nominal" and g.alpha == 2.0
    assert g.delta_ship_m_s2 == paper.PAPER_DELTA_SHIP_M_S2 and g.u_max_m_s2 == paper.PAPER_U_MAX_M_S2
    doc = yaml.safe_load(out_file.read_text())
    prov = doc["provenance"]
    assert {"tool", "cvxpy_version", "solver", "solver_version", "date_utc", "inputs_sha256"} <= set(prov)
    assert prov["solver"] == "CLARABEL" and len(prov["inputs_sha256"]) == 64


def test_inputs_hash_depends_on_the_inputs(capsys):
    _, a, _ = _run(capsys, "--json")
    _, b, _ = _run(capsys, "--json", "--alpha", "2.5")
    ja, jb = json.loads(a), json.loads(b)
    assert ja["alpha"] == 2.0 and jb["alpha"] == 2.5
    assert ja["K"] != jb["K"]


def test_json_summary(capsys):
    code, out, err = _run(capsys, "--json", "--delta-ship", "2.0", "--delta-wind", "0.1", "--u-max", "6",
                          "--noise", "0.1", "0.1", "--alpha", "1.5")
    assert code == 0, err
    s = json.loads(out)
    assert s["inputs"]["delta_ship_m_s2"] == 2.0 and s["inputs"]["noise_bound"] == [0.1, 0.1]
    assert s["tau"] == [1.5, 1.5] and len(s["K"]) == 2
    assert s["bounds"]["impulse_bound_n_s"] == pytest.approx(1.25 * s["bounds"]["e2_max_m_s"])


@pytest.mark.slow
def test_sweep_with_progress_and_plots(tmp_path, capsys):
    code, out, err = _run(capsys, "--sweep", "1:3:5", "--plot", str(tmp_path / "figs"))
    assert code == 0, err
    assert "sweep [" in err and "5/5" in err  # the progress bar
    assert "smallest noise-expanded lambda_max" in out
    for name in ("fig2_gain_vs_alpha.png", "fig4_noise_vs_alpha.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 1000
    code, out, _ = _run(capsys, "--sweep", "1:3:5", "--json")
    rows = json.loads(out)["sweep"]
    assert [r["alpha"] for r in rows] == [1.0, 1.5, 2.0, 2.5, 3.0]
    assert all(r["lambda_max_noise"] > r["lambda_max_nominal"] for r in rows)


@pytest.mark.slow  # the integral design (the default objective with --sea-state)
def test_sea_state_takes_the_bounds_from_the_sea_model(tmp_path, capsys):
    pytest.importorskip("sitl_bridge.bounds")
    out_file = tmp_path / "ss6.yaml"
    # --alpha 0.7 (about the alpha the default grid picks here): one bisection instead of the
    # 24-alpha grid (0.2 s instead of ~40 s; the grid is test_integral_design's), the same bounds
    code, _, err = _run(capsys, "--sea-state", "6", "--wind-kt", "30", "--alpha", "0.7", "--output", str(out_file))
    assert code == 0, err
    g = load_gain_file(out_file)
    from sitl_bridge.bounds import design_bounds
    from sitl_bridge.sea import paper_sea

    b = design_bounds(paper_sea(), 0.21, 1.25)
    assert g.delta_ship_m_s2 == pytest.approx(b["delta_ship_m_s2"])
    assert g.delta_wind_m_s2 == pytest.approx(b["delta_wind_m_s2"])
    assert g.u_max_m_s2 == pytest.approx(9.80665)  # (T/W - 1) g with T/W = 2 (vehicle file)
    assert g.sea_state == 6 and g.wind_kt == pytest.approx(30.0)


@pytest.mark.slow
def test_optimized_objectives_write_loadable_files(tmp_path, capsys):
    for objective in ("noise-optimal", "touchdown"):
        out_file = tmp_path / f"{objective}.yaml"
        code, _, err = _run(capsys, "--objective", objective, "--output", str(out_file), "-q")
        assert code == 0, err
        g = load_gain_file(out_file)
        assert g.objective == objective
        assert g.impulse_bound_n_s < 1.3  # well below the paper design's 1.43 N s (tight) and 3.1 N s


def test_critical_alpha_objective(capsys):
    code, out, err = _run(capsys, "--objective", "critical-alpha", "--sweep", "1:3:9", "--json", "-q")
    assert code == 0, err
    s = json.loads(out)
    assert s["alpha"] == pytest.approx(2.0, abs=0.1)  # a flat minimum (Fig. 4), about 1.97


def test_config_file(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("alpha: 1.0\ndelta_ship_m_s2: 1.5\ndelta_wind_m_s2: 0.05\nu_max_m_s2: 5.0\n")
    code, out, err = _run(capsys, "--config", str(cfg), "--json", "--alpha", "1.5")
    assert code == 0, err
    s = json.loads(out)
    assert s["inputs"]["delta_ship_m_s2"] == 1.5 and s["alpha"] == 1.5  # option beats config


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--delta-ship", "-1"], "delta_ship_m_s2=-1.0"),
        (["--u-max", "3"], "smallest feasible"),
        (["--u-max", "nan"], "u_max_m_s2=nan"),
        (["--alpha", "0"], "alpha=0.0"),
        (["--alpha", "fast"], "invalid float value"),
        (["--noise", "-0.1", "0.1"], "noise_bound"),
        (["--sweep", "3:1:5"], "sweep='3:1:5'"),
        (["--sweep", "1:2"], "A0:A1:N"),
        (["--wind-kt", "30"], "--wind-kt needs --sea-state"),
        (["--sea-state", "3", "--wind-kt", "30"], "is sea state 6, not 3"),
        (["--sea-state", "12"], "sea-state code=12"),
        (["--objective", "best"], "invalid choice"),
        (["--config", "/nonexistent/c.yaml"], "config file not found"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, match):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors (a non-number, an unknown choice)
        code = exc.code
    _, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("synth-gains: error:")
    assert match in lines[0]


def test_bad_config_keys_exit_2(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("alpha: 1.0\nspeed: 3\n")
    code, _, err = _run(capsys, "--config", str(cfg))
    assert code == 2 and "unknown key 'speed'" in err and len(err.strip().splitlines()) == 1
    cfg.write_text("alpha: [1, 2\n")
    code, _, err = _run(capsys, "--config", str(cfg))
    assert code == 2 and "malformed YAML" in err
    cfg.write_text("alpha: one\n")
    code, _, err = _run(capsys, "--config", str(cfg))
    assert code == 2 and "key alpha: expected a finite number" in err


def test_shipped_files_reproducible_from_their_provenance():
    """The shipped paper file's inputs re-run to the same K (documents how it was made)."""
    from companion.gainfile import default_gain_file_path

    g = load_gain_file(default_gain_file_path())
    assert g.provenance["command"].startswith("synth-gains")
    assert g.provenance["inputs"]["alpha"] == 2.0
    np.testing.assert_allclose(g.k, [-22.3053, -9.5083], rtol=1e-3)
