"""``companion --config FILE``: every option of the command line in one YAML file.

The file is validated like the other parameter files (:mod:`companion.params`): an unknown key,
a wrong type, a value out of range or a missing unit give one line naming the file, the key and
what was expected (exit 2). Keys are the long options without their dashes, ``_`` for ``-``,
with the unit in the name where the option has one (``link_timeout_s`` for ``--link-timeout``).
Options given on the command line override the file (:func:`apply_to_parser`).

Example (``deploy/companion.yaml``)::

    mode: service
    autopilot: /dev/ttyAMA0,921600
    autopilot_type: auto
    gains: /etc/ship-landing/gains.yaml
    log: /var/log/ship-landing
    log_keep_sorties: 50
    log_max_total_mb: 2000
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from companion.params import from_mapping, param, read_yaml

MODES = ("once", "service")
"""``mode``: ``once`` lands now and exits (the default, what ``ship-landing`` and the tests run);
``service`` waits for a landing request, lands, and waits again (:mod:`companion.service`)."""


@dataclass(frozen=True)
class CompanionFile:
    """The keys of a ``companion --config`` file (every one optional; ``""``: the option's default)."""

    mode: str = param("-", default="once", choices=MODES)
    autopilot: str = param("-", default="", doc="pymavlink URL or serial device,baud")
    ship: str = param("-", default="")
    pad_sensor: str = param("-", default="", doc="the pad camera's LANDING_TARGET link, udpin:HOST:PORT (companion/pad_sensor.py)")
    gains: str = param("-", default="")
    vehicle: str = param("-", default="")
    profile: str = param("-", default="")
    autopilot_type: str = param("-", default="auto", choices=("auto", "px4", "ardupilot"))
    controller: str = param("-", default="ie", choices=("ie", "pid"))
    log: str = param("-", default="")
    no_log: bool = param("-", default=False)
    signing_key: str = param("-", default="")
    link_timeout_s: float = param("s", default=10.0, gt=0.0)
    max_time_s: float = param("s", default=0.0, ge=0.0, doc="0: no limit")
    time_source: str = param("-", default="wall", choices=("wall", "telemetry"))
    no_rx_nap: bool = param("-", default=False, doc="wake for every datagram (companion/daemon_nap.py)")
    verbose: int = param("-", default=0, ge=0, le=2)
    log_keep_sorties: int = param("-", default=100, ge=1, le=100000)
    log_max_total_mb: float = param("MB", default=4000.0, gt=0.0)
    log_max_file_mb: float = param("MB", default=20.0, gt=0.0)
    ready_period_s: float = param("s", default=30.0, gt=0.0)
    max_sorties: int = param("-", default=0, ge=0, doc="0: serve until stopped")
    no_service_check: bool = param("-", default=False)
    accept_gains_outside_limits: bool = param("-", default=False)


NOT_IN_FILE = ("check", "check_json")
"""Options that are one-off actions, not settings (``companion --check``): command line only."""

DEST_OF_KEY = {"link_timeout_s": "link_timeout", "max_time_s": "max_time", "ready_period_s": "ready_period"}
"""The argparse destination of a file key when it is not the key itself."""


def load_config_file(path: str | Path) -> CompanionFile:
    """Read and validate a ``--config`` file (one-line :class:`ConfigError` on a problem)."""
    data = read_yaml(path)
    if data is None:
        data = {}
    return from_mapping(CompanionFile, data, source=str(path))


PATH_KEYS = ("gains", "vehicle", "profile", "log", "signing_key")
"""File keys that name a file or directory: a relative path is taken from the config file's own
directory (a unit file's working directory is not the configuration's)."""


def parser_defaults(cfg: CompanionFile, given: set[str], base_dir: Path | None = None) -> dict[str, Any]:
    """The argparse defaults the file sets: only the keys present in it (``given``), the
    empty strings and the zero time limit meaning "the option's own default"; the relative
    paths of :data:`PATH_KEYS` taken from ``base_dir``."""
    out: dict[str, Any] = {}
    for f in fields(cfg):
        if f.name not in given:
            continue
        value = getattr(cfg, f.name)
        if value == "" or (f.name == "max_time_s" and value == 0.0):
            continue
        if f.name in PATH_KEYS and base_dir is not None and not Path(value).is_absolute():
            value = str(base_dir / value)
        out[DEST_OF_KEY.get(f.name, f.name)] = value
    return out


def apply_to_parser(parser: argparse.ArgumentParser, argv: list[str] | None) -> None:
    """If ``argv`` names ``--config FILE``, load it and make its values the parser's defaults,
    so that the options on the command line override the file."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", default=None)
    known, _ = pre.parse_known_args(argv)
    if known.config is None:
        return
    cfg = load_config_file(known.config)
    raw = read_yaml(known.config) or {}
    parser.set_defaults(**parser_defaults(cfg, set(map(str, raw)), Path(known.config).resolve().parent))


__all__ = ["MODES", "NOT_IN_FILE", "CompanionFile", "apply_to_parser", "load_config_file", "parser_defaults"]
