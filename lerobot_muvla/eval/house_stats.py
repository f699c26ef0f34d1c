"""What a house style generates, over a range of seeds: the numbers behind docs/houses_and_renderer.md.

    python -m lerobot_muvla.eval.house_stats --style default --seeds 0 200          # tables
    python -m lerobot_muvla.eval.house_stats --style large --seeds 300000 300200 --json

Sizes, rooms, doorways, clutter, which goal categories a house holds and where their instances
stand, and whether the navigation checks pass (one navigable component; every instance reachable
from its own room). `split_stats` measures the pinned evaluation splits; this measures a style.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, defaultdict

import numpy as np
from tqdm import tqdm

from lerobot_muvla.constants import CATEGORIES, GOAL_CATEGORIES
from lerobot_muvla.eval.split_stats import house_measures
from lerobot_muvla.sim.house_checks import check_navigability, instance_centre
from lerobot_muvla.sim.houses import STYLES, generate_house
from lerobot_muvla.sim.scene import House


def instance_rooms(house: House) -> list[tuple[str, str]]:
    """(category, kind of the room holding its centre) for every object instance of the house."""
    out = []
    for inst in np.unique(house.box_instance[house.box_instance > 0]):
        sel = house.box_instance == inst
        cx, cy = instance_centre(house, int(inst))
        kind = next((r.kind for r in house.rooms if r.x0 <= cx <= r.x1 and r.y0 <= cy <= r.y1), "none")
        out.append((CATEGORIES[int(house.box_category[sel][0])], kind))
    return out


def style_stats(style: str, seeds: range, progress: bool = True) -> dict:
    """Distributions over the houses of one style; shares are of houses unless named otherwise."""
    if style not in STYLES:
        raise ValueError(f"unknown house style {style!r}; expected one of {sorted(STYLES)}")
    if len(seeds) == 0:
        raise ValueError(f"no seeds in {seeds!r}")
    areas, rooms, boxes, widths, open_walls, cats_per_house = [], [], [], [], 0, []
    layouts: Counter[str] = Counter()
    generate_ms = []
    room_areas: dict[str, list[float]] = defaultdict(list)
    present: Counter[str] = Counter()
    where: dict[str, Counter[str]] = defaultdict(Counter)
    measures, one_component, checks_pass = [], 0, 0
    for seed in tqdm(seeds, desc=f"houses {style}", disable=not progress):
        start = time.perf_counter()
        house = generate_house(seed, style)
        generate_ms.append(1e3 * (time.perf_counter() - start))
        areas.append(house.area)
        layouts[house.layout] += 1
        rooms.append(len(house.rooms))
        boxes.append(len(house.boxes))
        for r in house.rooms:
            room_areas[r.kind].append(r.area)
        for d in house.doors:
            if d.open:
                open_walls += 1
            else:
                widths.append(d.width)
        placed = instance_rooms(house)
        cats = {c for c, _ in placed}
        cats_per_house.append(len(cats))
        present.update(c for c in cats if c in GOAL_CATEGORIES)
        for c, kind in placed:
            where[c][kind] += 1
        measures.append(house_measures(house))
        report = check_navigability(house, same_room=True)
        one_component += report.components == 1
        checks_pass += report.ok
    n = len(seeds)
    a = np.array(areas)
    return {
        "style": style,
        "seeds": [seeds.start, seeds.stop],
        "houses": n,
        "area_m2": {
            "min": a.min(),
            "p10": np.percentile(a, 10),
            "median": np.median(a),
            "p90": np.percentile(a, 90),
            "max": a.max(),
            "mean": a.mean(),
        },
        "rooms": {
            "min": min(rooms),
            "median": float(np.median(rooms)),
            "max": max(rooms),
            "mean": float(np.mean(rooms)),
            "counts": dict(sorted(Counter(rooms).items())),
        },
        "layouts": dict(layouts.most_common()),
        "rooms_per_house": {k: len(v) / n for k, v in sorted(room_areas.items())},
        "room_area_median_m2": {k: float(np.median(v)) for k, v in sorted(room_areas.items())},
        "boxes_per_house": {"median": float(np.median(boxes)), "max": max(boxes)},
        "doorways": {
            "count": len(widths),
            "width_min": min(widths),
            "width_mean": float(np.mean(widths)),
            "width_max": max(widths),
            "open_walls": open_walls,
        },
        "ensuite_bathroom_share": sum(m["ensuite_bathrooms"] for m in measures)
        / max(1.0, sum(m["bathrooms"] for m in measures)),
        "furniture_floor_share": float(np.mean([m["furniture_share"] for m in measures])),
        "navigable_floor_share": float(np.mean([m["navigable_share"] for m in measures])),
        "goal_category_present": {c: present[c] / n for c in GOAL_CATEGORIES},
        "categories_per_house": float(np.mean(cats_per_house)),
        "instances": {
            c: {
                "count": sum(where[c].values()),
                "rooms": {k: v / sum(where[c].values()) for k, v in where[c].most_common()},
            }
            for c in CATEGORIES
            if where[c]
        },
        "one_navigable_component": one_component,
        # the first house of a process also pays numba's start-up, so it is left out
        "generate_ms": {"median": float(np.median(generate_ms[1:] or generate_ms)), "first": generate_ms[0]},
        "navigability_checks_pass": checks_pass,
    }


def to_markdown(s: dict) -> str:
    """Two tables: the houses, then where each category's instances stand."""

    def top(shares: dict[str, float], k: int = 4) -> str:
        return ", ".join(f"{name} {v:.2f}" for name, v in list(shares.items())[:k])

    a, r, d = s["area_m2"], s["rooms"], s["doorways"]
    medians = sorted(s["room_area_median_m2"].items(), key=lambda kv: -kv[1])
    rows = [
        ("houses", f"{s['houses']} (seeds {s['seeds'][0]}–{s['seeds'][1] - 1}, style {s['style']})"),
        (
            "area",
            f"min {a['min']:.1f}, p10 {a['p10']:.1f}, median {a['median']:.1f}, p90 {a['p90']:.1f}, "
            f"max {a['max']:.1f} m² (mean {a['mean']:.1f})",
        ),
        (
            "rooms",
            f"min {r['min']}, median {r['median']:g}, max {r['max']}, mean {r['mean']:.1f}; counts "
            + ", ".join(f"{k}: {v}" for k, v in r["counts"].items()),
        ),
        ("layouts", ", ".join(f"{v} {k}" for k, v in s["layouts"].items())),
        ("rooms per house", ", ".join(f"{k} {v:.1f}" for k, v in s["rooms_per_house"].items())),
        ("room areas (median)", ", ".join(f"{k} {v:.1f}" for k, v in medians) + " m²"),
        ("boxes per house", f"median {s['boxes_per_house']['median']:g}, max {s['boxes_per_house']['max']}"),
        (
            "doorways",
            f"{d['count']}; width min {d['width_min']:.2f}, mean {d['width_mean']:.2f}, "
            f"max {d['width_max']:.2f} m; {d['open_walls']} open walls",
        ),
        ("en-suite bathrooms", f"{100 * s['ensuite_bathroom_share']:.0f} %"),
        (
            "furniture floor / navigable floor",
            f"{100 * s['furniture_floor_share']:.1f} % / {100 * s['navigable_floor_share']:.1f} %",
        ),
        (
            "goal categories present",
            ", ".join(f"{k} {100 * v:.1f} %" for k, v in s["goal_category_present"].items())
            + f"; {s['categories_per_house']:.1f} categories per house",
        ),
        (
            "generation time",
            f"median {s['generate_ms']['median']:.0f} ms per house, the first "
            f"{s['generate_ms']['first']:.0f} ms (numba start-up)",
        ),
        ("one navigable component", f"{s['one_navigable_component']}/{s['houses']}"),
        ("check_navigability(same_room=True)", f"{s['navigability_checks_pass']}/{s['houses']} pass"),
    ]
    lines = [
        "| | |",
        "|---|---|",
        *(f"| {k} | {v} |" for k, v in rows),
        "",
        "| category | instances | rooms |",
        "|---|---|---|",
    ]
    lines += [f"| {c} | {v['count']} | {top(v['rooms'])} |" for c, v in s["instances"].items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--style", default="default", help=f"one of {sorted(STYLES)}")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs=2,
        default=[0, 200],
        metavar=("FIRST", "STOP"),
        help="house seeds FIRST..STOP-1",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the tables")
    args = parser.parse_args(argv)
    try:
        stats = style_stats(args.style, range(*args.seeds))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(stats, default=float) if args.json else to_markdown(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
