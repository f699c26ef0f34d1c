"""Map description I_t, D_t, template CoT, the LLM hook, and vocabulary closure."""

import math

import numpy as np
import pytest

from lerobot_muvla.constants import CATEGORIES, CATEGORY_INDEX, task_description
from lerobot_muvla.mapping import (
    CH_CATEGORY0,
    CH_EXPLORED,
    CH_OBSTACLE,
    NUM_CHANNELS,
    VOCABULARY,
    CoTGenerator,
    PromptedCoT,
    TemplateCoT,
    actions_text,
    describe,
    extract_facts,
    generate_cot,
    map_description,
    out_of_vocabulary,
    parse_object_facts,
    tokenize,
)
from lerobot_muvla.mapping.facts import direction_of, distance_bucket, summarize_trajectory, view_radius_m

M = 240  # 12 m maps keep the tests fast


def cell_of(x, y):
    return int(math.floor(y / 0.05)) + M // 2, int(math.floor(x / 0.05)) + M // 2


def open_map(radius_m=5.0):
    """Explored disc around the origin with a ring wall at radius_m."""
    grid = np.zeros((NUM_CHANNELS, M, M), np.uint8)
    rr, cc = np.mgrid[0:M, 0:M]
    d = np.hypot((rr - M // 2 + 0.5) * 0.05, (cc - M // 2 + 0.5) * 0.05)
    grid[CH_EXPLORED][d <= radius_m] = 1
    grid[CH_OBSTACLE][(d > radius_m - 0.1) & (d <= radius_m)] = 1
    return grid


def put_object(grid, pose, forward, left, category, half=2):
    x, y, yaw = pose
    ox = x + forward * math.cos(yaw) - left * math.sin(yaw)
    oy = y + forward * math.sin(yaw) + left * math.cos(yaw)
    r, c = cell_of(ox, oy)
    sl = (slice(r - half, r + half + 1), slice(c - half, c + half + 1))
    grid[CH_OBSTACLE][sl] = 1
    grid[CH_CATEGORY0 + CATEGORY_INDEX[category]][sl] = 1


@pytest.mark.parametrize("yaw", [0.0, 0.9, math.pi, -1.7])
def test_object_on_the_left_is_described_as_left(yaw):
    pose = (0.3, 0.2, yaw)
    grid = open_map()
    put_object(grid, pose, 0.0, 2.0, "chair")
    put_object(grid, pose, 3.0, -3.0, "sofa")
    facts = extract_facts(grid, pose, goal="chair")
    text = describe(facts)
    assert "a chair left about 2 m" in text
    assert "a sofa ahead-right 4 to 6 m" in text
    keys = facts.object_keys()
    assert ("chair", "left", "about 2 m") in keys and ("sofa", "ahead-right", "4 to 6 m") in keys
    assert {(c, d, b) for c, d, b, _ in parse_object_facts(text)} == keys


def test_view_radius_keeps_only_objects_the_map_image_shows():
    pose = (0.3, 0.2, 0.6)
    grid = open_map()
    put_object(grid, pose, 2.0, 0.0, "chair")  # 2 m ahead: in the 4 m view
    put_object(grid, pose, -4.5, 0.0, "sofa")  # 4.5 m behind: its nearest cell ~4.4 m away, outside
    put_object(grid, pose, 0.0, 3.95, "bed", half=4)  # centre outside 4 m, nearest cells inside
    whole = extract_facts(grid, pose)
    view = extract_facts(grid, pose, view_radius=view_radius_m(8.0))
    assert {c for c, _, _ in whole.object_keys()} == {"chair", "sofa", "bed"}
    assert {c for c, _, _ in view.object_keys()} == {"chair", "bed"}
    assert all(o.distance_m < 4.0 for o in view.objects)
    assert view.sectors == whole.sectors  # only the objects are limited
    assert "sofa" not in describe(view) and "sofa" in describe(whole)
    with pytest.raises(ValueError, match="crop_m"):
        view_radius_m(0.0)


def test_directions_and_buckets():
    expected = [
        "ahead",
        "ahead-left",
        "left",
        "behind-left",
        "behind",
        "behind-right",
        "right",
        "ahead-right",
    ]
    assert [direction_of(math.radians(45 * k)) for k in range(8)] == expected
    assert direction_of(math.radians(-22)) == "ahead" and direction_of(math.radians(-23)) == "ahead-right"
    assert direction_of(math.radians(179)) == "behind" and direction_of(math.radians(-179)) == "behind"
    assert [distance_bucket(d) for d in (0.3, 1.6, 3.0, 5.0, 9.0)] == [
        "about 1 m",
        "about 2 m",
        "about 3 m",
        "4 to 6 m",
        "far",
    ]


def test_space_and_unexplored_description():
    grid = open_map()
    pose = (0.0, 0.0, 0.0)
    # A wall 1.5 m ahead; behind the agent nothing is explored.
    r0, c0 = cell_of(1.5, 0.0)
    grid[CH_OBSTACLE, r0 - 30 : r0 + 30, c0 : c0 + 2] = 1
    grid[CH_EXPLORED, :, : M // 2 - 4] = 0
    grid[CH_OBSTACLE, :, : M // 2 - 4] = 0
    facts = extract_facts(grid, pose)
    ahead, behind = facts.sector("ahead"), facts.sector("behind")
    assert ahead.ends == "obstacle" and ahead.free_m == pytest.approx(1.5, abs=0.06)
    assert behind.ends == "unexplored" and behind.unexplored == "mostly"
    assert ahead.unexplored == "none"
    text = describe(facts)
    assert (
        "ahead free for about 2 m, then an obstacle" in text
        or "ahead free for about 1 m, then an obstacle" in text
    )
    assert "Unexplored: mostly" in text and "behind" in text.split("Unexplored:")[1]


def test_trajectory_summary_and_actions():
    poses = [(0.0, 0.0, 0.0)]
    for _ in range(12):  # forward 3 m
        x, y, yaw = poses[-1]
        poses.append((x + 0.25, y, yaw))
    for _ in range(3):  # turn left 90°
        x, y, yaw = poses[-1]
        poses.append((x, y, yaw + math.radians(30)))
    for _ in range(4):  # forward 1 m
        x, y, yaw = poses[-1]
        poses.append((x + 0.25 * math.cos(yaw), y + 0.25 * math.sin(yaw), yaw))
    t = summarize_trajectory(np.array(poses))
    assert t.steps == 19 and t.distance_m == pytest.approx(4.0)
    assert [k for k, _ in t.segments] == ["forward", "turn", "forward"]
    facts = extract_facts(open_map(), poses[-1], np.array(poses))
    text = describe(facts)
    assert (
        "Trajectory: 19 steps, travelled about 4 m; recently moved forward about 3 m, turned left, moved forward about 1 m."
        in text
    )
    assert "The start is about 3 m left." in text  # start (0, 0); agent at (3, 1) facing +y: bearing 108°
    assert actions_text([1] * 12 + [2] * 3 + [1] * 4 + [0]) == (
        "Actions: move forward (12), turn left (3), move forward (4), stop (1)."
    )
    long = actions_text([1, 2] * 20, max_runs=4)
    assert long.startswith("Actions: 36 earlier actions, then move forward (1), turn left (1)")
    with pytest.raises(ValueError, match="unknown action id 7"):
        actions_text([7])
    assert map_description(facts, [1, 1]).endswith("Actions: move forward (2).")


def test_template_cot_conclusions():
    pose = (0.0, 0.0, 0.0)
    grid = open_map()
    put_object(grid, pose, 2.0, 2.0, "bed")
    cot = TemplateCoT()
    seen = cot(extract_facts(grid, pose, goal="bed"), "")
    assert seen.startswith(
        "[template] Trajectory: I have just started. Scene: I see a bed ahead-left about 3 m"
    )
    assert (
        "Conclusion: the bed is ahead-left about 3 m, so I should turn slightly left and move forward to reach it."
        in seen
    )
    close = open_map()
    put_object(close, pose, 0.5, 0.0, "toilet", half=1)
    assert "close enough, so I should stop" in cot(extract_facts(close, pose, goal="toilet"), "")
    # Goal not seen, a related object seen: go where it is.
    rel = open_map()
    put_object(rel, pose, 0.0, -3.0, "sink")
    text = cot(extract_facts(rel, pose, goal="toilet"), "")
    assert "no toilet is seen yet, but a sink is right about 3 m and toilets are often near sinks" in text
    # Nothing related: head for free space leading into unexplored area.
    frontier = np.zeros((NUM_CHANNELS, M, M), np.uint8)
    r, c = cell_of(0, 0)
    frontier[CH_EXPLORED, r - 6 : r + 40, c - 16 : c + 16] = 1  # a 1.6 m corridor to the left, then unknown
    frontier[CH_OBSTACLE, r - 6 : r + 40, c - 17] = 1
    frontier[CH_OBSTACLE, r - 6 : r + 40, c + 16] = 1
    text = cot(extract_facts(frontier, pose, goal="chair"), "")
    assert "no chair is seen yet; left is the most promising direction" in text
    assert "so I should turn left and move forward" in text


def test_cot_generator_hook():
    facts = extract_facts(open_map(), (0, 0, 0), goal="plant")
    prompts = []

    def fake_llm(prompt: str) -> str:
        prompts.append(prompt)
        return "  I will look left.  "

    gen = PromptedCoT(fake_llm)
    assert isinstance(gen, CoTGenerator) and isinstance(TemplateCoT(), CoTGenerator)
    d = map_description(facts, [1])
    assert generate_cot(facts, d, gen) == "I will look left."
    assert d in prompts[0] and "Goal: plant." in prompts[0]
    assert generate_cot(facts, d).startswith("[template]")


def random_map(rng):
    grid = np.zeros((NUM_CHANNELS, M, M), np.uint8)
    for _ in range(rng.integers(0, 6)):
        r, c = rng.integers(0, M, 2)
        s = rng.integers(5, 80)
        grid[CH_EXPLORED, r : r + s, c : c + s] = 1
    for _ in range(rng.integers(0, 10)):
        r, c = rng.integers(0, M, 2)
        grid[CH_OBSTACLE, r : r + rng.integers(1, 30), c : c + rng.integers(1, 4)] = 1
    for _ in range(rng.integers(0, 25)):
        r, c = rng.integers(0, M - 6, 2)
        k = rng.integers(0, len(CATEGORIES))
        grid[CH_OBSTACLE, r : r + 4, c : c + 4] = 1
        grid[CH_CATEGORY0 + k, r : r + 4, c : c + 4] = 1
    return grid


def test_vocabulary_is_closed_over_random_maps():
    rng = np.random.default_rng(0)
    cot = TemplateCoT()
    for n in range(150):
        grid = random_map(rng)
        steps = int(rng.integers(0, 600))
        poses = np.cumsum(rng.normal(0, 0.2, (steps + 1, 3)), axis=0) * (rng.random() < 0.9)
        goal = None if n % 7 == 0 else CATEGORIES[int(rng.integers(0, len(CATEGORIES)))]
        facts = extract_facts(grid, poses[-1], poses, goal=goal)
        d = map_description(facts, rng.integers(0, 4, steps))
        text = d + " " + cot(facts, d)
        assert out_of_vocabulary(text) == [], (text, out_of_vocabulary(text))
    for c in CATEGORIES:
        assert out_of_vocabulary(task_description(c)) == []
    assert len(VOCABULARY) == len(set(VOCABULARY)) and "ahead-left" in VOCABULARY and "Find" in VOCABULARY
    assert out_of_vocabulary("a zebra left") == ["zebra"]
    assert tokenize("ahead-left about 2 m; (3).") == [
        "ahead-left",
        "about",
        "2",
        "m",
        ";",
        "(",
        "3",
        ")",
        ".",
    ]
