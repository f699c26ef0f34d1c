"""Per-split statistics: do two house distributions really differ where navigation cares?

    python -m lerobot_muvla.eval.split_stats                          # table over every evaluation split
    python -m lerobot_muvla.eval.split_stats --json                   # the same as one JSON object
    python -m lerobot_muvla.eval.split_stats --agents oracle fbe      # plus the agents' SR / SPL (minutes)

Houses are those of a split's pinned episodes. A zero-shot split is only a transfer test if its
houses differ from the training ones in size, layout and clutter, and if that makes the task
different (longer start distances, lower scores for the same agent); this puts both side by side.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from dataclasses import asdict, dataclass, field

import numpy as np

from lerobot_muvla.constants import AGENT_HEIGHT
from lerobot_muvla.sim.episodes import EVAL_SPLITS, SPLIT_STYLES, Episode, load_episodes, pinned_episode_file
from lerobot_muvla.sim.house_checks import navigable_mask
from lerobot_muvla.sim.scene import STRUCTURE, House, footprint_mask, interior_mask


@dataclass
class SplitStats:
    """Means over a split's houses (house_*) and episodes (geodesic_*), plus agent scores if run."""

    split: str
    style: str
    n_houses: int
    n_episodes: int
    house_area_m2: float
    rooms_per_house: float
    open_spaces_per_house: float  # rooms joined by open-plan openings count as one space
    largest_space_m2: float  # floor of each house's largest space (room or merged rooms)
    ensuite_bathroom_share: float  # bathrooms whose doors all lead into bedrooms
    furniture_floor_share: float  # floor under furniture reaching below the agent's height
    navigable_floor_share: float  # floor where the agent (radius 0.18 m) can stand
    geodesic_start_m: float
    geodesic_start_max_m: float
    agents: dict[str, dict[str, float]] = field(default_factory=dict)


def house_measures(house: House) -> dict[str, float]:
    """Size, layout and clutter numbers of one house (a few ms)."""
    rooms = house.rooms
    doors = getattr(house, "doors", [])
    neighbours: dict[int, set[int]] = defaultdict(set)
    parent = list(range(len(rooms)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for d in doors:
        neighbours[d.room_a].add(d.room_b)
        neighbours[d.room_b].add(d.room_a)
        if getattr(d, "open", False):
            parent[root(d.room_a)] = root(d.room_b)
    space_area: dict[int, float] = defaultdict(float)
    for i, r in enumerate(rooms):
        space_area[root(i)] += r.area
    baths = [i for i, r in enumerate(rooms) if r.kind == "bathroom"]
    ensuite = [i for i in baths if neighbours[i] and all(rooms[j].kind == "bedroom" for j in neighbours[i])]
    # walls and lintels are the structure boxes that reach the ceiling; everything else is furniture
    wall = (house.box_category == STRUCTURE) & (house.boxes[:, 5] >= house.wall_height - 1e-4)
    furniture = _subset(house, ~wall)
    interior = interior_mask(house)
    covered = footprint_mask(furniture, 0.0, AGENT_HEIGHT) & interior
    return {
        "area": house.area,
        "rooms": float(len(rooms)),
        "open_spaces": float(len(space_area)),
        "largest_space": float(max(space_area.values())),
        "bathrooms": float(len(baths)),
        "ensuite_bathrooms": float(len(ensuite)),
        "furniture_share": float(covered.sum() / interior.sum()),
        "navigable_share": float(navigable_mask(house).sum() / interior.sum()),
    }


def _subset(house: House, keep: np.ndarray) -> House:
    return House(
        seed=house.seed,
        style=house.style,
        width=house.width,
        depth=house.depth,
        wall_height=house.wall_height,
        rooms=house.rooms,
        boxes=house.boxes[keep],
        box_category=house.box_category[keep],
        box_instance=house.box_instance[keep],
        box_color=house.box_color[keep],
    )


def split_stats(
    split: str,
    episodes: list[Episode] | None = None,
    agents: tuple[str, ...] = (),
    max_episodes: int | None = None,
    progress: bool = False,
) -> SplitStats:
    """Statistics of a split's pinned episodes (or the given ones), the agents evaluated on them if named."""
    from lerobot_muvla.sim.houses import generate_house

    if episodes is None:
        episodes = load_episodes(pinned_episode_file(split))
    if max_episodes is not None:
        episodes = episodes[:max_episodes]
    if not episodes:
        raise ValueError(f"split {split!r}: no episodes to measure")
    keys = sorted({(e.house_seed, e.style) for e in episodes})
    per_house = [house_measures(generate_house(seed, style)) for seed, style in keys]

    def mean(key: str) -> float:
        return float(np.mean([m[key] for m in per_house]))

    baths = sum(m["bathrooms"] for m in per_house)
    geodesic = np.array([e.geodesic_distance for e in episodes])
    stats = SplitStats(
        split=split,
        style=",".join(sorted({style for _, style in keys})),
        n_houses=len(keys),
        n_episodes=len(episodes),
        house_area_m2=mean("area"),
        rooms_per_house=mean("rooms"),
        open_spaces_per_house=mean("open_spaces"),
        largest_space_m2=mean("largest_space"),
        ensuite_bathroom_share=float(sum(m["ensuite_bathrooms"] for m in per_house) / baths)
        if baths
        else 0.0,
        furniture_floor_share=mean("furniture_share"),
        navigable_floor_share=mean("navigable_share"),
        geodesic_start_m=float(geodesic.mean()),
        geodesic_start_max_m=float(geodesic.max()),
    )
    if agents:
        from lerobot_muvla.agents import make_agent
        from lerobot_muvla.eval.run import evaluate
        from lerobot_muvla.sim.metrics import aggregate

        for name in agents:
            summary = aggregate(evaluate(make_agent(name, seed=0), episodes, progress=progress))
            stats.agents[name] = {"success": summary["success"], "spl": summary["spl"]}
    return stats


_COLUMNS = (
    ("style", "style", "{}"),
    ("houses", "n_houses", "{}"),
    ("episodes", "n_episodes", "{}"),
    ("area m²", "house_area_m2", "{:.1f}"),
    ("rooms", "rooms_per_house", "{:.2f}"),
    ("open spaces", "open_spaces_per_house", "{:.2f}"),
    ("largest space m²", "largest_space_m2", "{:.1f}"),
    ("en-suite baths", "ensuite_bathroom_share", "{:.2f}"),
    ("furniture floor", "furniture_floor_share", "{:.3f}"),
    ("navigable floor", "navigable_floor_share", "{:.3f}"),
    ("geodesic m (max)", None, None),
)


def format_table(rows: list[SplitStats]) -> str:
    """A markdown table, one row per split, agents' SR / SPL as extra columns."""
    agents = sorted({a for r in rows for a in r.agents})
    head = ["split"] + [c[0] for c in _COLUMNS] + [f"{a} SR / SPL" for a in agents]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r.split]
        for _, attr, fmt in _COLUMNS:
            if attr is None:
                cells.append(f"{r.geodesic_start_m:.2f} ({r.geodesic_start_max_m:.1f})")
            else:
                cells.append(fmt.format(getattr(r, attr)))
        for a in agents:
            s = r.agents.get(a)
            cells.append(f"{s['success']:.3f} / {s['spl']:.3f}" if s else "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m lerobot_muvla.eval.split_stats", description=__doc__.splitlines()[0]
    )
    p.add_argument("--splits", nargs="+", default=list(EVAL_SPLITS), help=f"default: {' '.join(EVAL_SPLITS)}")
    p.add_argument("--agents", nargs="*", default=[], help="also evaluate these agents (e.g. oracle fbe)")
    p.add_argument("--episodes", type=int, default=None, help="first N episodes of each split (default: all)")
    p.add_argument("--json", action="store_true", help="print only the JSON object on stdout")
    args = p.parse_args(argv)
    if args.agents:
        from lerobot_muvla.agents import AGENT_NAMES

        unknown = [a for a in args.agents if a not in AGENT_NAMES]
        if unknown:
            p.error(f"unknown agent(s) {unknown}; known: {sorted(AGENT_NAMES)}")
    rows = []
    for split in args.splits:
        try:
            rows.append(
                split_stats(split, agents=tuple(args.agents), max_episodes=args.episodes, progress=True)
            )
        except (FileNotFoundError, ValueError) as e:
            print(f"split_stats: {e}", file=sys.stderr)
            return 2
    if not args.json:
        print(format_table(rows))
    print(
        json.dumps({"styles": {s: SPLIT_STYLES[s] for s in args.splits}, "splits": [asdict(r) for r in rows]})
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
