"""Furniture shapes and colours for procedural houses.

An object is a small assembly of axis-aligned boxes (a chair is a seat, a back and four legs) built
in a local frame whose back edge goes against a wall; an item is what gets placed as one unit (a
dining table with its chairs, a bed with its nightstands). Colours come from per-category palettes
that share materials (wood, fabric, ceramic, metal...), so no colour gives a category away.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from lerobot_muvla.constants import CATEGORY_INDEX
from lerobot_muvla.sim.scene import STRUCTURE

# ----------------------------------------------------------------------------------------- colours

MATERIALS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "wood": ((120, 80, 50), (150, 105, 65), (95, 62, 40), (172, 132, 90), (200, 170, 130), (72, 48, 32)),
    "fabric": (
        (92, 92, 102),
        (62, 82, 122),
        (122, 62, 62),
        (82, 112, 82),
        (172, 162, 142),
        (52, 52, 58),
        (142, 122, 162),
    ),
    "ceramic": ((236, 236, 230), (220, 225, 232), (244, 238, 224), (202, 206, 212)),
    "metal": ((160, 160, 166), (62, 62, 68), (200, 200, 206), (32, 32, 36)),
    "foliage": ((52, 112, 46), (72, 132, 60), (40, 92, 52), (92, 142, 72), (62, 102, 40)),
    "pot": ((172, 92, 60), (202, 202, 196), (82, 82, 82), (120, 80, 50)),
    "stone": ((132, 126, 120), (152, 92, 72), (102, 96, 92), (200, 196, 188)),
    "dark": ((24, 24, 28), (40, 40, 46), (16, 18, 22)),
}
# The open-plan style's materials: pale oak, birch and walnut, mustard / teal / terracotta / oatmeal
# fabrics, matte white and black ceramics, brass and black metal, marble, concrete and terrazzo.
OPEN_PLAN_MATERIALS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "wood": ((214, 186, 148), (228, 206, 170), (196, 160, 118), (236, 224, 204), (120, 84, 58),
             (178, 142, 104)),
    "fabric": ((206, 164, 62), (44, 112, 118), (186, 98, 72), (196, 196, 192), (214, 204, 184), (44, 56, 86),
               (150, 170, 140)),
    "ceramic": ((250, 250, 248), (214, 214, 212), (236, 232, 226), (60, 60, 62)),
    "metal": ((190, 160, 92), (28, 28, 30), (176, 180, 184), (120, 124, 128)),
    "foliage": ((40, 120, 70), (70, 150, 80), (30, 90, 60), (110, 160, 90), (56, 110, 50)),
    "pot": ((190, 104, 70), (240, 240, 236), (36, 36, 38), (150, 150, 146)),
    "stone": ((230, 228, 224), (160, 160, 156), (208, 200, 190), (90, 92, 96)),
    "dark": ((20, 20, 22), (34, 36, 40), (12, 14, 18)),
}  # fmt: skip
# Per-category palettes mix shared materials, so no colour identifies a category.
CATEGORY_MATERIALS: dict[str, tuple[str, ...]] = {
    "chair": ("wood", "fabric", "metal"),
    "sofa": ("fabric", "wood"),
    "plant": ("foliage", "pot"),
    "bed": ("fabric", "ceramic", "wood"),
    "toilet": ("ceramic",),
    "tv_monitor": ("dark", "metal"),
    "bathtub": ("ceramic",),
    "shower": ("metal", "ceramic"),
    "fireplace": ("stone", "ceramic", "dark"),
    "appliances": ("ceramic", "metal"),
    "towel": ("fabric", "ceramic"),
    "sink": ("ceramic", "metal"),
    "chest_of_drawers": ("wood", "ceramic"),
    "table": ("wood", "ceramic", "metal"),
    "stairs": ("wood", "stone"),
    "structure": ("wood", "ceramic", "metal"),
}


def build_palettes(materials: Mapping[str, tuple[tuple[int, int, int], ...]]) -> dict[str, np.ndarray]:
    """The colour table builders draw from: each material's colours and each category's material mix.

    A house style brings its own materials (same names, other colours) and gets the same mixes, so
    a style changes what furniture looks like without changing which categories share colours.
    """
    missing = sorted({m for mats in CATEGORY_MATERIALS.values() for m in mats} - set(materials))
    if missing:
        raise ValueError(f"material table lacks {missing}")
    clash = sorted(set(materials) & set(CATEGORY_MATERIALS))
    if clash:
        raise ValueError(f"material names {clash} are also category names")
    out = {name: np.array(colors, np.int16) for name, colors in materials.items()}
    for name, mats in CATEGORY_MATERIALS.items():
        out[name] = np.array([c for m in mats for c in materials[m]], np.int16)
    return out


DEFAULT_PALETTES = build_palettes(MATERIALS)
CATEGORY_PALETTES: dict[str, np.ndarray] = {name: DEFAULT_PALETTES[name] for name in CATEGORY_MATERIALS}


def _color(
    rng, palettes: Mapping[str, np.ndarray], material_or_category: str, jitter: int = 14
) -> np.ndarray:
    palette = palettes[material_or_category]
    base = palette[int(rng.integers(len(palette)))]
    return np.clip(base + rng.integers(-jitter, jitter + 1, size=3), 0, 255).astype(np.int16)


def _shade(color: np.ndarray, factor: float) -> np.ndarray:
    return np.clip(np.round(color * factor), 0, 255).astype(np.int16)


# ----------------------------------------------------------------------------------------- shapes


@dataclass
class Instance:
    """One object (or one uncategorised fixture when category is STRUCTURE) as boxes in the item frame."""

    category: int
    boxes: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)
    colors: list[np.ndarray] = field(default_factory=list)

    def add(self, x0, y0, z0, x1, y1, z1, color) -> Instance:
        self.boxes.append((x0, y0, z0, x1, y1, z1))
        self.colors.append(color)
        return self


@dataclass
class Item:
    """What gets placed as one unit: local footprint [0, width] x [0, depth], back edge at y = depth."""

    name: str
    width: float
    depth: float
    mode: str  # "wall" (back against a wall), "corner" (also a side against a wall) or "center"
    instances: list[Instance]


@dataclass(frozen=True)
class BuildContext:
    """What a builder may size its object by, and the style's colour table it paints with."""

    room_kind: str
    room_width: float  # inner floor, walls excluded
    room_depth: float
    wall_height: float
    palettes: Mapping[str, np.ndarray] = field(default_factory=lambda: DEFAULT_PALETTES)

    def color(self, rng, material_or_category: str, jitter: int = 14) -> np.ndarray:
        return _color(rng, self.palettes, material_or_category, jitter)


def _u(rng, lo, hi) -> float:
    return float(rng.uniform(lo, hi))


def _cat(name: str) -> int:
    return CATEGORY_INDEX[name]


def _chair_instance(rng, ctx, ox=0.0, oy=0.0, color=None, size=None) -> tuple[Instance, float]:
    """A chair in its own frame (front at y = 0, back at y = size), offset by (ox, oy)."""
    s = _u(rng, 0.42, 0.48) if size is None else size
    seat = _u(rng, 0.42, 0.47)
    top = _u(rng, 0.82, 0.95)
    c = ctx.color(rng, "chair") if color is None else color
    inst = Instance(_cat("chair"))
    inst.add(ox, oy, seat - 0.04, ox + s, oy + s, seat, c)
    inst.add(ox, oy + s - 0.05, seat, ox + s, oy + s, top, _shade(c, 0.92))
    if rng.random() < 0.7:
        for lx, ly in ((0, 0), (s - 0.04, 0), (0, s - 0.04), (s - 0.04, s - 0.04)):
            inst.add(ox + lx, oy + ly, 0.0, ox + lx + 0.04, oy + ly + 0.04, seat - 0.04, _shade(c, 0.7))
    else:  # swivel chair: column on a low base
        inst.add(
            ox + s / 2 - 0.04,
            oy + s / 2 - 0.04,
            0.06,
            ox + s / 2 + 0.04,
            oy + s / 2 + 0.04,
            seat - 0.04,
            _shade(c, 0.6),
        )
        inst.add(ox + 0.02, oy + 0.02, 0.0, ox + s - 0.02, oy + s - 0.02, 0.06, _shade(c, 0.5))
    return inst, s


def scale_item(item: Item, factor: float) -> Item:
    """The item with its footprint scaled by factor about its frame's origin (heights unchanged).

    How a style makes its furniture bigger or smaller without new builders: the random draws are
    the same, only the sizes change.
    """
    instances = []
    for inst in item.instances:
        boxes = [
            (x0 * factor, y0 * factor, z0, x1 * factor, y1 * factor, z1)
            for x0, y0, z0, x1, y1, z1 in inst.boxes
        ]
        instances.append(Instance(inst.category, boxes, list(inst.colors)))
    return Item(item.name, item.width * factor, item.depth * factor, item.mode, instances)


def rotate_instance(inst: Instance, w: float, d: float, side: str, ox: float, oy: float) -> Instance:
    """Instance boxes from an object frame of size w x d into a parent frame, back edge towards side."""
    out = Instance(inst.category, colors=list(inst.colors))
    for b in inst.boxes:
        out.boxes.append(_transform_box(b, w, d, side, ox, oy))
    return out


def _transform_box(b, w, d, side, ox, oy):
    """Rotate a box of a w x d frame so its back (+y) faces side (N, S, E, W), then shift by (ox, oy)."""
    x0, y0, z0, x1, y1, z1 = b
    if side == "N":
        pts = ((x0, y0), (x1, y1))
    elif side == "S":
        pts = ((w - x0, d - y0), (w - x1, d - y1))
    elif side == "E":
        pts = ((y0, w - x0), (y1, w - x1))
    else:  # W
        pts = ((d - y0, x0), (d - y1, x1))
    (ax, ay), (bx, by) = pts
    return (ox + min(ax, bx), oy + min(ay, by), z0, ox + max(ax, bx), oy + max(ay, by), z1)


def build_chair(rng, ctx: BuildContext) -> Item:
    inst, s = _chair_instance(rng, ctx)
    return Item("chair", s, s, "wall" if rng.random() < 0.6 else "corner", [inst])


def build_armchair(rng, ctx: BuildContext) -> Item:
    w, d = _u(rng, 0.75, 0.9), _u(rng, 0.75, 0.9)
    c = ctx.color(rng, "chair")
    inst = Instance(_cat("chair"))
    inst.add(0, 0, 0, w, d, 0.42, c)
    inst.add(0, d - 0.18, 0.42, w, d, _u(rng, 0.82, 0.92), _shade(c, 0.9))
    inst.add(0, 0, 0.42, 0.15, d - 0.18, 0.62, _shade(c, 0.85))
    inst.add(w - 0.15, 0, 0.42, w, d - 0.18, 0.62, _shade(c, 0.85))
    return Item("armchair", w, d, "wall" if rng.random() < 0.5 else "corner", [inst])


def _sofa_instance(rng, ctx, w, d) -> Instance:
    c = ctx.color(rng, "sofa")
    inst = Instance(_cat("sofa"))
    inst.add(0, 0, 0, w, d, 0.43, c)
    inst.add(0, d - 0.2, 0.43, w, d, _u(rng, 0.8, 0.92), _shade(c, 0.9))
    inst.add(0, 0, 0.43, 0.18, d - 0.2, 0.62, _shade(c, 0.85))
    inst.add(w - 0.18, 0, 0.43, w, d - 0.2, 0.62, _shade(c, 0.85))
    return inst


def build_sofa(rng, ctx: BuildContext) -> Item:
    w, d = _u(rng, 1.5, 2.0), _u(rng, 0.82, 0.92)
    return Item("sofa", w, d, "wall", [_sofa_instance(rng, ctx, w, d)])


def build_sofa_group(rng, ctx: BuildContext) -> Item:
    """A sofa against a wall, often with a coffee table in front of it."""
    w, d = _u(rng, 1.7, 2.4), _u(rng, 0.85, 0.95)
    if rng.random() > 0.7 or ctx.room_depth < 3.6:
        return Item("sofa_group", w, d, "wall", [_sofa_instance(rng, ctx, w, d)])
    tw, td, gap = _u(rng, 0.9, min(1.2, w - 0.2)), _u(rng, 0.5, 0.65), _u(rng, 0.35, 0.45)
    sofa = rotate_instance(_sofa_instance(rng, ctx, w, d), w, d, "N", 0.0, td + gap)
    table = _table_instance(rng, ctx, tw, td, _u(rng, 0.4, 0.46), (w - tw) / 2, 0.0)
    return Item("sofa_group", w, d + gap + td, "wall", [sofa, table])


def _table_instance(rng, ctx, w, d, h, ox=0.0, oy=0.0, color=None) -> Instance:
    c = ctx.color(rng, "table") if color is None else color
    inst = Instance(_cat("table"))
    inst.add(ox, oy, h - 0.04, ox + w, oy + d, h, c)
    if rng.random() < 0.75:
        leg, inset = 0.06, 0.04
        for lx, ly in (
            (inset, inset),
            (w - inset - leg, inset),
            (inset, d - inset - leg),
            (w - inset - leg, d - inset - leg),
        ):
            inst.add(ox + lx, oy + ly, 0.0, ox + lx + leg, oy + ly + leg, h - 0.04, _shade(c, 0.8))
    else:  # pedestal
        inst.add(
            ox + w / 2 - 0.07,
            oy + d / 2 - 0.07,
            0.04,
            ox + w / 2 + 0.07,
            oy + d / 2 + 0.07,
            h - 0.04,
            _shade(c, 0.8),
        )
        inst.add(
            ox + w / 2 - 0.25,
            oy + d / 2 - 0.22,
            0.0,
            ox + w / 2 + 0.25,
            oy + d / 2 + 0.22,
            0.04,
            _shade(c, 0.7),
        )
    return inst


def build_table(rng, ctx: BuildContext) -> Item:
    w, d = _u(rng, 0.5, 1.0), _u(rng, 0.45, 0.7)
    return Item("table", w, d, "wall", [_table_instance(rng, ctx, w, d, _u(rng, 0.45, 0.76))])


def build_dining_group(rng, ctx: BuildContext) -> Item:
    """A table with chairs tucked in along its sides (and sometimes its ends), placed free-standing."""
    length, width = _u(rng, 1.2, 2.0), _u(rng, 0.8, 1.0)
    height = _u(rng, 0.73, 0.77)
    chair_color, s = ctx.color(rng, "chair"), _u(rng, 0.42, 0.48)
    tuck = 0.12
    m = s - tuck
    group_w, group_d = length + 2 * m, width + 2 * m
    instances = [_table_instance(rng, ctx, length, width, height, m, m)]
    per_side = 2 if length < 1.6 else 3
    for i in range(per_side):
        cx = m + (i + 0.5) * length / per_side - s / 2
        for side, oy in (("S", 0.0), ("N", m + width - tuck)):
            chair, _ = _chair_instance(rng, ctx, color=chair_color, size=s)
            instances.append(rotate_instance(chair, s, s, side, cx, oy))
    for side, ox in (("W", 0.0), ("E", m + length - tuck)):
        if rng.random() < 0.4:
            chair, _ = _chair_instance(rng, ctx, color=chair_color, size=s)
            instances.append(rotate_instance(chair, s, s, side, ox, m + width / 2 - s / 2))
    return Item("dining_group", group_w, group_d, "center", instances)


def build_desk_group(rng, ctx: BuildContext) -> Item:
    """A desk against the wall, a chair pulled up to it and often a monitor on it."""
    w, d, h = _u(rng, 1.1, 1.6), _u(rng, 0.6, 0.75), _u(rng, 0.72, 0.76)
    chair, s = _chair_instance(rng, ctx)
    tuck = 0.15
    y_desk = s - tuck
    c = ctx.color(rng, "table")
    desk = Instance(_cat("table"))
    desk.add(0, y_desk, h - 0.04, w, y_desk + d, h, c)
    desk.add(0, y_desk, 0, 0.04, y_desk + d, h - 0.04, _shade(c, 0.85))
    desk.add(w - 0.04, y_desk, 0, w, y_desk + d, h - 0.04, _shade(c, 0.85))
    instances = [desk, rotate_instance(chair, s, s, "S", w / 2 - s / 2, 0.0)]
    if rng.random() < 0.6:
        sw = _u(rng, 0.5, 0.62)
        mc = ctx.color(rng, "tv_monitor")
        monitor = Instance(_cat("tv_monitor"))
        y_back = y_desk + d - 0.12
        monitor.add(w / 2 - 0.06, y_back - 0.06, h, w / 2 + 0.06, y_back + 0.02, h + 0.1, _shade(mc, 0.8))
        monitor.add(w / 2 - sw / 2, y_back, h + 0.08, w / 2 + sw / 2, y_back + 0.04, h + 0.08 + sw * 0.6, mc)
        instances.append(monitor)
    return Item("desk_group", w, y_desk + d, "wall", instances)


def build_bed_group(rng, ctx: BuildContext) -> Item:
    """A bed, head against the wall, with nightstands beside it."""
    double = rng.random() < 0.7 and ctx.room_width > 2.6 and ctx.room_depth > 2.6
    w, length = (_u(rng, 1.4, 1.8) if double else _u(rng, 0.9, 1.0)), _u(rng, 1.95, 2.1)
    frame, sheet = ctx.color(rng, "wood"), ctx.color(rng, "bed")
    bed = Instance(_cat("bed"))
    stands = [s for s in ("L", "R") if rng.random() < 0.6]
    ns = 0.45
    ox = ns if "L" in stands else 0.0
    bed.add(ox, 0, 0, ox + w, length, 0.3, frame)
    top = _u(rng, 0.5, 0.58)
    bed.add(ox + 0.02, 0.02, 0.3, ox + w - 0.02, length - 0.07, top, sheet)
    bed.add(ox + 0.12, length - 0.5, top, ox + w - 0.12, length - 0.12, top + 0.1, _shade(sheet, 1.08))
    bed.add(ox, length - 0.06, 0, ox + w, length, _u(rng, 0.85, 1.1), _shade(frame, 0.9))
    instances = [bed]
    stand_color = ctx.color(rng, "structure")
    for side in stands:
        sx = 0.0 if side == "L" else ox + w
        instances.append(
            Instance(STRUCTURE).add(sx + 0.02, length - 0.42, 0, sx + ns - 0.02, length, 0.55, stand_color)
        )
    return Item("bed_group", ox + w + (ns if "R" in stands else 0.0), length, "wall", instances)


def build_chest_of_drawers(rng, ctx: BuildContext) -> Item:
    w, d, h = _u(rng, 0.8, 1.3), _u(rng, 0.42, 0.55), _u(rng, 0.75, 1.1)
    c = ctx.color(rng, "chest_of_drawers")
    inst = Instance(_cat("chest_of_drawers"))
    inst.add(0.03, 0.03, 0, w - 0.03, d, 0.08, _shade(c, 0.6))
    inst.add(0, 0, 0.08, w, d, h - 0.03, c)
    inst.add(0, 0, h - 0.03, w, d, h, _shade(c, 0.85))
    return Item("chest_of_drawers", w, d, "wall", [inst])


def _fixture(name: str, w: float, d: float, h: float, rng, ctx, mode: str = "wall") -> Item:
    """A plain uncategorised block (wardrobe, bookshelf, shelf): an obstacle with no semantic label."""
    return Item(name, w, d, mode, [Instance(STRUCTURE).add(0, 0, 0, w, d, h, ctx.color(rng, "structure"))])


def build_wardrobe(rng, ctx: BuildContext) -> Item:
    return _fixture("wardrobe", _u(rng, 1.0, 1.8), 0.6, _u(rng, 1.9, 2.2), rng, ctx)


def build_bookshelf(rng, ctx: BuildContext) -> Item:
    return _fixture("bookshelf", _u(rng, 0.8, 1.4), 0.32, _u(rng, 1.6, 2.0), rng, ctx)


def build_shelf(rng, ctx: BuildContext) -> Item:
    return _fixture("shelf", _u(rng, 0.8, 1.5), 0.4, _u(rng, 1.5, 2.0), rng, ctx)


def build_tv(rng, ctx: BuildContext) -> Item:
    """A TV on a low stand, or flat on the wall above head height of the agent's body."""
    c = ctx.color(rng, "tv_monitor")
    tv = Instance(_cat("tv_monitor"))
    tw = _u(rng, 0.9, 1.4)
    th = tw * 0.58
    if rng.random() < 0.6:
        sw, sd, sh = max(_u(rng, 1.2, 1.8), tw + 0.1), 0.42, _u(rng, 0.45, 0.55)
        stand = Instance(STRUCTURE).add(0, 0, 0, sw, sd, sh, ctx.color(rng, "structure"))
        x0 = (sw - tw) / 2
        tv.add(sw / 2 - 0.15, sd - 0.25, sh, sw / 2 + 0.15, sd - 0.1, sh + 0.05, _shade(c, 0.8))
        tv.add(x0, sd - 0.16, sh + 0.05, x0 + tw, sd - 0.1, sh + 0.05 + th, c)
        return Item("tv", sw, sd, "wall", [stand, tv])
    z0 = _u(rng, 1.0, 1.2)
    tv.add(0, 0, z0, tw, 0.06, z0 + th, c)
    return Item("tv", tw, 0.06, "wall", [tv])


def build_fireplace(rng, ctx: BuildContext) -> Item:
    w, d, h = _u(rng, 1.2, 1.6), _u(rng, 0.35, 0.5), _u(rng, 1.0, 1.2)
    c = ctx.color(rng, "fireplace")
    inst = Instance(_cat("fireplace"))
    inst.add(0, 0.04, 0, w, d, h - 0.08, c)
    inst.add(0, 0, h - 0.08, w, d, h, _shade(c, 0.85))
    inst.add(w / 2 - 0.35, 0.0, 0.1, w / 2 + 0.35, 0.04, 0.62, ctx.color(rng, "dark"))
    return Item("fireplace", w, d, "wall", [inst])


def build_toilet(rng, ctx: BuildContext) -> Item:
    w, d = _u(rng, 0.38, 0.42), _u(rng, 0.65, 0.72)
    c = ctx.color(rng, "toilet")
    inst = Instance(_cat("toilet"))
    inst.add(0.03, 0, 0, w - 0.03, d - 0.2, 0.4, c)
    inst.add(0.02, 0, 0.4, w - 0.02, d - 0.2, 0.43, _shade(c, 0.95))
    inst.add(0, d - 0.2, 0, w, d, _u(rng, 0.75, 0.82), _shade(c, 0.97))
    return Item("toilet", w, d, "wall", [inst])


def build_sink(rng, ctx: BuildContext) -> Item:
    """A vanity with a basin, or a pedestal basin; both are one sink object."""
    w, d = _u(rng, 0.5, 0.8), _u(rng, 0.45, 0.5)
    c = ctx.color(rng, "sink")
    inst = Instance(_cat("sink"))
    if rng.random() < 0.6:
        top = 0.82
        inst.add(0, 0, 0, w, d, top, ctx.color(rng, "chest_of_drawers"))
        inst.add(0.08, 0.06, top, w - 0.08, d - 0.1, top + 0.08, c)
    else:
        top = 0.72
        inst.add(w / 2 - 0.09, d - 0.25, 0, w / 2 + 0.09, d - 0.07, top, c)
        inst.add(0, 0, top, w, d, top + 0.16, c)
        top += 0.08
    inst.add(w / 2 - 0.02, d - 0.08, top + 0.08, w / 2 + 0.02, d - 0.03, top + 0.25, ctx.color(rng, "metal"))
    return Item("sink", w, d, "wall", [inst])


def build_bathtub(rng, ctx: BuildContext) -> Item:
    w, d, h = _u(rng, 1.5, 1.8), _u(rng, 0.7, 0.8), _u(rng, 0.5, 0.6)
    c = ctx.color(rng, "bathtub")
    rim = 0.07
    inst = Instance(_cat("bathtub"))
    inst.add(0, 0, 0, w, d, 0.12, _shade(c, 0.9))
    inst.add(0, 0, 0.12, w, rim, h, c)
    inst.add(0, d - rim, 0.12, w, d, h, c)
    inst.add(0, rim, 0.12, rim, d - rim, h, c)
    inst.add(w - rim, rim, 0.12, w, d - rim, h, c)
    return Item("bathtub", w, d, "corner", [inst])


def build_shower(rng, ctx: BuildContext) -> Item:
    s = _u(rng, 0.8, 1.0)
    c = ctx.color(rng, "shower")
    inst = Instance(_cat("shower"))
    inst.add(0, 0, 0, s, s, 0.08, ctx.color(rng, "ceramic"))
    inst.add(0, 0, 0.08, 0.02, s, 2.0, c)
    inst.add(s / 2 - 0.02, s - 0.04, 0.08, s / 2 + 0.02, s, 2.0, ctx.color(rng, "metal"))
    inst.add(s / 2 - 0.1, s - 0.26, 1.95, s / 2 + 0.1, s - 0.04, 2.0, ctx.color(rng, "metal"))
    return Item("shower", s, s, "corner", [inst])


def build_towel(rng, ctx: BuildContext) -> Item:
    w, h, z0 = _u(rng, 0.35, 0.6), _u(rng, 0.45, 0.8), _u(rng, 0.7, 1.0)
    inst = Instance(_cat("towel")).add(0, 0, z0, w, 0.03, z0 + h, ctx.color(rng, "towel"))
    return Item("towel", w, 0.03, "wall", [inst])


def build_plant(rng, ctx: BuildContext) -> Item:
    pot, pot_h = _u(rng, 0.25, 0.42), _u(rng, 0.22, 0.45)
    leaves = min(pot * _u(rng, 1.2, 2.0), 0.8)
    c_pot, c_leaf = ctx.color(rng, "pot"), ctx.color(rng, "foliage")
    inst = Instance(_cat("plant"))
    p0 = (leaves - pot) / 2
    inst.add(p0, p0, 0, p0 + pot, p0 + pot, pot_h, c_pot)
    top = pot_h + _u(rng, 0.4, 1.2)
    mid = pot_h + 0.6 * (top - pot_h)
    inst.add(0, 0, pot_h, leaves, leaves, mid, c_leaf)
    inner = leaves * 0.25
    inst.add(inner, inner, mid, leaves - inner, leaves - inner, top, _shade(c_leaf, 1.1))
    return Item("plant", leaves, leaves, "corner" if rng.random() < 0.6 else "wall", [inst])


def _appliance(rng, ctx, name, w, d, h) -> Item:
    c = ctx.color(rng, "appliances")
    inst = Instance(_cat("appliances"))
    inst.add(0, 0.02, 0, w, d, h, c)
    inst.add(w * 0.25, 0, h * 0.35, w * 0.75, 0.02, h * 0.7, _shade(c, 0.55))
    return Item(name, w, d, "wall", [inst])


def build_fridge(rng, ctx: BuildContext) -> Item:
    return _appliance(rng, ctx, "fridge", _u(rng, 0.6, 0.85), _u(rng, 0.65, 0.75), _u(rng, 1.7, 1.95))


def build_washer(rng, ctx: BuildContext) -> Item:
    return _appliance(rng, ctx, "washer", 0.6, 0.6, _u(rng, 0.84, 0.88))


def build_dryer(rng, ctx: BuildContext) -> Item:
    return _appliance(rng, ctx, "dryer", 0.6, 0.6, _u(rng, 0.84, 0.88))


def build_kitchen_counter(rng, ctx: BuildContext) -> Item:
    """A counter run (uncategorised) with a stove and a sink in it and wall cabinets above."""
    longest = max(ctx.room_width, ctx.room_depth)
    length = min(_u(rng, 1.8, 3.6), longest - 1.9)
    length = max(length, 1.3)
    d, h = 0.6, 0.9
    c_counter, c_top = ctx.color(rng, "structure"), ctx.color(rng, "stone")
    instances = []
    stove_at = _u(rng, 0.0, length - 0.6) if rng.random() < 0.85 else None
    segments = [(0.0, length)] if stove_at is None else [(0.0, stove_at), (stove_at + 0.6, length)]
    for s0, s1 in segments:
        if s1 - s0 > 0.05:
            counter = Instance(STRUCTURE)
            counter.add(s0, 0, 0, s1, d, h - 0.04, c_counter)
            counter.add(s0, 0, h - 0.04, s1, d, h, c_top)
            instances.append(counter)
    if stove_at is not None:
        c = ctx.color(rng, "appliances")
        stove = Instance(_cat("appliances"))
        stove.add(stove_at, 0, 0, stove_at + 0.6, d, h, c)
        stove.add(stove_at + 0.05, 0.05, h, stove_at + 0.55, d - 0.05, h + 0.02, ctx.color(rng, "dark"))
        instances.append(stove)
    wide = [seg for seg in segments if seg[1] - seg[0] >= 0.7]
    if wide and rng.random() < 0.9:
        s0, s1 = wide[int(rng.integers(len(wide)))]
        x = _u(rng, s0 + 0.05, s1 - 0.6)
        sink = Instance(_cat("sink"))
        sink.add(x, 0.1, h, x + 0.55, d - 0.1, h + 0.05, ctx.color(rng, "sink"))
        sink.add(x + 0.25, d - 0.08, h + 0.05, x + 0.3, d - 0.03, h + 0.3, ctx.color(rng, "metal"))
        instances.append(sink)
    if rng.random() < 0.7:
        instances.append(
            Instance(STRUCTURE).add(0, d - 0.35, 1.45, length, d, min(2.1, ctx.wall_height - 0.05), c_counter)
        )
    return Item("kitchen_counter", length, d, "wall", instances)


def build_kitchen_island(rng, ctx: BuildContext) -> Item:
    """A free-standing counter block (uncategorised), often with a sink, and bar stools (chairs) in front."""
    length, d, h = _u(rng, 1.6, 2.6), _u(rng, 0.85, 1.0), 0.9
    stool, tuck = _u(rng, 0.36, 0.42), 0.1
    y_island = stool - tuck
    c_block, c_top = ctx.color(rng, "structure"), ctx.color(rng, "stone")
    block = Instance(STRUCTURE)
    block.add(0, y_island, 0, length, y_island + d, h - 0.04, c_block)
    block.add(0, y_island - 0.05, h - 0.04, length, y_island + d, h, c_top)  # the top overhangs the stools
    instances = [block]
    if rng.random() < 0.4:
        x = _u(rng, 0.2, length - 0.75)
        sink = Instance(_cat("sink"))
        sink.add(x, y_island + d - 0.6, h, x + 0.55, y_island + d - 0.15, h + 0.05, ctx.color(rng, "sink"))
        sink.add(
            x + 0.25,
            y_island + d - 0.12,
            h + 0.05,
            x + 0.3,
            y_island + d - 0.07,
            h + 0.3,
            ctx.color(rng, "metal"),
        )
        instances.append(sink)
    n_stools = int(np.clip(round(length / 0.65), 2, 4))
    c_stool = ctx.color(rng, "chair")
    seat = _u(rng, 0.62, 0.72)
    for i in range(n_stools):
        ox = (i + 0.5) * length / n_stools - stool / 2
        chair = Instance(_cat("chair"))
        chair.add(ox, 0, seat - 0.05, ox + stool, stool, seat, c_stool)
        for lx, ly in ((0, 0), (stool - 0.03, 0), (0, stool - 0.03), (stool - 0.03, stool - 0.03)):
            chair.add(ox + lx, ly, 0.0, ox + lx + 0.03, ly + 0.03, seat - 0.05, _shade(c_stool, 0.7))
        instances.append(chair)
    return Item("kitchen_island", length, y_island + d, "center", instances)


def build_sectional(rng, ctx: BuildContext) -> Item:
    """An L-shaped sofa, free-standing (back to the room) or in a corner, as open-plan rooms have them."""
    w, d = _u(rng, 2.2, 3.0), _u(rng, 0.9, 1.0)
    chaise_w, chaise_l = _u(rng, 0.85, 1.0), _u(rng, 1.5, 1.9)
    c = ctx.color(rng, "sofa")
    inst = Instance(_cat("sofa"))
    y_seat = chaise_l - d  # the main seat at the back, the chaise reaching forward on the left
    inst.add(0, y_seat, 0, w, chaise_l, 0.42, c)
    inst.add(0, 0, 0, chaise_w, y_seat, 0.42, c)
    inst.add(0, chaise_l - 0.2, 0.42, w, chaise_l, _u(rng, 0.78, 0.9), _shade(c, 0.9))
    inst.add(w - 0.18, y_seat, 0.42, w, chaise_l - 0.2, 0.6, _shade(c, 0.85))
    return Item("sectional", w, chaise_l, "center" if rng.random() < 0.5 else "corner", [inst])


def build_floor_lamp(rng, ctx: BuildContext) -> Item:
    """A round base, a thin pole and a shade above head height: a small uncategorised obstacle."""
    base, top = _u(rng, 0.28, 0.36), _u(rng, 1.45, 1.75)
    c = ctx.color(rng, "metal")
    m = base / 2
    lamp = Instance(STRUCTURE)
    lamp.add(0, 0, 0, base, base, 0.03, c)
    lamp.add(m - 0.015, m - 0.015, 0.03, m + 0.015, m + 0.015, top, c)
    lamp.add(0, 0, top, base, base, top + 0.25, ctx.color(rng, "fabric"))
    return Item("floor_lamp", base, base, "corner" if rng.random() < 0.7 else "wall", [lamp])


def build_pouf(rng, ctx: BuildContext) -> Item:
    """A low footstool left in the middle of the floor (uncategorised clutter)."""
    s, h = _u(rng, 0.45, 0.6), _u(rng, 0.35, 0.45)
    return Item("pouf", s, s, "center", [Instance(STRUCTURE).add(0, 0, 0, s, s, h, ctx.color(rng, "fabric"))])


def build_boxes(rng, ctx: BuildContext) -> Item:
    """One to three storage boxes stacked against a wall (uncategorised clutter)."""
    w, d = _u(rng, 0.4, 0.7), _u(rng, 0.3, 0.5)
    c = ctx.color(rng, "structure")
    inst, z = Instance(STRUCTURE), 0.0
    for i in range(int(rng.integers(1, 4))):
        h = _u(rng, 0.25, 0.45)
        inst.add(0.02 * i, 0.02 * i, z, w - 0.02 * i, d - 0.02 * i, z + h, _shade(c, 1.0 - 0.06 * i))
        z += h
    return Item("boxes", w, d, "wall" if rng.random() < 0.5 else "corner", [inst])


def build_stairs(rng, ctx: BuildContext) -> Item:
    """A straight flight along a wall up to the ceiling (there is no upper floor to reach)."""
    width = _u(rng, 0.9, 1.1)
    steps = int(round(ctx.wall_height / 0.18))
    rise, run = ctx.wall_height / steps, 0.27
    c = ctx.color(rng, "stairs")
    inst = Instance(_cat("stairs"))
    for i in range(steps):
        inst.add(i * run, 0, 0, (i + 1) * run, width, (i + 1) * rise, _shade(c, 0.9 + 0.1 * (i % 2)))
    return Item("stairs", steps * run, width, "wall", [inst])


ITEM_BUILDERS: dict[str, Callable[[np.random.Generator, BuildContext], Item]] = {
    "bed_group": build_bed_group,
    "sofa_group": build_sofa_group,
    "sectional": build_sectional,
    "dining_group": build_dining_group,
    "kitchen_counter": build_kitchen_counter,
    "kitchen_island": build_kitchen_island,
    "desk_group": build_desk_group,
    "stairs": build_stairs,
    "bathtub": build_bathtub,
    "shower": build_shower,
    "wardrobe": build_wardrobe,
    "fridge": build_fridge,
    "toilet": build_toilet,
    "sink": build_sink,
    "sofa": build_sofa,
    "fireplace": build_fireplace,
    "tv": build_tv,
    "chest_of_drawers": build_chest_of_drawers,
    "bookshelf": build_bookshelf,
    "shelf": build_shelf,
    "washer": build_washer,
    "dryer": build_dryer,
    "armchair": build_armchair,
    "table": build_table,
    "chair": build_chair,
    "plant": build_plant,
    "towel": build_towel,
    "floor_lamp": build_floor_lamp,
    "boxes": build_boxes,
    "pouf": build_pouf,
}
# Placement order is this table's order (big anchors first); the open-plan style's items were
# slotted in without changing the order of the others, so default houses are placed as before.
