"""``sitl-bridge --hover-thrust-error F`` / ``--hover-thrust-error-sd SD``: the persona's hover
parameter differs from the true hover thrust (issue 14 item 1); the true value goes to the record."""

from __future__ import annotations

import argparse

import pytest

from companion.errors import ConfigError
from sitl_bridge.cli import build, build_parser, hover_thrust_error


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def test_the_error_is_fixed_or_drawn_from_the_seed():
    assert hover_thrust_error(_args()) == 0.0
    assert hover_thrust_error(_args("--hover-thrust-error=-0.3")) == -0.3
    a = hover_thrust_error(_args("--hover-thrust-error-sd", "0.1", "--seed", "4"))
    assert a == hover_thrust_error(_args("--hover-thrust-error-sd", "0.1", "--seed", "4")) != 0.0
    assert a != hover_thrust_error(_args("--hover-thrust-error-sd", "0.1", "--seed", "5"))
    for argv, text in ((("--hover-thrust-error", "0.9"), "expected a fraction"),
                       (("--hover-thrust-error", "0.1", "--hover-thrust-error-sd", "0.1"), "not both")):
        with pytest.raises(ConfigError, match=text):
            hover_thrust_error(_args(*argv))


@pytest.mark.slow
@pytest.mark.parametrize("kind, name, err", [("px4", "MPC_THR_HOVER", -0.3), ("ardupilot", "MOT_THST_HOVER", 0.3)])
def test_the_persona_reports_the_wrong_hover_thrust(kind, name, err):
    server, world = build(_args("--autopilot-type", kind, f"--hover-thrust-error={err}"))
    true = world.config.vehicle.hover_thrust_norm
    assert server.persona.params[name] == pytest.approx(true * (1 + err), rel=1e-6)
    assert server.persona.hover_thrust_norm == pytest.approx(true * (1 + err), rel=1e-6)
