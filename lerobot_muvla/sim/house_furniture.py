"""Furniture for procedural houses: per-room rules and placement checked on the navigation grid.

Each room kind has rules (what it holds, how likely); a share of the movable pieces is moved to a
random other room and every rule can fail, so the room-kind -> object correlation is strong but not
perfect, which is what semantic exploration priors learn from.

Every placement is checked on the 5 cm navigation grid before it is kept: nothing inside the clear
zone of a doorway, the room's free floor (for the agent's radius) still one piece that reaches all
its doorways, and every object in the room still has free floor within reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lerobot_muvla.constants import AGENT_HEIGHT, AGENT_RADIUS, CELL_SIZE
from lerobot_muvla.sim.house_checks import label_components
from lerobot_muvla.sim.house_objects import (
    ITEM_BUILDERS,
    BuildContext,
    Instance,
    Item,
    build_palettes,
    rotate_instance,
    scale_item,
)
from lerobot_muvla.sim.scene import STRUCTURE

# Placement checks are a little stricter than the tests and the navigation grid, so that rounding
# in any of them cannot turn a house that passed here into one that fails there.
_BLOCK_RADIUS_CELLS = int(math.ceil(AGENT_RADIUS / CELL_SIZE))  # 0.18 m -> 4 cells (0.2 m)
_REACH_CELLS = 18  # objects keep free floor within 0.9 m (view points use 1.0 m)
_SLIVER_SHARE = 0.0  # free floor allowed outside a room's main component
_PLACEMENT_TRIES = 30
_GAP = 0.03  # between neighbouring objects and between an object and a wall

_PRIORITY = {name: i for i, name in enumerate(ITEM_BUILDERS)}  # big anchors first, small fillers last
# Plumbing, chimneys, stairwells and dining sets stay in their rooms; small pieces may turn up anywhere.
_FIXED = "toilet bathtub shower sink kitchen_counter stairs fireplace washer dryer fridge dining_group"
FIXED_ITEMS = frozenset(_FIXED.split())
SMALL_ITEMS = frozenset({"plant", "towel", "chair", "table", "chest_of_drawers"})


# ------------------------------------------------------------------------------------------ rules


@dataclass(frozen=True)
class FurnitureRule:
    """A room of this kind gets count (drawn uniformly in the range) of this item with this probability."""

    item: str
    prob: float
    count: tuple[int, int] = (1, 1)


def _rules(*spec) -> tuple[FurnitureRule, ...]:
    return tuple(FurnitureRule(*s) for s in spec)


DEFAULT_FURNITURE: dict[str, tuple[FurnitureRule, ...]] = {
    "bedroom": _rules(
        ("bed_group", 0.97), ("chest_of_drawers", 0.75), ("wardrobe", 0.5), ("desk_group", 0.15),
        ("chair", 0.3), ("tv", 0.2), ("plant", 0.3),
    ),
    "bathroom": _rules(
        ("toilet", 0.95), ("sink", 0.92), ("bathtub", 0.5), ("shower", 0.5), ("towel", 0.85, (1, 2)),
        ("plant", 0.15),
    ),
    "kitchen": _rules(
        ("kitchen_counter", 0.97), ("fridge", 0.9), ("dining_group", 0.35), ("plant", 0.25), ("towel", 0.15),
        ("chair", 0.1),
    ),
    "living_room": _rules(
        ("sofa_group", 0.92), ("tv", 0.85), ("armchair", 0.55, (1, 2)), ("fireplace", 0.3), ("plant", 0.75, (1, 2)),
        ("bookshelf", 0.4), ("chest_of_drawers", 0.15), ("stairs", 0.15), ("table", 0.15),
    ),
    "dining_room": _rules(("dining_group", 0.95), ("chest_of_drawers", 0.35), ("plant", 0.5), ("tv", 0.08)),
    "office": _rules(
        ("desk_group", 0.95), ("bookshelf", 0.6), ("plant", 0.45), ("sofa", 0.15), ("chair", 0.3),
        ("chest_of_drawers", 0.15),
    ),
    "corridor": _rules(("plant", 0.35), ("chest_of_drawers", 0.2), ("stairs", 0.06), ("bookshelf", 0.1)),
    "laundry": _rules(("washer", 0.95), ("dryer", 0.6), ("sink", 0.5), ("towel", 0.4), ("shelf", 0.3)),
    "closet": _rules(("shelf", 0.7), ("chest_of_drawers", 0.3)),
}  # fmt: skip

# The open-plan style: denser and more often free-standing (L-sofas, kitchen islands with bar
# stools, poufs, lamps, boxes). The extra pieces are obstacles, not goals: plants and chairs are
# about as common per room as in "default", so goals are not easier to stumble on.
OPEN_PLAN_FURNITURE: dict[str, tuple[FurnitureRule, ...]] = {
    "bedroom": _rules(
        ("bed_group", 0.97), ("chest_of_drawers", 0.85), ("wardrobe", 0.7), ("desk_group", 0.2),
        ("chair", 0.3), ("tv", 0.3), ("plant", 0.3), ("floor_lamp", 0.4), ("boxes", 0.4), ("pouf", 0.2),
    ),
    "bathroom": _rules(
        ("toilet", 0.97), ("sink", 0.95), ("shower", 0.7), ("bathtub", 0.35), ("towel", 0.9, (1, 3)),
        ("plant", 0.15), ("shelf", 0.3),
    ),
    "kitchen": _rules(
        ("kitchen_counter", 0.98), ("kitchen_island", 0.75), ("fridge", 0.95), ("plant", 0.25),
        ("towel", 0.3), ("table", 0.2), ("boxes", 0.3),
    ),
    "living_room": _rules(
        ("sectional", 0.7), ("sofa_group", 0.7), ("tv", 0.9), ("armchair", 0.55, (1, 2)), ("fireplace", 0.2),
        ("plant", 0.75, (1, 2)), ("bookshelf", 0.7), ("floor_lamp", 0.8, (1, 2)), ("pouf", 0.6, (1, 2)),
        ("table", 0.6, (1, 2)), ("chest_of_drawers", 0.4), ("stairs", 0.2),
    ),
    "dining_room": _rules(
        ("dining_group", 0.97), ("chest_of_drawers", 0.6), ("plant", 0.5), ("bookshelf", 0.4),
        ("floor_lamp", 0.4), ("tv", 0.05),
    ),
    "office": _rules(
        ("desk_group", 0.95), ("bookshelf", 0.8, (1, 2)), ("plant", 0.45), ("sofa", 0.2), ("chair", 0.3),
        ("chest_of_drawers", 0.4), ("boxes", 0.5), ("floor_lamp", 0.4),
    ),
    "corridor": _rules(
        ("plant", 0.35), ("chest_of_drawers", 0.4), ("bookshelf", 0.3), ("boxes", 0.3), ("stairs", 0.1),
    ),
    "laundry": _rules(
        ("washer", 0.97), ("dryer", 0.8), ("sink", 0.6), ("towel", 0.5), ("shelf", 0.5), ("boxes", 0.5),
    ),
    "closet": _rules(("shelf", 0.8, (1, 2)), ("chest_of_drawers", 0.4), ("boxes", 0.6)),
}  # fmt: skip
# Clutter drawn on top of the rules, about clutter_per_m2 pieces per m² of a room's floor: all
# obstacles (tables, chests and shelves are categories, but none is a goal).
OPEN_PLAN_CLUTTER: dict[str, tuple[str, ...]] = {
    "living_room": ("floor_lamp", "pouf", "table", "boxes", "chest_of_drawers"),
    "kitchen": ("boxes", "table"),
    "dining_room": ("floor_lamp", "boxes", "chest_of_drawers"),
    "bedroom": ("boxes", "floor_lamp", "pouf", "table"),
    "office": ("boxes", "floor_lamp", "table", "shelf"),
    "bathroom": ("towel", "shelf"),
    "corridor": ("boxes", "chest_of_drawers"),
    "laundry": ("boxes",),
    "closet": ("boxes",),
}
OPEN_PLAN_FIXED_ITEMS = FIXED_ITEMS | {"kitchen_island"}
OPEN_PLAN_SMALL_ITEMS = SMALL_ITEMS | {"floor_lamp", "pouf", "boxes"}


# -------------------------------------------------------------------------------------- placement


@dataclass
class FurnitureBoxes:
    boxes: np.ndarray  # (N, 6)
    category: np.ndarray  # (N,)
    instance: np.ndarray  # (N,)
    color: np.ndarray  # (N, 3)
    placed: list[tuple[int, str, int]] = field(default_factory=list)  # (room index, item name, planned room)


def _cell_span(lo: float, hi: float, n: int) -> tuple[int, int]:
    """Cells a [lo, hi] interval overlaps, computed like scene.footprint_mask on float32 boxes."""
    c = np.float32(CELL_SIZE)
    return max(int(np.floor(np.float32(lo) / c)), 0), min(int(np.ceil(np.float32(hi) / c)), n)


class _NavState:
    """The house's obstacle cells dilated by the agent radius, kept up to date as furniture goes in."""

    def __init__(self, width: float, depth: float, boxes: np.ndarray):
        self.rows, self.cols = int(np.ceil(depth / CELL_SIZE)), int(np.ceil(width / CELL_SIZE))
        self.blocked = np.zeros((self.rows, self.cols), bool)
        r = _BLOCK_RADIUS_CELLS
        dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
        self.disk = dr**2 + dc**2 <= r * r
        for b in boxes:
            self.block(self.blocked, b, (0, 0))

    def block(self, target: np.ndarray, box, origin: tuple[int, int]) -> None:
        """OR a box's dilated footprint into target, a window of the grid starting at origin."""
        if box[5] <= 0.0 or box[2] >= AGENT_HEIGHT:
            return
        r0, r1 = _cell_span(box[1], box[4], self.rows)
        c0, c1 = _cell_span(box[0], box[3], self.cols)
        if r1 <= r0 or c1 <= c0:
            return
        k = _BLOCK_RADIUS_CELLS
        rows, cols = target.shape
        for dr in range(-k, k + 1):  # dilation of a rectangle is a union of shifted rectangles
            span = int(math.isqrt(k * k - dr * dr))
            a0, a1 = max(r0 + dr - origin[0], 0), min(r1 + dr - origin[0], rows)
            b0, b1 = max(c0 - span - origin[1], 0), min(c1 + span - origin[1], cols)
            if a1 > a0 and b1 > b0:
                target[a0:a1, b0:b1] = True


@dataclass
class _RoomState:
    index: int
    inner: tuple[float, float, float, float]
    origin: tuple[int, int]
    window: tuple[slice, slice]
    own: np.ndarray  # cells of this room inside the window
    anchors: list[tuple[int, int]]
    keepouts: list[tuple[float, float, float, float]]
    footprints: list[tuple[float, float, float, float]] = field(default_factory=list)
    near: list[np.ndarray] = field(default_factory=list)
    sides: dict[str, str] = field(default_factory=dict)


def furnish(rooms, doors, walls, width, depth, wall_height, style, rng) -> FurnitureBoxes:
    """Plan furniture per room from the style's rules, move a share to random rooms, place with checks."""
    nav = _NavState(width, depth, walls.boxes)
    states = [_room_state(i, r, rooms, doors, nav, style, width, depth) for i, r in enumerate(rooms)]
    plan: list[list[tuple[str, int]]] = [[] for _ in rooms]
    for i, room in enumerate(rooms):
        for rule in style.furniture.get(room.kind, ()):
            if rng.random() >= rule.prob:
                continue
            for _ in range(int(rng.integers(rule.count[0], rule.count[1] + 1))):
                target = i
                if rule.item not in style.fixed_items and rng.random() < style.misplaced_prob:
                    target = _random_other_room(rooms, i, rule.item in style.small_items, rng)
                plan[target].append((rule.item, i))
    if style.clutter_per_m2 > 0.0:  # extra pieces in proportion to floor area, kept in their room
        for i, room in enumerate(rooms):
            options = style.clutter.get(room.kind, ())
            for _ in range(int(rng.poisson(style.clutter_per_m2 * room.area)) if options else 0):
                plan[i].append((options[int(rng.integers(len(options)))], i))
    out = FurnitureBoxes(
        np.zeros((0, 6)), np.zeros(0, np.int16), np.zeros(0, np.int32), np.zeros((0, 3), np.int16)
    )
    boxes, cats, insts, colors = [], [], [], []
    next_instance = 1
    palettes = build_palettes(style.materials)
    for i, room in enumerate(rooms):
        st = states[i]
        iw, idp = st.inner[2] - st.inner[0], st.inner[3] - st.inner[1]
        ctx = BuildContext(room.kind, iw, idp, wall_height, palettes)
        for name, planned in sorted(plan[i], key=lambda p: _PRIORITY[p[0]]):
            item = ITEM_BUILDERS[name](rng, ctx)
            if style.item_scale.get(name, 1.0) != 1.0:
                item = scale_item(item, style.item_scale[name])
            placed = _place(item, st, nav, rng)
            if placed is None:
                continue
            for inst in placed:
                inst_id = 0 if inst.category == STRUCTURE else next_instance
                next_instance += inst.category != STRUCTURE
                for b, c in zip(inst.boxes, inst.colors, strict=True):
                    boxes.append(b)
                    cats.append(inst.category)
                    insts.append(inst_id)
                    colors.append(c)
            out.placed.append((i, name, planned))
    if boxes:
        out.boxes = np.array(boxes, np.float64)
        out.category = np.array(cats, np.int16)
        out.instance = np.array(insts, np.int32)
        out.color = np.array(colors, np.int16).clip(0, 255)
    return out


def _random_other_room(rooms, planned: int, small: bool, rng) -> int:
    """Any other room for small pieces; big ones skip bathrooms and closets, where they would only fail."""
    options = [
        j for j, r in enumerate(rooms) if j != planned and (small or r.kind not in ("bathroom", "closet"))
    ]
    return int(options[int(rng.integers(len(options)))]) if options else planned


def _room_state(i, room, rooms, doors, nav: _NavState, style, width, depth) -> _RoomState:
    half = style.wall_thickness / 2
    thick = [style.wall_thickness if edge else half for edge in (
        room.x0 <= 1e-6, room.y0 <= 1e-6, room.x1 >= width - 1e-6, room.y1 >= depth - 1e-6)]  # fmt: skip
    inner = (
        room.x0 + thick[0] + _GAP,
        room.y0 + thick[1] + _GAP,
        room.x1 - thick[2] - _GAP,
        room.y1 - thick[3] - _GAP,
    )
    pad = _BLOCK_RADIUS_CELLS + 2
    r0, r1 = max(int(room.y0 / CELL_SIZE) - pad, 0), min(int(np.ceil(room.y1 / CELL_SIZE)) + pad, nav.rows)
    c0, c1 = max(int(room.x0 / CELL_SIZE) - pad, 0), min(int(np.ceil(room.x1 / CELL_SIZE)) + pad, nav.cols)
    ys = (np.arange(r0, r1) + 0.5) * CELL_SIZE
    xs = (np.arange(c0, c1) + 0.5) * CELL_SIZE
    own = ((ys >= room.y0) & (ys < room.y1))[:, None] & ((xs >= room.x0) & (xs < room.x1))[None, :]
    anchors, keepouts = [], []
    for d in doors:
        if i not in (d.room_a, d.room_b):
            continue
        other = rooms[d.room_b if d.room_a == i else d.room_a]
        sign = (
            1.0
            if (d.axis == "x" and other.x1 <= room.x0 + 1e-6)
            or (d.axis == "y" and other.y1 <= room.y0 + 1e-6)
            else -1.0
        )
        mid = 0.5 * (d.lo + d.hi)
        ax, ay = (d.coord + sign * 0.35, mid) if d.axis == "x" else (mid, d.coord + sign * 0.35)
        cell = (int(np.floor(ay / CELL_SIZE)) - r0, int(np.floor(ax / CELL_SIZE)) - c0)
        if not nav.blocked[cell[0] + r0, cell[1] + c0]:
            anchors.append(cell)
        reach, side = style.door_clear_depth, 0.1
        if d.axis == "x":
            keepouts.append((d.coord - reach, d.lo - side, d.coord + reach, d.hi + side))
        else:
            keepouts.append((d.lo - side, d.coord - reach, d.hi + side, d.coord + reach))
    return _RoomState(i, inner, (r0, c0), (slice(r0, r1), slice(c0, c1)), own, anchors, keepouts)


def _overlaps(a, b, gap: float = 0.0) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _uniform(rng, lo: float, hi: float) -> float:
    """rng.uniform that tolerates hi a rounding error below lo (an item that exactly fits)."""
    return float(rng.uniform(lo, max(lo, hi)))


def _candidate_origins(item: Item, st: _RoomState, rng, prefer_side: str | None):
    """Random (side, x, y) placements for an item's mode inside the room's inner floor."""
    x0, y0, x1, y1 = st.inner
    for attempt in range(_PLACEMENT_TRIES):
        side = (
            prefer_side if prefer_side and attempt < _PLACEMENT_TRIES // 2 else "NSEW"[int(rng.integers(4))]
        )
        fw, fd = (item.width, item.depth) if side in "NS" else (item.depth, item.width)
        if fw > x1 - x0 or fd > y1 - y0:
            continue
        if item.mode == "center":
            margin = 0.55
            if fw + 2 * margin > x1 - x0 or fd + 2 * margin > y1 - y0:
                continue
            yield (
                side,
                _uniform(rng, x0 + margin, x1 - margin - fw),
                _uniform(rng, y0 + margin, y1 - margin - fd),
            )
            continue
        along_lo, along_hi = (x0, x1 - fw) if side in "NS" else (y0, y1 - fd)
        along = _uniform(rng, along_lo, along_hi)
        if item.mode == "corner":
            along = along_lo if rng.random() < 0.5 else along_hi
        if side == "N":
            yield side, along, y1 - fd
        elif side == "S":
            yield side, along, y0
        elif side == "E":
            yield side, x1 - fw, along
        else:
            yield side, x0, along


def _place(item: Item, st: _RoomState, nav: _NavState, rng) -> list[Instance] | None:
    """The item's instances in world coordinates at the first position that passes every check, or None."""
    prefer = None
    if item.name == "tv" and "sofa_group" in st.sides:
        prefer = {"N": "S", "S": "N", "E": "W", "W": "E"}[st.sides["sofa_group"]]
    for side, ox, oy in _candidate_origins(item, st, rng, prefer):
        fw, fd = (item.width, item.depth) if side in "NS" else (item.depth, item.width)
        foot = (ox, oy, ox + fw, oy + fd)
        if any(_overlaps(foot, k) for k in st.keepouts) or any(
            _overlaps(foot, f, _GAP) for f in st.footprints
        ):
            continue
        world = [rotate_instance(inst, item.width, item.depth, side, ox, oy) for inst in item.instances]
        near = _check(world, st, nav)
        if near is None:
            continue
        st.footprints.append(foot)
        st.near += near
        st.sides.setdefault(item.name, side)
        for inst in world:
            for b in inst.boxes:
                nav.block(nav.blocked, b, (0, 0))
        return world
    return None


def _check(world: list[Instance], st: _RoomState, nav: _NavState) -> list[np.ndarray] | None:
    """Near-masks of the new objects if the room stays navigable with them in it, else None."""
    blocked = nav.blocked[st.window].copy()
    for inst in world:
        for b in inst.boxes:
            nav.block(blocked, b, st.origin)
    free = st.own & ~blocked
    labels, _ = label_components(free)
    ids = {int(labels[a]) for a in st.anchors}
    if len(ids) != 1 or 0 in ids:
        return None
    main = labels == ids.pop()
    if free.sum() - main.sum() > _SLIVER_SHARE * st.own.sum():
        return None
    near = [_near_mask(inst, st) for inst in world if inst.category != STRUCTURE]
    if not all((m & main).any() for m in st.near + near):
        return None
    return near


def _near_mask(inst: Instance, st: _RoomState) -> np.ndarray:
    """Window cells within reach of any of the instance's footprint cells (cell-centre distance)."""
    rows, cols = st.own.shape
    rr = np.arange(rows)[:, None] + st.origin[0]
    cc = np.arange(cols)[None, :] + st.origin[1]
    out = np.zeros((rows, cols), bool)
    for b in inst.boxes:
        r0, r1 = _cell_span(b[1], b[4], 1 << 30)
        c0, c1 = _cell_span(b[0], b[3], 1 << 30)
        dr = np.maximum(np.maximum(r0 - rr, rr - (r1 - 1)), 0)
        dc = np.maximum(np.maximum(c0 - cc, cc - (c1 - 1)), 0)
        out |= dr**2 + dc**2 <= _REACH_CELLS**2
    return out
