"""The stage-1 map-understanding check: fact scoring by hand, the parser against the ground truth
(a model that writes the true D_t scores 1.0), and a run on the fixture with its controls."""

from __future__ import annotations

import pytest

from lerobot_muvla.eval.map_understanding import (
    CONDITIONS,
    _frame_counts,
    evaluate,
    f1_difference,
    prior_facts,
    score,
    stated_facts,
    truth_facts,
)


def test_score_by_hand():
    truth = [
        {("chair", "ahead", "about 1 m"), ("bed", "left", "about 2 m")},
        {("sofa", "right", "about 3 m")},
    ]
    stated = [{("chair", "ahead", "about 1 m"), ("bed", "right", "about 2 m")}, set()]
    s = score(stated, truth)
    assert s["fact_precision"] == 0.5 and s["fact_recall"] == pytest.approx(1 / 3, abs=1e-4)
    assert s["fact_f1"] == pytest.approx(0.4, abs=1e-4)
    assert s["category_f1"] == pytest.approx(0.8, abs=1e-4)  # chair and bed right, sofa missed
    assert s["facts_stated_per_frame"] == 1.0
    with pytest.raises(ValueError, match="stated fact sets"):
        score(stated, truth[:1])


def test_prior_control_and_bootstrap_difference_by_hand():
    chair, bed, sofa = ("chair", "ahead", "about 1 m"), ("bed", "left", "about 2 m"), ("sofa", "right", "far")
    truth = [{chair, bed}, {chair}, {chair, sofa}, {chair}]
    prior, n = prior_facts(truth)
    # chair alone: F1 = 2*4/(4+6) = 0.8; chair + bed: 2*5/(8+6) = 0.714; so one fact is best
    assert (prior, n) == ({chair}, 1)
    assert prior_facts(truth, 2)[1] == 2 and chair in prior_facts(truth, 2)[0]  # a fixed budget
    exact = _frame_counts(truth, truth)
    assert exact.tolist() == [[2, 2, 2], [1, 1, 1], [2, 2, 2], [1, 1, 1]]
    d = f1_difference(exact, _frame_counts([prior] * 4, truth), n_boot=500)
    assert d["fact_f1_difference"] == pytest.approx(0.2)
    assert d["ci95_low"] <= 0.2 <= d["ci95_high"] and d["ci95_low"] >= 0.0
    same = f1_difference(exact, exact, n_boot=200)
    assert same == {"fact_f1_difference": 0.0, "ci95_low": 0.0, "ci95_high": 0.0}


def test_a_generation_cut_off_in_its_object_list_is_scored_on_its_complete_items():
    cut = "Objects: a chair ahead about 1 m; a bed left about 2 m; a pla"
    assert stated_facts(cut) == {("chair", "ahead", "about 1 m"), ("bed", "left", "about 2 m")}
    done = "Objects: a chair ahead about 1 m. Space: ahead free for about 1 m"
    assert stated_facts(done) == {("chair", "ahead", "about 1 m")}


@pytest.fixture(scope="module")
def stage1(tmp_path_factory):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_muvla.data.fixture import build_fixture

    root = build_fixture(tmp_path_factory.mktemp("mu"), stages=("stage1",))["stage1"]
    return LeRobotDataset("local/stage1", root=root)


def test_the_true_description_states_exactly_the_true_facts(stage1):
    rows = stage1.hf_dataset.select_columns(["text.description", "text.facts"])
    n_with_objects = 0
    for row in rows:
        truth = truth_facts(row["text.facts"])
        assert stated_facts(row["text.description"]) == truth
        n_with_objects += bool(truth)
    assert n_with_objects > 10


def test_evaluate_runs_all_conditions_on_the_fixture(stage1):
    import torch

    from tests.test_policy import tiny_policy

    torch.manual_seed(0)
    policy = tiny_policy(stage="map_understanding")
    result = evaluate(policy, stage1, n_frames=6, batch_size=4, max_new_tokens=8, progress=False)
    controls = ("shuffled", "blank", "prior_matched", "prior_best")
    assert result["n_frames"] == 6 and set(result["conditions"]) == {"map", *controls}
    assert set(CONDITIONS) < set(result["conditions"])
    assert set(result["difference"]) == {f"map - {c}" for c in controls}
    assert result["conditions"]["prior_best"]["fact_f1"] > 0
    budget = max(1, round(result["conditions"]["map"]["facts_stated_per_frame"]))
    assert 1 <= result["prior_n_facts"]["prior_matched"] <= budget
    for s in result["conditions"].values():
        assert all(0.0 <= s[k] <= 1.0 for k in ("fact_precision", "fact_recall", "fact_f1", "category_f1"))
    assert result["examples"] and "Objects:" in result["examples"][0]["truth"]


def test_cli_writes_out_into_a_folder_that_does_not_exist_yet(stage1, tmp_path, capsys):
    # make reproduce-small found this: OUT/map_understanding/ did not exist, and the result of the
    # whole check was lost on the final write.
    import json

    import torch

    from lerobot_muvla.eval.map_understanding import main
    from tests.test_policy import tiny_policy

    torch.manual_seed(0)
    tiny_policy(stage="map_understanding").save_pretrained(tmp_path / "ckpt")
    out = tmp_path / "new" / "map_understanding" / "full.json"
    argv = ["--checkpoint", str(tmp_path / "ckpt"), "--dataset", str(stage1.root), "--frames", "4"]
    assert main([*argv, "--max-new-tokens", "8", "--json", "--out", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written["n_frames"] == 4 and written == json.loads(capsys.readouterr().out.splitlines()[-1])
    assert list(out.parent.iterdir()) == [out]  # no temp file left beside it
