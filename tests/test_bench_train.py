"""muvla-bench train: its input checks, and (slow) a real measurement on the fixture through
lerobot-train, whose numbers must be what the runs logged."""

from __future__ import annotations

import json

import pytest

from lerobot_muvla.bench.cli import main as bench_main
from lerobot_muvla.bench.train_bench import logged_means, run_train_benchmark
from lerobot_muvla.data.fixture import build_fixture


def test_refuses_runs_longer_than_the_first_epoch_and_bad_input(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"total_frames": 100}))
    with pytest.raises(ValueError, match=r"more than the first epoch .*100 frames"):
        run_train_benchmark("behavior_cloning", str(tmp_path), steps=(2, 4), batch_size=32)
    with pytest.raises(ValueError, match="0 < SHORT < LONG"):
        run_train_benchmark("behavior_cloning", str(tmp_path), steps=(4, 4))
    with pytest.raises(ValueError, match="--stage 'stage2'"):
        run_train_benchmark("stage2", str(tmp_path))
    with pytest.raises(ValueError, match="--reader 'fast'"):
        run_train_benchmark("behavior_cloning", str(tmp_path), reader="fast")
    with pytest.raises(FileNotFoundError, match="meta/info.json not found"):
        run_train_benchmark("behavior_cloning", str(tmp_path / "nope"))


def test_reads_lerobot_trains_last_logged_averages():
    log = (
        "step:5 smpl:20 updt_s:0.500 data_s:0.100 smp/s:9\nstep:10 smpl:40 updt_s:0.400 data_s:0.020 smp/s:12"
    )
    assert logged_means(log) == {"updt_s": 0.4, "data_s": 0.02}


def test_refuses_a_long_run_no_slower_than_the_short_one(tmp_path, monkeypatch):
    """Start-up noise can make the long run no slower: the bench says so instead of a negative rate."""
    import lerobot_muvla.bench.train_bench as tb

    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"total_frames": 10_000}))
    walls = iter([12.0, 11.5])
    monkeypatch.setattr(tb, "timed_run", lambda cmd, env: (next(walls), ""))
    monkeypatch.setattr(tb, "in_process_rates", lambda *a, **k: {})
    with pytest.raises(
        RuntimeError, match=r"25-step run took 11.5 s, no longer than the 5-step run \(12.0 s\)"
    ):
        run_train_benchmark("behavior_cloning", str(tmp_path), steps=(5, 25))


@pytest.mark.slow  # two lerobot-train start-ups on a fresh dataset (~60 s)
def test_measures_the_real_lerobot_train_on_the_fixture(tmp_path, capsys):
    """The default-size model on a dataset no process has loaded yet: its 29 extra steps (~3 s on 2
    cores) must stand clear of the start-up's noise, with the Arrow cache built before either run."""
    stage2 = build_fixture(tmp_path / "data", stages=("stage2",))["stage2"]
    argv = ["train", "--stage", "behavior_cloning", "--dataset", str(stage2), "--steps", "1", "30"]
    argv += ["--batch-size", "4", "--num-workers", "0", "--seconds", "1", "--keep", str(tmp_path / "runs")]
    assert bench_main([*argv, "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    runs = result["runs"]
    rate = (30 - 1) * 4 / (runs["30"]["wall_s"] - runs["1"]["wall_s"])
    assert result["lerobot_train_samples_per_s"] == pytest.approx(rate, rel=0.02)
    assert result["model_only_samples_per_s"] > 0 and result["data_only_samples_per_s_one_core"] > 0
    assert result["data_only_window_reader_samples_per_s_one_core"] > 0 and result["reader"] == "window"
    assert not list((tmp_path / "runs").rglob("model.safetensors"))  # --save_checkpoint=false
