"""Pictures of what a map-based agent saw and did: its semantic map, frontiers, path and goal.

    python -m lerobot_muvla.agents.viz --episode-file envs/objectnav_val.json.gz --index 3 \\
        --agents fbe l3mvn --out docs/images/agents_fbe_vs_l3mvn.png
"""

from __future__ import annotations

import argparse

import numpy as np

from lerobot_muvla.mapping.grid import CH_CATEGORY0, CH_EXPLORED, CH_OBSTACLE

COLORS = {
    "unexplored": (255, 255, 255),
    "explored": (215, 215, 215),
    "obstacle": (70, 70, 70),
    "marks": (230, 0, 230),  # collision and close-range obstacle marks
    "object": (120, 170, 120),
    "goal": (220, 30, 30),
    "path": (30, 60, 220),
    "frontier": (255, 170, 0),
}


def agent_map_image(agent, pad: int = 10, scale: int = 2) -> np.ndarray:
    """RGB image of an ExplorerAgent's map at the end of its episode, +y up, cropped to what it saw."""
    from lerobot_muvla.agents import planner
    from lerobot_muvla.agents.frontier import extract_frontiers
    from lerobot_muvla.constants import AGENT_RADIUS, CELL_SIZE

    grid = agent.mapper.map[0]
    img = np.empty(grid.shape[1:] + (3,), np.uint8)
    img[:] = COLORS["unexplored"]
    img[grid[CH_EXPLORED] > 0] = COLORS["explored"]
    img[grid[CH_OBSTACLE] > 0] = COLORS["obstacle"]
    img[agent.extra_obstacles > 0] = COLORS["marks"]
    img[grid[CH_CATEGORY0:].max(0) > 0] = COLORS["object"]
    obstacle = grid[CH_OBSTACLE] | agent.extra_obstacles
    trav = planner.traversible_map(obstacle, AGENT_RADIUS / CELL_SIZE)
    for f in extract_frontiers(grid[CH_EXPLORED], obstacle, trav, agent.config.min_frontier_cells):
        img[f.cells[:, 0], f.cells[:, 1]] = COLORS["frontier"]
    img[(grid[CH_CATEGORY0 + agent.goal_index] | agent.goal_map) > 0] = COLORS["goal"]
    img[agent.mapper.visited[0] > 0] = COLORS["path"]
    rows, cols = np.nonzero(grid[CH_EXPLORED])
    r0, r1 = max(rows.min() - pad, 0), rows.max() + pad + 1
    c0, c1 = max(cols.min() - pad, 0), cols.max() + pad + 1
    crop = img[r0:r1, c0:c1][::-1]
    return np.kron(crop, np.ones((scale, scale, 1), np.uint8))


def play_and_draw(
    agent_names, episode, width: int = 128, height: int = 128
) -> tuple[list[np.ndarray], list[dict]]:
    """Play one episode with each agent; their end-of-episode map images and result rows."""
    from lerobot_muvla.agents import make_agent
    from lerobot_muvla.envs.objectnav_env import ObjectNavEnv, play_episode

    env = ObjectNavEnv(episodes=[episode], width=width, height=height, render_mode=None)
    images, rows = [], []
    for name in agent_names:
        agent = make_agent(name)
        rows.append(play_episode(env, agent, 0))
        images.append(agent_map_image(agent))
    return images, rows


def side_by_side(images: list[np.ndarray], titles: list[str], gap: int = 8) -> np.ndarray:
    """Images on one white canvas, tops aligned, each titled."""
    from PIL import Image, ImageDraw

    h = max(i.shape[0] for i in images) + 18
    w = sum(i.shape[1] for i in images) + gap * (len(images) - 1)
    canvas = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    x = 0
    for im, title in zip(images, titles, strict=True):
        canvas.paste(Image.fromarray(im), (x, 18))
        draw.text((x + 2, 2), title, fill=(0, 0, 0))
        x += im.shape[1] + gap
    return np.asarray(canvas)


def main(argv=None) -> int:
    from PIL import Image

    from lerobot_muvla.sim.episodes import load_episodes, pinned_episode_file

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episode-file", default=None)
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--agents", nargs="+", default=["fbe", "l3mvn"])
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    episode = load_episodes(args.episode_file or pinned_episode_file("val"))[args.index]
    images, rows = play_and_draw(args.agents, episode)
    titles = [
        f"{n}: {'success' if r['success'] else 'failure'}, SPL {r['spl']:.2f}, {r['num_steps']} steps"
        for n, r in zip(args.agents, rows, strict=True)
    ]
    Image.fromarray(side_by_side(images, titles)).save(args.out)
    print(f"{episode.episode_id} (goal {episode.goal}) -> {args.out}: " + "; ".join(titles))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
