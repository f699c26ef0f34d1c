"""house_stats: the style statistics the houses doc cites count what the houses hold."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_muvla.constants import CATEGORIES
from lerobot_muvla.eval.house_stats import instance_rooms, main, style_stats
from lerobot_muvla.sim.houses import generate_house


def test_counts_match_the_houses():
    seeds = range(3, 6)
    houses = [generate_house(s, "default") for s in seeds]
    s = style_stats("default", seeds, progress=False)
    assert s["houses"] == 3 and sum(s["rooms"]["counts"].values()) == 3
    assert s["rooms"]["max"] == max(len(h.rooms) for h in houses)
    assert sum(s["layouts"].values()) == 3 and set(s["layouts"]) <= {"guillotine", "spine"}
    instances = sum(len(np.unique(h.box_instance[h.box_instance > 0])) for h in houses)
    assert sum(v["count"] for v in s["instances"].values()) == instances
    assert s["area_m2"]["max"] == pytest.approx(max(h.area for h in houses))
    assert s["doorways"]["count"] == sum(len(h.doors) for h in houses) and s["doorways"]["open_walls"] == 0
    assert all(0.0 <= v <= 1.0 for v in s["goal_category_present"].values())
    # the pinned houses pass the checks the episodes rely on
    assert s["one_navigable_component"] == 3 and s["navigability_checks_pass"] == 3


def test_instances_stand_in_the_rooms_their_kind_allows():
    placed = instance_rooms(generate_house(7, "default"))
    assert {c for c, _ in placed} <= set(CATEGORIES)
    assert all(kind == "bathroom" for c, kind in placed if c == "toilet")


def test_cli_json_and_bad_input(capsys):
    assert main(["--style", "open_plan", "--seeds", "200000", "200001", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["style"] == "open_plan" and out["houses"] == 1 and len(out["layouts"]) == 1
    assert main(["--style", "castle"]) == 2
    assert "castle" in capsys.readouterr().err
    assert main(["--seeds", "5", "5"]) == 2
