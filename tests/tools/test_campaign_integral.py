"""The campaign's integral on/off switch and the persona's hover-thrust error (issue 14 items 1, 5)."""

from __future__ import annotations

import pytest

from companion.params import load_vehicle
from tools import campaign as cp


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def test_persona_hover_parameter_differs_from_the_true_hover_thrust(vehicle):
    for kind, name in (("px4", "MPC_THR_HOVER"), ("ardupilot", "MOT_THST_HOVER")):
        for err in (-0.3, 0.3):
            pt = cp.PersonaThrust(kind, vehicle, hover_thrust_error=err)
            assert pt.hover_true == pytest.approx(vehicle.hover_thrust_norm)
            assert pt.hover == pytest.approx(vehicle.hover_thrust_norm * (1 + err))
            assert float(pt.persona.params[name]) == pytest.approx(pt.hover)
            assert pt.thrust_mapping(vehicle.mass_kg).hover_thrust == pytest.approx(pt.hover)
    with pytest.raises(cp.CampaignError, match="outside the firmware's range"):
        cp.PersonaThrust("ardupilot", vehicle, hover_thrust_error=0.5)  # 0.75 > MOT_THST_HOVER's 0.6875


def test_integral_cells_share_the_seeds_and_resolve_their_files():
    t = cp.CampaignSpec(n=3, batch=3, seas=["paper", "4"], gain_files=["integral"], integral=["on", "off"],
                        hover_thrust_errors=[-0.3, 0.3]).tasks()
    assert len(t) == 2 * 2 * 2
    assert {(x.integral, x.hover_thrust_error) for x in t} == {("on", -0.3), ("on", 0.3), ("off", -0.3), ("off", 0.3)}
    assert len({x.world_seed for x in t if x.sea == "paper"}) == 1  # the same seas for every cell
    assert cp.resolve_gain_file("integral", "paper").name == "ss6_integral.yaml"
    assert cp.resolve_gain_file("integral", "4").name == "ss4_integral.yaml"
    for kw, text in ((dict(integral=["maybe"]), "--integral"), (dict(hover_thrust_errors=[0.9]), "--hover-thrust-error")):
        with pytest.raises(cp.CampaignError, match=text):
            cp.CampaignSpec(**kw).tasks()


@pytest.mark.slow
def test_integral_removes_the_hover_offset_on_the_same_seeds():
    rows = {}
    for integ in ("on", "off"):
        out = cp.run_batch(cp.BatchTask(seed=5, sea="paper", persona="px4", controller="ie", gain_file="integral",
                                        batch=1, horizon_s=30.0, hover_thrust_error=-0.3, integral=integ))
        rows[integ] = out["rows"]
    for on, off in zip(rows["on"], rows["off"], strict=True):
        assert on["world_seed"] == off["world_seed"] and on["integral"] == "on" and off["integral"] == "off"
        assert abs(on["track_mean_e1_m"]) < 0.02
        assert off["track_mean_e1_m"] < -0.1  # the paper's law sags by g (1/0.7 - 1) / |K_1|
        assert on["hover_thrust_param"] == pytest.approx(0.7 * on["hover_thrust_true"])
