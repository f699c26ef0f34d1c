"""eval/input_use.py: which inputs a policy acts on (accuracy with each input blanked or shuffled)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_muvla.eval.input_use import (
    CONDITIONS,
    MAP_CONDITIONS,
    RING_CONDITIONS,
    action_scores,
    derangement,
    main,
    replace_ring,
    ring_mask,
)


def test_derangement_moves_every_sample():
    for n in (2, 3, 17):
        perm = derangement(n, seed=n)
        assert sorted(perm.tolist()) == list(range(n)) and not np.any(perm == np.arange(n))
    with pytest.raises(ValueError, match="at least 2 samples"):
        derangement(1, 0)


def test_action_scores_by_hand():
    # 2 samples x 2 steps, 4 actions; sample 1's second step is padding.
    logits = torch.full((2, 2, 4), -5.0)
    logits[0, 0, 0] = logits[0, 1, 1] = 5.0  # predicts STOP, forward
    logits[1, 0, 2] = logits[1, 1, 3] = 5.0  # predicts left, (right on the padded step)
    targets = torch.tensor([[0, 2], [0, 0]])
    pad = torch.tensor([[False, False], [False, True]])
    s = action_scores(logits, targets, pad)
    assert s["action_accuracy"] == pytest.approx(1 / 3, abs=1e-4)  # 1 right of 3 valid steps
    assert s["first_action_accuracy"] == 0.5
    assert s["stop_precision"] == 1.0 and s["stop_recall"] == 0.5  # 1 STOP said, 2 true STOPs


def test_evaluate_on_the_fixture(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_muvla.data.fixture import build_fixture
    from lerobot_muvla.eval.input_use import evaluate
    from tests.test_policy import tiny_policy

    root = build_fixture(tmp_path / "data", stages=("stage2",))["stage2"]
    deltas = {k: [-0.3, -0.2, -0.1, 0.0] for k in ("observation.images.rgb", "observation.images.map")}
    deltas["action"] = [0.0, 0.1, 0.2, 0.3]
    dataset = LeRobotDataset("local/stage2", root=root, delta_timestamps=deltas, video_backend="pyav")
    for use_map, ring_px in ((True, 0), (False, 0), (True, 4)):
        policy = tiny_policy(seed=0, with_map=use_map, use_map=use_map, map_horizon_px=ring_px)
        pre, _ = make_pre_post_processors(policy.config, dataset_stats=None)
        result = evaluate(policy, pre, dataset, n_samples=24, seed=0, batch_size=16, progress=False)
        # goal_unmarked only for a policy whose maps mark the goal (the fixture's do not), the ring's
        # conditions only for one trained with the ring
        expected = [
            c
            for c in CONDITIONS
            if (use_map or c not in MAP_CONDITIONS)
            and c != "goal_unmarked"
            and (ring_px or c not in RING_CONDITIONS)
        ]
        assert list(result["conditions"]) == expected and result["n_samples"] == 24
        for s in result["conditions"].values():
            assert 0.0 <= s["action_accuracy"] <= 1.0 and s["bc_loss"] > 0
        assert set(result["accuracy_drop"]) == set(result["first_action_changed"]) == set(expected) - {"real"}
        assert all(0.0 <= v <= 1.0 for v in result["first_action_changed"].values())
        assert ("ring_lit_share" in result) == bool(ring_px)


def test_cli_errors_name_the_path(tmp_path, capsys):
    assert main(["--checkpoint", str(tmp_path / "none"), "--dataset", str(tmp_path)]) == 2
    assert "has no config.json" in capsys.readouterr().err


def test_unmark_goal_restores_the_category_colour_only_on_goal_pixels():
    import torch

    from lerobot_muvla.eval.input_use import unmark_goal
    from lerobot_muvla.mapping.palette import CATEGORY_COLORS, GOAL_COLOR

    maps = torch.rand(2, 4, 3, 8, 8)
    maps[0, -1, :, 2, 3] = torch.tensor(GOAL_COLOR) / 255
    maps[1, 0, :, 5, 5] = torch.tensor(GOAL_COLOR) / 255
    out = unmark_goal(maps, ["Find a chair.", "Find a bed."])
    assert torch.allclose(out[0, -1, :, 2, 3], torch.tensor(CATEGORY_COLORS["chair"], dtype=torch.float) / 255)
    assert torch.allclose(out[1, 0, :, 5, 5], torch.tensor(CATEGORY_COLORS["bed"], dtype=torch.float) / 255)
    changed = (out != maps).any(dim=2)
    assert changed.sum() == 2  # nothing else moves


def test_ring_conditions_change_only_the_ring():
    mask = ring_mask(16, 2)
    assert int(mask.sum()) == 16 * 16 - 12 * 12 and not mask[2:14, 2:14].any()
    maps = torch.rand(3, 4, 3, 16, 16)
    other = torch.rand(3, 4, 3, 16, 16)
    blank, swapped = replace_ring(maps, 0.0, mask), replace_ring(maps, other, mask)
    assert torch.equal(blank[..., 2:14, 2:14], maps[..., 2:14, 2:14]) and (blank[..., mask] == 0).all()
    assert torch.equal(swapped[..., mask], other[..., mask])
    assert torch.equal(swapped[..., ~mask], maps[..., ~mask])
