"""``make demo``: the project's main job, end to end, as the smallest profile of the reproduce pipeline.

``policies/demo.json`` is a profile of ``python -m lerobot_muvla.reproduce``, run here step by step
with the same commands (resumable: a rerun skips what is complete; a new --out starts afresh):
1. collect a small mixed-quality demonstration set on train houses (dataset_scripts/collect.py);
2. build the three stage datasets (dataset_scripts/build_stages.py);
3. train MUVLA's three stages briefly, in order, with ``muvla-train`` (three ``lerobot-train`` runs,
   each continuing the previous checkpoint);
4. evaluate the non-learned agents (random, FBE, L3MVN-style, oracle), the smoke run's stage-2 and
   stage-3 checkpoints and the shipped navigator (``checkpoints/muvla_objectnav``) with
   ``muvla-eval`` on the same pinned val episodes, and write the report (OUT/RESULTS.md);
then record the oracle's and the shipped navigator's play of one episode (top-down pictures and
videos) and print an SR / SPL table. The brief training is a smoke run of the real pipeline, not a
trained navigator: its MUVLA rows are what a few hundred steps on a few thousand frames give. The
shipped checkpoint is the trained one (its model card, checkpoints/muvla_objectnav/README.md, says
how it was made).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "policies" / "demo.json"
SHIPPED = REPO / "checkpoints" / "muvla_objectnav"
NOT_IN_THE_DEMO = [
    "the ablations (muvla-train --list) and the longer runs of docs/RESULTS.md (make reproduce)",
    "hub push / pull (dataset_scripts/push.py, docs/hub.md)",
]
# Table rows: the eval folder's name under OUT/eval/<split>/, and its label.
ROWS = (
    ("random", "random"),
    ("fbe", "fbe"),
    ("l3mvn", "l3mvn"),
    ("oracle", "oracle"),
    ("muvla_stage1_stage2", "muvla 1+2 (smoke run)"),
    ("muvla_full", "muvla 1+2+3 (smoke run)"),
    ("muvla_shipped", "muvla (shipped checkpoint)"),
)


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
    p.add_argument("--profile", default=str(PROFILE), help="a reproduce profile (default policies/demo.json)")
    args = p.parse_args(argv)
    from lerobot_muvla.eval.policy_agent import PolicyAgent
    from lerobot_muvla.reproduce import Plan, execute, load_profile
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file
    from lerobot_muvla.subprocess_runner import SubprocessRunner

    t0 = time.perf_counter()
    if not (SHIPPED / "model.safetensors").is_file():
        raise SystemExit(f"demo: the shipped checkpoint {SHIPPED} is missing (a partial clone?)")
    plan = Plan(load_profile(args.profile), args.out)
    out, spec = plan.out, plan.profile.eval
    split = spec.agent_splits[0]
    if execute(plan, runner=SubprocessRunner(every_s=15.0, throttle_lines=True)) != 0:
        raise SystemExit(f"demo: a step failed; its log is under {out}/logs/ (rerun to resume)")

    episodes = load_episodes(pinned_episode_file(split))[: spec.episodes]
    longest = max(episodes, key=lambda e: e.geodesic_distance)  # the most to look at
    print(f"recording the oracle's and the shipped navigator's play of {longest.episode_id}", flush=True)
    media = _record_episode(longest, out)
    media["navigator"] = _record_episode(longest, out, PolicyAgent(SHIPPED), "muvla_shipped")

    table = {}
    for folder, label in ROWS:
        summary = out / "eval" / split / folder / "summary.json"
        if summary.is_file():
            table[label] = json.loads(summary.read_text())
    print()
    print(
        f"| agent                      | SR    | SPL   | SoftSPL | DTG (m) |   ({len(episodes)} {split} episodes)"
    )
    print("|----------------------------|-------|-------|---------|---------|")
    for name, s in table.items():
        sr, spl, soft, dtg = s["success"], s["spl"], s["soft_spl"], s["distance_to_goal"]
        print(f"| {name:<26} | {sr:.3f} | {spl:.3f} | {soft:.3f}   | {dtg:.2f}    |")
    print()
    print("Not in the demo:")
    for item in NOT_IN_THE_DEMO:
        print(f"  - {item}")
    results, _ = plan.report_paths()
    summary = {
        "results": table,
        "media": media,
        "report": str(results),
        "datasets": str(out / "stages"),
        "checkpoints": {
            "stage2": str(plan.final_run("stage1_stage2")) if "stage1_stage2" in plan.profile.ablations else None,
            "stage3": str(plan.final_run("full")),
            "shipped": str(SHIPPED),
        },
        "out": str(out),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"\nOutputs in {out}/: eval/{split}/*/ (per-episode JSONL), traj/, stages/stage{{1,2,3}}/, runs/full/,"
    )
    shipped = media["navigator"]
    print(
        f"  RESULTS.md, images/, {Path(media['topdown_png']).name}, {Path(media['video']).name}, "
        f"{Path(shipped['topdown_png']).name}, {Path(shipped['video']).name}, logs/, timings.json, summary.json"
    )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
