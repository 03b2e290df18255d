"""``companion --config FILE``: every option from one YAML file, validated like the parameter
files (one line naming the key and what was expected, exit 2), the command line overriding it."""

from pathlib import Path

import pytest

from companion.cli import build_parser, main
from companion.config_file import CompanionFile, apply_to_parser, load_config_file
from companion.errors import ConfigError


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "companion.yaml"
    p.write_text(text, encoding="utf-8")
    return p


def parse(argv):
    p = build_parser()
    apply_to_parser(p, argv)
    return p.parse_args(argv)


def test_every_option_has_a_key():
    """Each option of the command line (but --config, --help, --version and the one-off actions)
    is a key."""
    keys = {f for f in CompanionFile.__dataclass_fields__}
    from companion.config_file import DEST_OF_KEY, NOT_IN_FILE

    dests = {a.dest for a in build_parser()._actions if a.dest not in ("help", "version", "config", *NOT_IN_FILE)}

    assert dests <= {DEST_OF_KEY.get(k, k) for k in keys} | {"mode"}, dests - {DEST_OF_KEY.get(k, k) for k in keys}


def test_file_values_and_command_line_override(tmp_path):
    cfg = write(tmp_path, "mode: service\nautopilot: udpin:127.0.0.1:15000\nlink_timeout_s: 4\n"
                          "log: logs\nlog_keep_sorties: 7\nverbose: 1\n")
    args = parse(["--config", str(cfg)])
    assert args.mode == "service" and args.autopilot == "udpin:127.0.0.1:15000"
    assert args.link_timeout == 4.0 and args.log_keep_sorties == 7 and args.verbose == 1
    assert args.log == str(tmp_path / "logs")  # relative to the file's directory
    args = parse(["--config", str(cfg), "--link-timeout", "9", "--autopilot", "udpin:127.0.0.1:16000"])
    assert args.link_timeout == 9.0 and args.autopilot == "udpin:127.0.0.1:16000"
    assert args.log_keep_sorties == 7
    assert parse([]).mode == "once"  # the one-shot stays the default


@pytest.mark.parametrize(("text", "words"), [
    ("link_timeout: 4\n", "unknown key 'link_timeout'"),
    ("link_timeout_s: '4 s'\n", "key link_timeout_s: expected a number > 0 (s)"),
    ("link_timeout_s: -1\n", "key link_timeout_s: expected a number > 0 (s)"),
    ("log_max_total_mb: big\n", "key log_max_total_mb: expected a number > 0 (MB)"),
    ("mode: daemon\n", "key mode: expected one of 'once', 'service'"),
    ("no_log: 1\n", "key no_log: expected true or false"),
    ("- a\n- b\n", "expected a mapping"),
    ("mode: [\n", "malformed YAML"),
])
def test_bad_file_one_line_exit_2(tmp_path, capsys, text, words):
    cfg = write(tmp_path, text)
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        load_config_file(cfg)
    code = main(["--config", str(cfg)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert str(cfg) in lines[0] and words.split(":")[0] in lines[0], lines[0]


def test_missing_file(tmp_path, capsys):
    code = main(["--config", str(tmp_path / "nope.yaml")])
    err = capsys.readouterr().err
    assert code == 2 and "file not found" in err and len(err.strip().splitlines()) == 1


def test_deploy_example_is_valid():
    """The example of docs/deploy.md (deploy/companion.yaml) loads."""
    path = Path(__file__).resolve().parents[2] / "deploy" / "companion.yaml"
    cfg = load_config_file(path)
    assert cfg.mode == "service"


def test_systemd_unit_runs_the_config_file():
    """deploy/companion.service: the service reads the example's path, restarts, stops by SIGTERM."""
    import configparser

    root = Path(__file__).resolve().parents[2]
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # systemd keys are case-sensitive
    unit.read(root / "deploy" / "companion.service")
    svc = unit["Service"]
    argv = svc["ExecStart"].split()
    assert argv[0].endswith("/companion") and argv[1] == "--config"
    assert argv[2] == "/etc/shipdeck/companion.yaml" and argv[2] in (root / "docs" / "deploy.md").read_text()
    assert svc["Restart"] == "always" and svc["KillSignal"] == "SIGTERM"
    assert "/var/log/shipdeck" in svc["ReadWritePaths"]
    assert load_config_file(root / "deploy" / "companion.yaml").log == "/var/log/shipdeck"


def test_check_wins_over_a_service_config(tmp_path, monkeypatch):
    """``companion --config FILE --check`` with ``mode: service`` in the file runs the check (the
    field checklist's first step), not the service."""
    import companion.service_cli as sc

    cfg = write(tmp_path, "mode: service\nautopilot: udpin:127.0.0.1:1\n")
    called = []
    monkeypatch.setattr(sc, "run_service", lambda *a, **k: called.append(a) or 0)
    args = parse(["--config", str(cfg), "--check"])
    assert args.mode == "service" and args.check
    main(["--config", str(cfg), "--no-log", "--check", "--link-timeout", "0.2"])
    assert called == []
    main(["--config", str(cfg), "--no-log", "--link-timeout", "0.2"])
    assert len(called) == 1
