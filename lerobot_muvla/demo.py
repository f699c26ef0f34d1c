"""``make demo``: the project's main job, run end to end on what exists today.

Today that is the embedded ObjectNav simulator with its reference agents: it evaluates the oracle
and the random baseline on pinned val episodes with the shared metrics, prints an SR/SPL table,
and writes a top-down picture and an episode video. The later stages of the full pipeline
(demonstrations, the three stage datasets, MUVLA training) are listed as not yet built.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

NOT_YET_BUILT = [
    "frontier (FBE) and L3MVN-style exploration agents (issue 5)",
    "demonstration collection and the three stage datasets (issue 6)",
    "the MUVLA policy, stage-2 training with lerobot-train and lerobot-eval (issue 7)",
    "stages 1 and 3 and the ablations (issue 8)",
    "the full reproduction tables (issue 9)",
]


def _record_episode(episode, out_dir: Path) -> dict:
    """Play one oracle episode with rendering on; save its top-down PNG and its video."""
    from lerobot.utils.io_utils import write_video

    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv
    from lerobot_muvla.sim.topdown import save_topdown_png

    env = ObjectNavEnv(episodes=[episode])
    agent = make_agent("oracle")
    obs, info = env.reset(options={"episode_index": 0})
    agent.reset(env.sim)
    frames = [env.render()]
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(agent.act(obs))
        frames.append(env.render())
        done = term or trunc
    png = out_dir / "oracle_episode_topdown.png"
    save_topdown_png(
        png, env.sim.world.house, path=[(x, y) for x, y, _ in env.sim.trajectory], goal_category=episode.goal
    )
    video = out_dir / "oracle_episode.mp4"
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
    p.add_argument("--episodes", type=int, default=50, help="pinned val episodes per agent")
    args = p.parse_args(argv)
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.eval.metrics import aggregate
    from lerobot_muvla.eval.run import evaluate, write_rows
    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    t0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    episodes = load_episodes(pinned_episode_file("val"))[: args.episodes]
    print(f"[1/2] evaluating agents on {len(episodes)} pinned val episodes")
    table = {}
    for name in ("random", "oracle"):
        rows = evaluate(make_agent(name, seed=0), episodes)
        table[name] = {"agent": name, **aggregate(rows)}
        write_rows(out / f"eval_{name}", rows, table[name])
    print("[2/2] recording an oracle episode (top-down picture and video)")
    longest = max(episodes, key=lambda e: e.geodesic_distance)  # the most to look at
    media = _record_episode(longest, out)

    print()
    print(f"| agent  | SR    | SPL   | SoftSPL | DTG (m) |   ({len(episodes)} val episodes)")
    print("|--------|-------|-------|---------|---------|")
    for name, s in table.items():
        print(
            f"| {name:<6} | {s['success']:.3f} | {s['spl']:.3f} | {s['soft_spl']:.3f}   | {s['distance_to_goal']:.2f}    |"
        )
    print()
    print("Not built yet (the demo grows with them):")
    for item in NOT_YET_BUILT:
        print(f"  - {item}")
    summary = {
        "results": table,
        "media": media,
        "out": str(out),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"\nOutputs in {out}/: eval_*/episodes.jsonl, {Path(media['topdown_png']).name}, {Path(media['video']).name}"
    )
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
