"""Procedural single-floor houses for the embedded ObjectNav simulator.

A house is drawn from a style (a table of layout and furniture parameters) and a seed:
1. footprint: area and aspect ratio; the house fills [0, width] x [0, depth];
2. rooms: a guillotine split of the footprint, a corridor spine with rooms on both sides (the
   two shapes real floor plans mostly take) or, for open-plan styles, a public block across one end
   beside a private wing; room kinds matched to room sizes;
3. doorways: a random spanning tree over the room adjacency graph, hubs (corridor, living room)
   preferred and bathrooms/closets kept as leaves, plus a few extra doors between public rooms;
   an open-plan style opens most walls between public rooms into wide floor-to-ceiling openings;
4. walls: every room gets its own half-thickness walls (full thickness on the outside) so that wall
   colours vary per room, with openings and lintels at the doorways;
5. furniture by room kind (house_furniture.py), checked on the navigation grid as it is placed.

Three styles are registered: "default" (the training distribution), "open_plan" (a held-out
distribution for zero-shot evaluation, the analogue of the paper's Gibson column) and "large" (the
default style in bigger houses with more rooms, for a harder evaluation split). Every parameter
that a later style changes defaults to the first style's value, and no branch it adds draws
from the random generator when its parameter is off, so "default" houses stay bit-identical.

Room rectangles tile the footprint and meet at the wall centre lines, so a doorway's floor belongs
to one of its two rooms and interior_mask() has no gap there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from lerobot_muvla.sim.house_furniture import (
    DEFAULT_FURNITURE,
    FIXED_ITEMS,
    OPEN_PLAN_CLUTTER,
    OPEN_PLAN_FIXED_ITEMS,
    OPEN_PLAN_FURNITURE,
    OPEN_PLAN_SMALL_ITEMS,
    SMALL_ITEMS,
    FurnitureRule,
    furnish,
)
from lerobot_muvla.sim.house_objects import MATERIALS, OPEN_PLAN_MATERIALS
from lerobot_muvla.sim.scene import STRUCTURE, House, Room

GRID = 0.05  # room and door coordinates are snapped to the 5 cm navigation grid
_LAYOUT_ATTEMPTS = 100

ROOM_KINDS: tuple[str, ...] = (
    "living_room",
    "kitchen",
    "dining_room",
    "bedroom",
    "bathroom",
    "office",
    "corridor",
    "laundry",
    "closet",
)

# How much floor each kind tends to take: the biggest rooms become living rooms, the smallest closets.
_KIND_SIZE_RANK = {
    "living_room": 5.0,
    "dining_room": 3.4,
    "kitchen": 3.0,
    "bedroom": 3.2,
    "office": 2.3,
    "bathroom": 1.3,
    "laundry": 1.0,
    "closet": 0.6,
}
# Rooms that other rooms open onto; bathrooms and closets are reached, not walked through.
_KIND_HUB_WEIGHT = {
    "corridor": 4.0,
    "living_room": 3.0,
    "dining_room": 2.0,
    "kitchen": 1.5,
    "office": 0.8,
    "bedroom": 0.6,
    "laundry": 0.3,
    "bathroom": 0.05,
    "closet": 0.05,
}
_PUBLIC_KINDS = ("living_room", "kitchen", "dining_room")
_REQUIRED_KINDS = ("living_room", "kitchen", "bedroom", "bathroom")
_EXTRA_KINDS = (
    "bedroom",
    "dining_room",
    "bathroom",
    "office",
    "bedroom",
    "laundry",
    "closet",
    "bedroom",
    "office",
)

_WALL_PALETTE = (
    (232, 228, 218), (214, 214, 208), (200, 210, 222), (226, 210, 188), (208, 220, 198), (240, 236, 230),
    (190, 186, 180), (222, 200, 200), (180, 196, 206), (236, 224, 196),
)  # fmt: skip
_FLOOR_PALETTES = {
    "wood": [(150, 110, 75), (176, 136, 96), (120, 85, 58), (196, 164, 120), (100, 72, 52)],
    "tile": [(200, 200, 194), (168, 174, 180), (214, 204, 184), (140, 140, 146), (226, 222, 214)],
    "carpet": [(150, 140, 130), (120, 126, 140), (170, 160, 146), (132, 118, 118), (110, 120, 106)],
}
_FLOOR_BY_KIND = {
    "bathroom": ("tile",),
    "kitchen": ("tile", "wood"),
    "laundry": ("tile",),
    "bedroom": ("carpet", "wood"),
    "office": ("carpet", "wood"),
    "living_room": ("wood", "carpet", "tile"),
    "dining_room": ("wood", "tile"),
    "corridor": ("wood", "tile"),
    "closet": ("carpet", "wood"),
}


Palette = tuple[tuple[int, int, int], ...]


@dataclass(frozen=True)
class HouseStyle:
    """Layout, furniture and colour parameters of one house distribution (defaults: "default")."""

    name: str
    area_range: tuple[float, float] = (60.0, 240.0)  # m², drawn log-uniformly
    aspect_range: tuple[float, float] = (1.0, 1.8)
    # longest side (m) of the footprint: a longer drawn side is cut to it and the short side widened to
    # keep the area (None: no cap, no change to the draws); area_range[1] must be <= max_side²
    max_side: float | None = None
    wall_height_range: tuple[float, float] = (2.4, 2.8)
    wall_thickness: float = 0.1  # interior walls; each room owns half of it
    door_width_range: tuple[float, float] = (0.9, 1.2)
    door_min_width: float = 0.8  # hard minimum, used only where a wall segment is short
    door_corner_margin: float = 0.2  # wall left between a doorway and the nearest corner
    door_height_range: tuple[float, float] = (2.0, 2.15)
    door_clear_depth: float = 0.75  # furniture-free depth on both sides of a doorway
    spine_layout_prob: float = 0.5
    corridor_width_range: tuple[float, float] = (1.2, 1.6)
    min_room_side: float = 2.1
    room_area_range: tuple[float, float] = (13.0, 21.0)  # mean area per room; sets the room count
    min_rooms: int = 4
    max_rooms: int = 12
    extra_door_prob: float = 0.3
    # both rooms of a wall must be of these kinds for it to get an extra (loop-closing) door
    extra_door_kinds: frozenset[str] = frozenset({"corridor", "living_room", "dining_room", "kitchen"})
    misplaced_prob: float = 0.13  # chance that a movable piece goes to a random other room
    fixed_items: frozenset[str] = FIXED_ITEMS  # never moved
    small_items: frozenset[str] = SMALL_ITEMS  # may be moved even into bathrooms and closets
    furniture: Mapping[str, tuple[FurnitureRule, ...]] = field(default_factory=lambda: DEFAULT_FURNITURE)
    clutter_per_m2: float = 0.0  # extra pieces per m² of floor (Poisson), drawn from clutter[room kind]
    clutter: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    # room programme: the essentials every house has, then extras in a lightly shuffled order
    required_kinds: tuple[str, ...] = _REQUIRED_KINDS
    extra_kinds: tuple[str, ...] = _EXTRA_KINDS
    kind_size_rank: Mapping[str, float] = field(default_factory=lambda: _KIND_SIZE_RANK)
    hub_weight: Mapping[str, float] = field(default_factory=lambda: _KIND_HUB_WEIGHT)
    # open plan: a public block across one end (public_share_range of the long side, 2-3 rooms of
    # about public_room_area m² each) beside a private wing; walls between two public rooms opened
    # floor to ceiling, open_wall_margin short of each end of the shared wall
    open_layout_prob: float = 0.0
    public_share_range: tuple[float, float] = (0.3, 0.45)  # of the long side
    public_room_area: float = 16.0
    open_wall_prob: float = 0.0
    open_wall_margin: float = 0.3
    open_wall_min_width: float = 1.5  # a shorter shared wall keeps an ordinary doorway
    # looks: wall and floor colours per room, ceiling, furniture materials, furniture sizes
    wall_palette: Palette = _WALL_PALETTE
    floor_palettes: Mapping[str, Palette] = field(default_factory=lambda: _FLOOR_PALETTES)
    floor_by_kind: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: _FLOOR_BY_KIND)
    ceiling_color: tuple[int, int, int] = (236, 234, 228)
    materials: Mapping[str, Palette] = field(default_factory=lambda: MATERIALS)
    item_scale: Mapping[str, float] = field(default_factory=dict)  # footprint scale per item, 1 if absent


# The held-out style: larger open-plan homes. Navigation-wise its houses are bigger, with a merged
# living/kitchen/dining space and long sight lines, bedrooms that double as hubs for en-suite
# bathrooms and offices instead of corridors, and denser, larger, more often free-standing
# furniture; it looks different too (concrete and pale-oak floors, white and charcoal walls,
# Scandinavian woods and fabrics). Measured differences: docs/houses_and_renderer.md.
OPEN_PLAN = HouseStyle(
    name="open_plan",
    area_range=(110.0, 280.0),
    aspect_range=(1.2, 2.0),
    wall_height_range=(2.6, 3.2),
    door_width_range=(0.85, 1.0),
    spine_layout_prob=0.3,
    corridor_width_range=(1.1, 1.3),
    min_room_side=2.4,
    room_area_range=(15.0, 22.0),
    min_rooms=5,
    max_rooms=12,
    extra_door_prob=0.8,
    extra_door_kinds=frozenset({"living_room", "dining_room", "kitchen"}),
    misplaced_prob=0.1,
    fixed_items=OPEN_PLAN_FIXED_ITEMS,
    small_items=OPEN_PLAN_SMALL_ITEMS,
    furniture=OPEN_PLAN_FURNITURE,
    clutter_per_m2=0.2,
    clutter=OPEN_PLAN_CLUTTER,
    required_kinds=("living_room", "kitchen", "dining_room", "bedroom", "bathroom"),
    extra_kinds=("bedroom", "bathroom", "office", "bedroom", "bathroom", "laundry", "bedroom", "office"),
    kind_size_rank={**_KIND_SIZE_RANK, "living_room": 6.0, "kitchen": 3.6, "dining_room": 3.6},
    hub_weight={**_KIND_HUB_WEIGHT, "living_room": 4.0, "corridor": 3.0, "bedroom": 2.2, "office": 0.4},
    open_layout_prob=0.7,
    public_share_range=(0.4, 0.55),
    public_room_area=22.0,
    open_wall_prob=0.9,
    wall_palette=(
        (244, 244, 240), (236, 236, 232), (228, 230, 232), (84, 88, 92), (64, 70, 74), (150, 160, 150),
        (196, 170, 150), (220, 214, 204),
    ),
    floor_palettes={
        "concrete": ((168, 168, 164), (146, 148, 148), (188, 186, 180), (124, 126, 128)),
        "oak": ((214, 190, 150), (226, 204, 168), (198, 172, 132), (232, 218, 192)),
        "terrazzo": ((222, 218, 210), (200, 196, 190), (236, 230, 222)),
    },
    floor_by_kind={
        "bathroom": ("terrazzo",),
        "kitchen": ("concrete", "terrazzo"),
        "laundry": ("concrete",),
        "bedroom": ("oak",),
        "office": ("oak", "concrete"),
        "living_room": ("concrete", "oak"),
        "dining_room": ("concrete", "oak"),
        "corridor": ("concrete", "oak"),
        "closet": ("oak",),
    },
    ceiling_color=(246, 246, 244),
    materials=OPEN_PLAN_MATERIALS,
    item_scale={
        "bed_group": 1.08, "sofa_group": 1.15, "sofa": 1.15, "dining_group": 1.12, "armchair": 1.1,
        "plant": 1.35, "tv": 1.25, "chest_of_drawers": 1.15, "desk_group": 1.1, "bookshelf": 1.2,
        "wardrobe": 1.15,
    },
)  # fmt: skip

# A harder in-distribution style: the default style's rooms, furniture and looks in bigger
# houses with more rooms, so that where to explore matters. The footprint is capped at 22 m a side:
# the agents' 960-cell (48 m) map is centred on the start, so no house point may lie 24 m or more
# from it. A few extra room kinds follow the default programme so that 18-room houses are not half
# bedrooms. Measured: docs/houses_and_renderer.md.
DEFAULT = HouseStyle(name="default")
LARGE = replace(
    DEFAULT,
    name="large",
    area_range=(180.0, 420.0),
    max_side=22.0,
    min_rooms=9,
    max_rooms=18,
    extra_kinds=_EXTRA_KINDS
    + ("bathroom", "closet", "office", "dining_room", "bedroom", "laundry", "bathroom"),
)

STYLES: dict[str, HouseStyle] = {"default": DEFAULT, "open_plan": OPEN_PLAN, "large": LARGE}


@dataclass(frozen=True)
class Doorway:
    """An opening in the wall between two rooms.

    axis "x": the wall is the line x = coord and the opening spans y in [lo, hi];
    axis "y": the wall is the line y = coord and the opening spans x in [lo, hi].
    """

    room_a: int
    room_b: int
    axis: str
    coord: float
    lo: float
    hi: float
    open: bool = False  # an open-plan opening: floor to ceiling, no lintel

    @property
    def width(self) -> float:
        return self.hi - self.lo

    @property
    def center(self) -> tuple[float, float]:
        mid = 0.5 * (self.lo + self.hi)
        return (self.coord, mid) if self.axis == "x" else (mid, self.coord)


@dataclass
class GeneratedHouse(House):
    """A House plus what the generator knows beyond the scene contract: doorways and per-room floors.

    room_floor_color (R, 3) uint8 gives each room its own floor colour (the renderer uses it when
    present, House.floor_color otherwise); room_wall_color is informative (walls carry box_color).
    """

    doors: list[Doorway] = field(default_factory=list)
    layout: str = ""  # how the footprint was partitioned: "open_plan", "spine" or "guillotine"
    room_floor_color: np.ndarray | None = None
    room_wall_color: np.ndarray | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("room_floor_color", "room_wall_color"):
            arr = getattr(self, name)
            if arr is not None and arr.shape != (len(self.rooms), 3):
                raise ValueError(
                    f"GeneratedHouse.{name} has shape {arr.shape}, expected ({len(self.rooms)}, 3)"
                )


def generate_house(seed: int, style: str = "default") -> GeneratedHouse:
    """The house of a seed: the same seed and style always give the same arrays."""
    if style not in STYLES:
        raise ValueError(f"unknown house style {style!r}; known styles: {sorted(STYLES)}")
    params = STYLES[style]
    rng = np.random.default_rng(seed)
    wall_height = _snap(rng.uniform(*params.wall_height_range))
    for _ in range(_LAYOUT_ATTEMPTS):  # a layout whose rooms cannot all be joined by doorways is redrawn
        rooms, layout = _draw_rooms(params, rng)
        doors = _connect_rooms(rooms, params, rng)
        if doors is not None:
            break
    else:
        raise RuntimeError(
            f"style {style!r} gave no connectable layout in {_LAYOUT_ATTEMPTS} tries (seed {seed})"
        )
    width = max(r.x1 for r in rooms)
    depth = max(r.y1 for r in rooms)
    wall_palette = np.array(params.wall_palette, np.int16)
    wall_colors = _jitter(wall_palette[rng.integers(len(wall_palette), size=len(rooms))], 8, rng)
    floor_colors = np.stack([_floor_color(r.kind, params, rng) for r in rooms])
    walls = _build_walls(rooms, doors, width, depth, wall_height, wall_colors, params, rng)
    furniture = furnish(rooms, doors, walls, width, depth, wall_height, params, rng)
    boxes = np.concatenate([walls.boxes, furniture.boxes]).astype(np.float32)
    ceiling = _jitter(np.array([params.ceiling_color], np.int16), 6, rng)[0]
    return GeneratedHouse(
        seed=int(seed),
        style=style,
        width=float(width),
        depth=float(depth),
        wall_height=float(wall_height),
        rooms=rooms,
        boxes=boxes,
        box_category=np.concatenate([np.full(len(walls.boxes), STRUCTURE), furniture.category]).astype(
            np.int16
        ),
        box_instance=np.concatenate([np.zeros(len(walls.boxes)), furniture.instance]).astype(np.int32),
        box_color=np.concatenate([walls.color, furniture.color]).astype(np.uint8),
        floor_color=floor_colors[int(np.argmax([r.area for r in rooms]))].copy(),
        ceiling_color=ceiling.astype(np.uint8),
        doors=doors,
        layout=layout,
        room_floor_color=floor_colors,
        room_wall_color=wall_colors.astype(np.uint8),
    )


# ----------------------------------------------------------------------------------------- layout


def _snap(v: float) -> float:
    return round(round(v / GRID) * GRID, 4)


def _draw_rooms(params: HouseStyle, rng: np.random.Generator) -> tuple[list[Room], str]:
    """Footprint, partition and room kinds; and which partition it was."""
    area = float(np.exp(rng.uniform(np.log(params.area_range[0]), np.log(params.area_range[1]))))
    aspect = rng.uniform(*params.aspect_range)
    # sides rounded up to the grid, so the area never falls below the style's range
    long_side, short_side = (
        round(np.ceil(v / GRID - 1e-9) * GRID, 4) for v in (np.sqrt(area * aspect), np.sqrt(area / aspect))
    )
    if params.max_side is not None and long_side > params.max_side:  # no draw: default houses unchanged
        long_side = params.max_side
        short_side = min(round(np.ceil(area / long_side / GRID - 1e-9) * GRID, 4), long_side)
    n_rooms = int(
        np.clip(round(area / rng.uniform(*params.room_area_range)), params.min_rooms, params.max_rooms)
    )
    rooms, layout = None, ""
    if params.open_layout_prob > 0.0 and rng.random() < params.open_layout_prob:
        rooms, layout = _open_layout(long_side, short_side, n_rooms, params, rng), "open_plan"
    if rooms is None and rng.random() < params.spine_layout_prob:
        rooms, layout = _spine_layout(long_side, short_side, n_rooms, params, rng), "spine"
    if rooms is None:
        layout = "guillotine"
        rects = _guillotine(0.0, 0.0, long_side, short_side, n_rooms, params.min_room_side, rng)
        program = _room_program(len(rects), params, rng)
        rooms = [Room(k, *r) for k, r in zip(_match_kinds(rects, program, params, rng), rects, strict=True)]
    if rng.random() < 0.5:  # long axis along y for half the houses
        rooms = [Room(r.kind, r.y0, r.x0, r.y1, r.x1) for r in rooms]
    return rooms, layout


def _guillotine(x0, y0, x1, y1, n, min_side, rng) -> list[tuple[float, float, float, float]]:
    """Split a rectangle into up to n rooms by recursive cuts, larger pieces cut first."""
    rects = [(x0, y0, x1, y1)]
    while len(rects) < n:
        sides = [(r[2] - r[0], r[3] - r[1]) for r in rects]
        splittable = [i for i, (w, d) in enumerate(sides) if max(w, d) >= 2 * min_side]
        if not splittable:
            break
        weights = np.array([(sides[i][0] * sides[i][1]) ** 1.5 for i in splittable])
        i = splittable[int(rng.choice(len(splittable), p=weights / weights.sum()))]
        rx0, ry0, rx1, ry1 = rects.pop(i)
        w, d = rx1 - rx0, ry1 - ry0
        cut_x = w >= d if max(w, d) / min(w, d) > 1.25 or min(w, d) < 2 * min_side else rng.random() < 0.5
        lo, hi = (rx0, rx1) if cut_x else (ry0, ry1)
        pos = float(np.clip(_snap(lo + rng.uniform(0.3, 0.7) * (hi - lo)), lo + min_side, hi - min_side))
        pos = _snap(pos)
        if cut_x:
            rects += [(rx0, ry0, pos, ry1), (pos, ry0, rx1, ry1)]
        else:
            rects += [(rx0, ry0, rx1, pos), (rx0, pos, rx1, ry1)]
    return rects


def _spine_layout(long_side, short_side, n_rooms, params: HouseStyle, rng) -> list[Room] | None:
    """A public block at one end and a corridor running from it with private rooms on both sides."""
    m = params.min_room_side
    corridor = _snap(rng.uniform(*params.corridor_width_range))
    if short_side < corridor + 2 * m or long_side < 3.5 + 2 * m:
        return None
    public_len = float(np.clip(_snap(rng.uniform(0.3, 0.45) * long_side), 3.5, long_side - 2 * m))
    y_corr = _snap(rng.uniform(m, short_side - corridor - m))
    n_public = int(np.clip(round(public_len * short_side / 16.0), 1, 3))
    n_strip = max(n_rooms - 1 - n_public, len(params.required_kinds) - n_public, 2)  # room for the essentials
    strip_len = long_side - public_len
    strips = [(public_len, 0.0, long_side, y_corr), (public_len, y_corr + corridor, long_side, short_side)]
    per_strip = [n_strip // 2, n_strip - n_strip // 2]
    if rng.random() < 0.5:
        per_strip.reverse()
    private = []
    for (sx0, sy0, sx1, sy1), k in zip(strips, per_strip, strict=True):
        k = int(np.clip(k, 1, strip_len // m))
        widths = rng.uniform(0.7, 1.3, size=k)
        cuts = np.cumsum(widths / widths.sum() * strip_len)[:-1] + sx0
        edges = [sx0] + [_snap(c) for c in cuts] + [sx1]
        if min(np.diff(edges)) < m:  # redistribute evenly when a random cut made a sliver
            edges = [sx0] + [_snap(sx0 + strip_len * j / k) for j in range(1, k)] + [sx1]
        private += [(edges[j], sy0, edges[j + 1], sy1) for j in range(k)]
    public = _guillotine(0.0, 0.0, public_len, short_side, n_public, m, rng)
    rooms = [Room("corridor", public_len, y_corr, long_side, y_corr + corridor)]
    return rooms + _public_and_private_rooms(public, private, params, rng)


def _open_layout(long_side, short_side, n_rooms, params: HouseStyle, rng) -> list[Room] | None:
    """An open-plan public block across one end (living, kitchen, dining) beside a private wing.

    The public rooms share walls with each other, so the style's open walls merge them into one
    space; the wing's rooms open onto the block or onto each other (a bedroom before its bathroom).
    """
    m = params.min_room_side
    if long_side < 4.0 + 2 * m or short_side < 2 * m:
        return None
    public_len = float(
        np.clip(_snap(rng.uniform(*params.public_share_range) * long_side), 4.0, long_side - 2 * m)
    )
    n_public = int(np.clip(round(public_len * short_side / params.public_room_area), 2, 3))
    public = _guillotine(0.0, 0.0, public_len, short_side, n_public, m, rng)
    n_private = max(n_rooms - len(public), len(params.required_kinds) - len(public), 2)
    private = _guillotine(public_len, 0.0, long_side, short_side, n_private, m, rng)
    if len(public) + len(private) < len(params.required_kinds):
        return None
    return _public_and_private_rooms(public, private, params, rng)


def _public_and_private_rooms(public, private, params: HouseStyle, rng) -> list[Room]:
    """Public rectangles get living room, kitchen, dining room; private ones the rest of the programme."""
    public_kinds = _match_kinds(public, list(_PUBLIC_KINDS[: len(public)]), params, rng)
    remaining = _room_program(len(public) + len(private), params, rng)
    for kind in public_kinds:
        if kind in remaining:
            remaining.remove(kind)
        else:
            remaining.pop()
    private_kinds = _match_kinds(private, remaining[: len(private)], params, rng)
    rooms = [Room(k, *r) for k, r in zip(public_kinds, public, strict=True)]
    rooms += [Room(k, *r) for k, r in zip(private_kinds, private, strict=True)]
    return rooms


def _room_program(n: int, params: HouseStyle, rng) -> list[str]:
    """Which kinds a house of n rooms has: the essentials first, then extras in a lightly shuffled order."""
    extras = list(params.extra_kinds)
    for i in range(len(extras) - 1):
        if rng.random() < 0.3:
            extras[i], extras[i + 1] = extras[i + 1], extras[i]
    kinds = list(params.required_kinds) + extras
    while len(kinds) < n:
        kinds.append("bedroom")
    return kinds[:n]


def _match_kinds(rects, kinds: list[str], params: HouseStyle, rng) -> list[str]:
    """Give the biggest rectangles the kinds that want the most floor (with some noise)."""
    order_rects = np.argsort([-(r[2] - r[0]) * (r[3] - r[1]) for r in rects], kind="stable")
    ranks = [params.kind_size_rank[k] * rng.uniform(0.8, 1.25) for k in kinds]
    order_kinds = np.argsort(-np.array(ranks), kind="stable")
    out = [""] * len(rects)
    for ri, ki in zip(order_rects, order_kinds, strict=True):
        out[ri] = kinds[ki]
    return out


# -------------------------------------------------------------------------------------- doorways


def _shared_walls(rooms: list[Room], min_len: float):
    """(i, j, axis, coord, lo, hi) for every pair of rooms sharing a wall segment of at least min_len."""
    eps = 1e-6
    out = []
    for i, a in enumerate(rooms):
        for j in range(i + 1, len(rooms)):
            b = rooms[j]
            for axis, ca, cb, (lo, hi) in (
                ("x", a.x1, b.x0, (max(a.y0, b.y0), min(a.y1, b.y1))),
                ("x", a.x0, b.x1, (max(a.y0, b.y0), min(a.y1, b.y1))),
                ("y", a.y1, b.y0, (max(a.x0, b.x0), min(a.x1, b.x1))),
                ("y", a.y0, b.y1, (max(a.x0, b.x0), min(a.x1, b.x1))),
            ):
                if abs(ca - cb) < eps and hi - lo >= min_len:
                    out.append((i, j, axis, ca, lo, hi))
    return out


def _connect_rooms(rooms: list[Room], params: HouseStyle, rng) -> list[Doorway] | None:
    """Doorways along a hub-preferring random spanning tree plus extras; None if the rooms cannot all be joined."""
    walls = _shared_walls(rooms, params.door_min_width + 2 * params.door_corner_margin)
    start = next((i for i, r in enumerate(rooms) if r.kind == "corridor"), None)
    if start is None:
        start = next(i for i, r in enumerate(rooms) if r.kind == "living_room")
    visited, chosen = {start}, []
    while len(visited) < len(rooms):
        frontier = [w for w in walls if (w[0] in visited) != (w[1] in visited)]
        if not frontier:
            return None
        scores = []
        for w in frontier:
            inside = w[0] if w[0] in visited else w[1]
            scores.append(params.hub_weight[rooms[inside].kind] * rng.uniform(0.5, 1.5))
        pick = frontier[int(np.argmax(scores))]
        chosen.append(pick)
        visited |= {pick[0], pick[1]}
    for w in walls:
        if w in chosen:
            continue
        both_public = {rooms[w[0]].kind, rooms[w[1]].kind} <= params.extra_door_kinds
        if both_public and rng.random() < params.extra_door_prob:
            chosen.append(w)
    doors = []
    for w in chosen:
        public_pair = rooms[w[0]].kind in _PUBLIC_KINDS and rooms[w[1]].kind in _PUBLIC_KINDS
        wide = w[5] - w[4] - 2 * params.open_wall_margin >= params.open_wall_min_width - 1e-6
        if params.open_wall_prob > 0.0 and public_pair and wide and rng.random() < params.open_wall_prob:
            doors.append(_open_wall(w, params))
        else:
            doors.append(_place_door(w, params, rng))
    return doors


def _place_door(wall, params: HouseStyle, rng) -> Doorway:
    """A doorway of the style's width (narrower only where the wall is short) at a random spot on the wall."""
    i, j, axis, coord, lo, hi = wall
    room_for_door = hi - lo - 2 * params.door_corner_margin
    width = min(
        round(rng.uniform(*params.door_width_range) / GRID) * GRID,
        np.floor(room_for_door / GRID + 1e-6) * GRID,
    )
    slack = np.floor((room_for_door - width) / GRID + 1e-6) * GRID
    start = round(lo + params.door_corner_margin + np.floor(rng.uniform(0.0, slack + 1e-9) / GRID) * GRID, 4)
    return Doorway(i, j, axis, float(coord), float(start), float(round(start + width, 4)))


def _open_wall(wall, params: HouseStyle) -> Doorway:
    """The shared wall removed floor to ceiling but for open_wall_margin at each end."""
    i, j, axis, coord, lo, hi = wall
    start, end = _snap(lo + params.open_wall_margin), _snap(hi - params.open_wall_margin)
    return Doorway(i, j, axis, float(coord), float(start), float(end), open=True)


# ------------------------------------------------------------------------------------------ walls


@dataclass
class BoxSet:
    boxes: np.ndarray  # (N, 6)
    color: np.ndarray  # (N, 3)
    category: np.ndarray | None = None
    instance: np.ndarray | None = None


def _build_walls(rooms, doors, width, depth, wall_height, wall_colors, params: HouseStyle, rng) -> BoxSet:
    """Each room's four walls (half thickness inside, full on the outside), cut at doorways, lintels above."""
    half = params.wall_thickness / 2
    boxes, colors = [], []
    for ri, r in enumerate(rooms):
        door_height = _snap(rng.uniform(*params.door_height_range))
        for axis, coord, lo, hi, inward in (
            ("y", r.y0, r.x0, r.x1, +1),
            ("y", r.y1, r.x0, r.x1, -1),
            ("x", r.x0, r.y0, r.y1, +1),
            ("x", r.x1, r.y0, r.y1, -1),
        ):
            outside = coord <= 1e-6 or coord >= (depth if axis == "y" else width) - 1e-6
            thick = params.wall_thickness if outside else half
            a, b = (coord, coord + thick) if inward > 0 else (coord - thick, coord)
            openings = sorted(
                (d.lo, d.hi, d.open)
                for d in doors
                if ri in (d.room_a, d.room_b) and d.axis == axis and abs(d.coord - coord) < 1e-6
            )
            pieces, cursor = [], lo
            for o_lo, o_hi, is_open in openings:
                pieces.append((cursor, o_lo, 0.0, wall_height))
                if not is_open:
                    pieces.append((o_lo, o_hi, door_height, wall_height))  # lintel
                cursor = o_hi
            pieces.append((cursor, hi, 0.0, wall_height))
            for s0, s1, z0, z1 in pieces:
                if s1 - s0 < 1e-6:
                    continue
                box = (s0, a, z0, s1, b, z1) if axis == "y" else (a, s0, z0, b, s1, z1)
                boxes.append(box)
                colors.append(wall_colors[ri])
    return BoxSet(np.array(boxes, np.float64), np.array(colors, np.int16).clip(0, 255))


# ---------------------------------------------------------------------------------------- colours


def _jitter(colors: np.ndarray, amount: int, rng) -> np.ndarray:
    return np.clip(colors.astype(np.int16) + rng.integers(-amount, amount + 1, size=colors.shape), 0, 255)


def _floor_color(kind: str, params: HouseStyle, rng) -> np.ndarray:
    options = params.floor_by_kind.get(kind) or (next(iter(params.floor_palettes)),)
    palette = params.floor_palettes[options[int(rng.integers(len(options)))]]
    base = np.array(palette[int(rng.integers(len(palette)))], np.int16)
    return _jitter(base[None], 10, rng)[0].astype(np.uint8)
