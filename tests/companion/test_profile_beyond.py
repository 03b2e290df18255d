"""companion/data/profile_beyond.yaml is the paper's profile with exactly the beyond-the-paper
switches changed (so the two cannot drift apart), and it loads."""

from __future__ import annotations

import yaml

from companion.profile import BEYOND_PROFILE_PATH, PAPER_PROFILE_PATH, load_profile

SWITCHED = {"relative_estimator": True, "touchdown_rule": "predicted",
            "final_sink_height_m": 0.28,  # the predicted rule's hold 3 cm higher (docs/control.md section 10)
            "touchdown_height_bias_m": 0.4}  # the contact zone widened for the estimate's height error (section 10)


def test_beyond_profile_is_the_paper_profile_with_the_switches_on():
    paper = yaml.safe_load(PAPER_PROFILE_PATH.read_text())
    beyond = yaml.safe_load(BEYOND_PROFILE_PATH.read_text())
    assert beyond.keys() == paper.keys()
    diff = {k: beyond[k] for k in beyond if beyond[k] != paper[k]}
    assert diff == SWITCHED
    assert all(paper[k] != v for k, v in SWITCHED.items())  # the paper's profile keeps them off


def test_beyond_profile_loads_with_the_switches():
    p = load_profile(BEYOND_PROFILE_PATH)
    assert p.relative_estimator is True and p.touchdown_rule == "predicted"
    assert load_profile().touchdown_rule == "sink" and load_profile().relative_estimator is False
