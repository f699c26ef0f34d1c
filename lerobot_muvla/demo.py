"""``make demo``: the project's main job, end to end on what exists today.

1. evaluate the non-learned agents (random, FBE, L3MVN-style, oracle) on pinned val episodes;
2. collect a small mixed-quality demonstration set on train houses (dataset_scripts/collect.py);
3. build the three stage datasets (dataset_scripts/build_stages.py);
4. train MUVLA's three stages briefly, in order, with ``muvla-train`` (three ``lerobot-train`` runs,
   each continuing the previous checkpoint);
5. evaluate the stage-2 and stage-3 checkpoints with ``muvla-eval --checkpoint`` on the same episodes;
6. evaluate the shipped navigator (``checkpoints/muvla_objectnav``) on the same episodes and record
   one of its episodes;
then print an SR / SPL table with MUVLA rows and write top-down pictures and episode videos.
The brief training is a smoke run of the real pipeline, not a trained navigator: its MUVLA rows are
what a few hundred steps on a few thousand frames give. The shipped checkpoint is the trained one
(its model card, checkpoints/muvla_objectnav/README.md, says how it was made).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "checkpoints" / "muvla_objectnav"
NOT_IN_THE_DEMO = [
    "the ablations (muvla-train --list) and the longer runs of docs/RESULTS.md (make reproduce)",
    "hub push / pull (dataset_scripts/push.py, docs/hub.md)",
]


def _run(cmd: list[str], log: Path) -> None:
    """Run a pipeline command, its output in a log file and its latest line echoed every 15 s as
    progress; fail loudly with the log's tail."""
    from lerobot_muvla.subprocess_runner import SubprocessRunner

    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE"}
    print("    $ " + " ".join(cmd), flush=True)
    log.unlink(missing_ok=True)  # the runner appends; a rerun's log starts afresh
    rc = SubprocessRunner(every_s=15.0, throttle_lines=True)(cmd, log=log, env=env, cwd=REPO)
    if rc != 0:
        tail = log.read_text().splitlines()[-15:]
        raise SystemExit(f"demo: command failed (rc {rc}), log {log}:\n" + "\n".join(tail))


def _eval_checkpoint(ckpt: Path, n_episodes: int, folder: Path) -> dict:
    """muvla-eval on the first ``n_episodes`` pinned val episodes (log beside ``folder``); its summary."""
    muvla_eval = Path(sys.executable).parent / "muvla-eval"
    cmd = [str(muvla_eval), "--checkpoint", str(ckpt), "--episodes", str(n_episodes), "--json", "--out", str(folder)]
    _run(cmd, folder.with_suffix(".log"))
    return json.loads((folder / "summary.json").read_text())


def _record_episode(episode, out_dir: Path, agent=None, name: str = "oracle") -> dict:
    """Play one episode (the oracle's unless ``agent`` is given) with rendering on; save its
    top-down PNG and its video as ``<name>_episode_topdown.png`` / ``<name>_episode.mp4``."""
    from lerobot.utils.io_utils import write_video

    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.sim.topdown import save_topdown_png

    env = ObjectNavEnv(episodes=[episode])
    agent = agent or make_agent("oracle")
    obs, info = env.reset(options={"episode_index": 0})
    agent.reset(env.sim)
    frames = [env.render()]
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs))
        frames.append(env.render())
        done = term or trunc
    png = out_dir / f"{name}_episode_topdown.png"
    path = [(x, y) for x, y, _ in env.sim.trajectory]
    save_topdown_png(png, env.sim.world.house, path=path, goal_category=episode.goal)
    video = out_dir / f"{name}_episode.mp4"
    write_video(video, frames, fps=env.metadata["render_fps"])
    return {
        "topdown_png": str(png),
        "video": str(video),
        "steps": len(frames) - 1,
        "success": info["is_success"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="muvla-demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="outputs/demo")
    p.add_argument("--episodes", type=int, default=30, help="pinned val episodes per agent")
    p.add_argument("--demos", type=int, default=16, help="demonstration episodes to collect")
    p.add_argument(
        "--train-steps",
        type=int,
        default=200,
        help="lerobot-train steps of stage 2; stage 1 runs a fifth of them (its text targets cost ~5x a "
        "BC sample), stage 3 half",
    )
    args = p.parse_args(argv)
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.eval.run import evaluate, write_rows
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file
    from lerobot_muvla.sim.metrics import aggregate

    t0 = time.perf_counter()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    episodes = load_episodes(pinned_episode_file("val"))[: args.episodes]

    if not (SHIPPED / "model.safetensors").is_file():
        raise SystemExit(f"demo: the shipped checkpoint {SHIPPED} is missing (a partial clone?)")
    print(f"[1/6] evaluating agents on {len(episodes)} pinned val episodes", flush=True)
    table = {}
    for name in ("random", "fbe", "l3mvn", "oracle"):
        rows = evaluate(make_agent(name, seed=0), episodes)
        table[name] = {"agent": name, **aggregate(rows)}
        write_rows(out / f"eval_{name}", rows, table[name])

    print(f"[2/6] collecting {args.demos} mixed-quality demonstrations on train houses", flush=True)
    traj = out / "trajectories"
    _run(
        [
            py,
            "dataset_scripts/collect.py",
            "--out",
            str(traj),
            "--episodes",
            str(args.demos),
            "--episodes-per-house",
            "4",
            "--seed",
            "0",
            "--no-progress",
        ],
        out / "collect.log",
    )

    print("[3/6] building the three stage datasets", flush=True)
    stages = out / "stages"
    _run(
        [
            py,
            "dataset_scripts/build_stages.py",
            "--trajectories",
            str(traj),
            "--out",
            str(stages),
            "--overwrite",
            "--no-progress",
        ],
        out / "build_stages.log",
    )

    steps = {1: max(args.train_steps // 5, 1), 2: args.train_steps, 3: max(args.train_steps // 2, 1)}
    print(
        f"[4/6] training MUVLA stages 1, 2, 3 with muvla-train ({steps[1]} / {steps[2]} / {steps[3]} steps)",
        flush=True,
    )
    from lerobot_muvla.reproduce import write_recipes

    recipes = out / "recipes"
    write_recipes(REPO / "policies", recipes, steps)
    train = out / "train"
    shutil.rmtree(train, ignore_errors=True)  # a fresh demo, not a resumed one
    _run(
        [
            str(Path(py).parent / "muvla-train"),
            f"--data={stages}",
            f"--output-root={train}",
            f"--recipes={recipes}",
            "--",
            "--batch_size=16",
            "--log_freq=50",
        ],
        out / "train.log",
    )

    print(
        "[5/6] evaluating the smoke-run checkpoints with the same metrics; recording an oracle episode",
        flush=True,
    )
    checkpoints = {}
    for n, name in ((2, "behavior_cloning"), (3, "reward_amplification")):
        ckpt = train / "full" / f"stage{n}_{name}"
        checkpoints[n] = str(ckpt)
        label = "muvla 1+2 (smoke run)" if n == 2 else "muvla 1+2+3 (smoke run)"
        table[label] = _eval_checkpoint(ckpt, len(episodes), out / f"eval_muvla_stage{n}")
    longest = max(episodes, key=lambda e: e.geodesic_distance)  # the most to look at
    media = _record_episode(longest, out)

    print(f"[6/6] evaluating the shipped navigator {SHIPPED.relative_to(REPO)}; recording its episode", flush=True)
    table["muvla (shipped checkpoint)"] = _eval_checkpoint(SHIPPED, len(episodes), out / "eval_muvla_shipped")
    from lerobot_muvla.eval.policy_agent import PolicyAgent

    media["navigator"] = _record_episode(longest, out, PolicyAgent(SHIPPED), "muvla_shipped")
    checkpoints["shipped"] = str(SHIPPED)

    print()
    print(
        f"| agent                      | SR    | SPL   | SoftSPL | DTG (m) |   ({len(episodes)} val episodes)"
    )
    print("|----------------------------|-------|-------|---------|---------|")
    for name, s in table.items():
        sr, spl, soft, dtg = s["success"], s["spl"], s["soft_spl"], s["distance_to_goal"]
        print(f"| {name:<26} | {sr:.3f} | {spl:.3f} | {soft:.3f}   | {dtg:.2f}    |")
    print()
    print("Not in the demo:")
    for item in NOT_IN_THE_DEMO:
        print(f"  - {item}")
    summary = {
        "results": table,
        "media": media,
        "datasets": str(stages),
        "checkpoints": checkpoints,
        "out": str(out),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"\nOutputs in {out}/: eval_*/ (per-episode JSONL), trajectories/, stages/stage{{1,2,3}}/, train/full/,"
    )
    shipped = media["navigator"]
    print(
        f"  {Path(media['topdown_png']).name}, {Path(media['video']).name}, {Path(shipped['topdown_png']).name}, "
        f"{Path(shipped['video']).name}, *.log, summary.json"
    )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
