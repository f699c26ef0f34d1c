"""``muvla-bench train``: the real ``lerobot-train`` rate of one stage on a built dataset.

``lerobot-train`` runs twice on the dataset, for two step counts that both stay inside the first
epoch (every sample read from disk and encoded for the first time, as in every new run), and the
rate is the difference: ``(long - short) * batch_size / (t_long - t_short)``. Start-up (imports,
dataset and policy construction, DataLoader workers) and the final save are the same in both runs and
cancel out; the dataset's Arrow cache, which only a first load builds, is built before either run.
Beside it, the two halves apart: the data-only rate (LeRobotDataset items on one core,
what a DataLoader worker delivers) and the model-only rate (the same stage's forward + backward +
AdamW on batches of the same dataset already in memory, the encoders running as in a first epoch:
what the loop would reach if loading cost nothing). Together they say where the time goes.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lerobot_muvla.constants import STAGES
from lerobot_muvla.data.window_reader import SWITCH

LOG_FIELDS = ("updt_s", "data_s")
READERS = ("window", "plain")


def dataset_frames(root: Path) -> int:
    info = root / "meta" / "info.json"
    if not info.is_file():
        raise FileNotFoundError(
            f"{info} not found: --dataset must be a stage folder built by build_stages.py"
        )
    return int(json.loads(info.read_text())["total_frames"])


def lerobot_train_command(
    stage: str,
    dataset: Path,
    steps: int,
    batch_size: int,
    num_workers: int | None,
    out: Path,
    extra: list[str],
) -> list[str]:
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        "--policy.type=muvla",
        f"--policy.stage={stage}",
        "--dataset.repo_id=local/muvla_bench",
        f"--dataset.root={dataset}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--steps={steps}",
        f"--batch_size={batch_size}",
        f"--log_freq={max(1, steps // 2)}",
        "--save_checkpoint=false",
        "--wandb.enable=false",
        f"--output_dir={out}",
    ]
    if num_workers is not None:
        cmd.append(f"--num_workers={num_workers}")
    return cmd + list(extra)


def logged_means(log: str) -> dict[str, float]:
    """The last logged updt_s / data_s (LeRobot's averages over the last log_freq steps)."""
    found = {}
    for field in LOG_FIELDS:
        values = re.findall(rf"\b{field}:([0-9.]+)", log)
        if values:
            found[field] = float(values[-1])
    return found


def timed_run(cmd: list[str], env: dict) -> tuple[float, str]:
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t
    if res.returncode != 0:
        tail = "\n".join((res.stdout + res.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"lerobot-train failed (exit {res.returncode}):\n$ {' '.join(cmd)}\n{tail}")
    return wall, res.stdout + res.stderr


def _items_per_s(ds, order: list[int], seconds: float) -> float:
    reads, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or reads < 32:
        ds[order[reads % len(order)]]
        reads += 1
    return reads / (time.perf_counter() - t0)


def in_process_rates(flags: list[str], batch_size: int, n_batches: int, seconds: float) -> dict:
    """The two halves of a training step, apart, with the config parsed from the same flags as the
    lerobot-train runs and the dataset, policy and pre-processor built as lerobot-train builds them:
    data only (LeRobotDataset items, delta indices and decoding included, one process; with
    LeRobot's own reader and with lerobot_muvla's window reader, data/window_reader.py) and model
    only (forward + backward + optimizer step on real batches held in memory, each used once as in
    a first epoch: the frozen-feature caches only hit where a frame recurs as another sample's
    history, as they do in lerobot-train's first epoch). ``seconds`` is split between the two data
    measurements; the model one times ``n_batches - 1`` steps after a warm-up step."""
    import draccus
    import torch
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets.factory import make_dataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    import lerobot_muvla.lerobot_plugin  # noqa: F401

    cfg = draccus.parse(TrainPipelineConfig, args=flags)
    cfg.validate()
    ds = make_dataset(cfg)
    policy = make_policy(cfg.policy, ds_meta=ds.meta)
    pre, _ = make_pre_post_processors(cfg.policy, dataset_stats=ds.meta.stats)
    order = torch.randperm(len(ds), generator=torch.Generator().manual_seed(0)).tolist()
    window = ds.reader.__dict__.pop("_query_hf_dataset", None)  # the window reader, where installed
    data_plain = _items_per_s(ds, order, seconds / 2)  # LeRobot's own reader
    data_window = None
    if window is not None:
        ds.reader._query_hf_dataset = window
        data_window = _items_per_s(ds, order, seconds / 2)
    loader = torch.utils.data.DataLoader(ds, batch_size=batch_size, shuffle=True, num_workers=0)
    batches = []
    for raw in loader:
        batches.append(pre(raw))
        if len(batches) == n_batches:
            break
    optimizer = cfg.policy.get_optimizer_preset().build(policy.get_optim_params())
    policy.train()

    def step(batch):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    step(batches[0])  # warm-up: allocator, lazy modules
    times = []
    for batch in batches[1:]:  # each batch once, as in a first epoch: no repeats to hit the caches
        t = time.perf_counter()
        step(batch)
        times.append(time.perf_counter() - t)
    return {
        "data_only_samples_per_s_one_core": round(data_plain, 1),
        "data_only_window_reader_samples_per_s_one_core": None
        if data_window is None
        else round(data_window, 1),
        "model_only_samples_per_s": round(batch_size / statistics.median(times), 1),
        "model_only_steps_timed": len(times),
        "threads": torch.get_num_threads(),
    }


def run_train_benchmark(
    stage: str,
    dataset: str,
    steps: tuple[int, int] = (5, 25),
    batch_size: int = 32,
    num_workers: int | None = None,
    extra: list[str] | None = None,
    seconds: float = 10.0,
    keep: str | None = None,
    reader: str = "window",
    model_batches: int = 12,
) -> dict:
    """See the module docstring. ``extra`` goes to both lerobot-train runs (e.g. --policy.path=...);
    ``keep`` keeps both runs' output folders there instead of a temporary folder; ``reader`` "plain"
    runs lerobot-train with LeRobot's own dataset reader (MUVLA_WINDOW_READER=0)."""
    if reader not in READERS:
        raise ValueError(f"--reader {reader!r}: expected one of {', '.join(READERS)}")
    if stage not in STAGES:
        raise ValueError(f"--stage {stage!r}: expected one of {', '.join(STAGES)}")
    short, long = steps
    if not 0 < short < long:
        raise ValueError(f"--steps SHORT LONG needs 0 < SHORT < LONG, got {short} {long}")
    root = Path(dataset).resolve()
    frames = dataset_frames(root)
    if long * batch_size > frames:
        raise ValueError(
            f"{long} steps x batch {batch_size} = {long * batch_size} samples is more than the first epoch "
            f"of {root} ({frames} frames): give fewer --steps or a bigger dataset"
        )
    env = {**os.environ, "HF_HUB_OFFLINE": "1", SWITCH: "0" if reader == "plain" else "1"}
    work = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="muvla_bench_train_"))
    runs = {}
    try:
        # The in-process halves run first: loading the dataset there builds its Arrow cache
        # (~/.cache/huggingface/datasets), which the first lerobot-train run on a new dataset would
        # otherwise pay alone, making the short run the slower one.
        flags = lerobot_train_command(
            stage, root, long, batch_size, num_workers, work / "model_only", extra or []
        )
        model_only = in_process_rates(flags[1:], batch_size, n_batches=model_batches, seconds=seconds)
        for n in (short, long):
            out = work / f"steps_{n}"
            shutil.rmtree(out, ignore_errors=True)
            cmd = lerobot_train_command(stage, root, n, batch_size, num_workers, out, extra or [])
            wall, log = timed_run(cmd, env)
            runs[n] = {"wall_s": round(wall, 2), **logged_means(log)}
    finally:
        if not keep:
            shutil.rmtree(work, ignore_errors=True)
    extra_s = runs[long]["wall_s"] - runs[short]["wall_s"]
    if extra_s <= 0:  # start-up noise larger than the extra steps' time: no rate to report
        raise RuntimeError(
            f"the {long}-step run took {runs[long]['wall_s']} s, no longer than the {short}-step run "
            f"({runs[short]['wall_s']} s): their difference cannot give a rate; measure with more steps "
            "between the two (--steps SHORT LONG) or on a quieter machine"
        )
    rate = (long - short) * batch_size / extra_s
    return {
        "stage": stage,
        "dataset": str(dataset),
        "dataset_frames": frames,
        "batch_size": batch_size,
        "num_workers": num_workers if num_workers is not None else "lerobot-train default",
        "reader": reader,
        "steps": [short, long],
        "runs": {str(k): v for k, v in runs.items()},
        "lerobot_train_samples_per_s": round(rate, 1),
        "startup_s": round(runs[short]["wall_s"] - short * batch_size / rate, 1),
        **model_only,
        "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
