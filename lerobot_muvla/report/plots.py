"""Bar and line charts drawn with Pillow (the project has no plotting library): axes with ticks and
grid lines, axis labels, a legend, and value labels, at a size that reads well in a Markdown page."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]  # fmt: skip
GRID = (225, 225, 225)
AXIS = (60, 60, 60)
TEXT = (20, 20, 20)
MISSING = (150, 150, 150)


def font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType
        return ImageFont.load_default()


def text_size(draw: ImageDraw.ImageDraw, text: str, f) -> tuple[int, int]:
    box = draw.textbbox((0, 0), text, font=f)
    return box[2] - box[0], box[3] - box[1]


class Axes:
    """A white canvas with a plot area, a title, y ticks from 0 to y_max and axis labels."""

    def __init__(self, title: str, y_label: str, x_label: str = "", y_max: float = 1.0,
                 size: tuple[int, int] = (960, 520), bottom: int = 90):  # fmt: skip
        if y_max <= 0:
            raise ValueError(f"y_max must be positive, got {y_max}")
        self.image = Image.new("RGB", size, (255, 255, 255))
        self.draw = ImageDraw.Draw(self.image)
        self.f_title, self.f_label, self.f_tick = font(20), font(15), font(13)
        self.left, self.right, self.top, self.bottom = 80, size[0] - 30, 70, size[1] - bottom
        self.y_max = y_max
        w, _ = text_size(self.draw, title, self.f_title)
        self.draw.text(((size[0] - w) // 2, 14), title, fill=TEXT, font=self.f_title)
        for i in range(6):
            v = y_max * i / 5
            y = self.y(v)
            self.draw.line([(self.left, y), (self.right, y)], fill=GRID, width=1)
            label = f"{v:.1f}" if y_max <= 5 else f"{v:.0f}"
            tw, th = text_size(self.draw, label, self.f_tick)
            self.draw.text((self.left - tw - 8, y - th // 2 - 2), label, fill=TEXT, font=self.f_tick)
        self.draw.line([(self.left, self.top), (self.left, self.bottom)], fill=AXIS, width=2)
        self.draw.line([(self.left, self.bottom), (self.right, self.bottom)], fill=AXIS, width=2)
        self._y_label(y_label)
        if x_label:
            tw, _ = text_size(self.draw, x_label, self.f_label)
            self.draw.text(
                ((self.left + self.right - tw) // 2, size[1] - 28), x_label, fill=TEXT, font=self.f_label
            )

    def y(self, value: float) -> float:
        v = min(max(value, 0.0), self.y_max)
        return self.bottom - (self.bottom - self.top) * v / self.y_max

    def _y_label(self, text: str) -> None:
        w, h = text_size(self.draw, text, self.f_label)
        tile = Image.new("RGB", (w + 4, h + 8), (255, 255, 255))
        ImageDraw.Draw(tile).text((2, 0), text, fill=TEXT, font=self.f_label)
        tile = tile.rotate(90, expand=True)
        self.image.paste(tile, (10, (self.top + self.bottom - tile.height) // 2))

    def x_labels(self, centers: Sequence[float], labels: Sequence[str], notes: Sequence[str] | None = None):
        for i, (x, label) in enumerate(zip(centers, labels, strict=True)):
            lines = [label] + ([notes[i]] if notes else [])
            y = self.bottom + 8
            for j, line in enumerate(lines):
                f = self.f_tick if j else self.f_label
                tw, th = text_size(self.draw, line, f)
                self.draw.text((x - tw / 2, y), line, fill=TEXT if not j else MISSING, font=f)
                y += th + 8

    def legend(self, names: Sequence[str], marker: str = "box") -> None:
        """One row of swatches under the title, right-aligned."""
        items = []
        for name in names:
            tw, _ = text_size(self.draw, name, self.f_label)
            items.append((name, tw))
        total = sum(tw + 34 for _, tw in items)
        x = max(self.left, self.right - total)
        y = 44
        for i, (name, tw) in enumerate(items):
            color = PALETTE[i % len(PALETTE)]
            if marker == "box":
                self.draw.rectangle([x, y + 2, x + 16, y + 16], fill=color)
            else:
                self.draw.line([(x, y + 9), (x + 18, y + 9)], fill=color, width=3)
                self.draw.ellipse([x + 5, y + 5, x + 13, y + 13], fill=color)
            self.draw.text((x + 22, y), name, fill=TEXT, font=self.f_label)
            x += tw + 34


def bar_chart(categories: Sequence[str], series: dict[str, Sequence[float | None]], title: str,
              y_label: str, y_max: float = 1.0, x_label: str = "") -> Image.Image:  # fmt: skip
    """Grouped bars: one group per category, one bar per series; None is drawn as "not run"."""
    for name, values in series.items():
        if len(values) != len(categories):
            raise ValueError(f"series {name!r} has {len(values)} values for {len(categories)} categories")
    ax = Axes(title, y_label, x_label, y_max)
    group = (ax.right - ax.left) / max(len(categories), 1)
    bar = group * 0.75 / max(len(series), 1)
    centers = []
    for i in range(len(categories)):
        x0 = ax.left + group * i + group * 0.125
        centers.append(ax.left + group * (i + 0.5))
        for j, values in enumerate(series.values()):
            v = values[i]
            bx = x0 + bar * j
            if v is None:
                tw, _ = text_size(ax.draw, "not run", ax.f_tick)
                ax.draw.text((bx + bar / 2 - tw / 2, ax.bottom - 20), "not run", fill=MISSING, font=ax.f_tick)
                continue
            top = min(ax.y(v), ax.bottom - 2)  # a zero still shows as a thin bar
            ax.draw.rectangle(
                [bx + 1, top, bx + max(bar - 2, 2), ax.bottom - 1], fill=PALETTE[j % len(PALETTE)]
            )
            label = f"{v:.2f}"
            tw, th = text_size(ax.draw, label, ax.f_tick)
            ax.draw.text((bx + bar / 2 - tw / 2, top - th - 6), label, fill=TEXT, font=ax.f_tick)
    ax.x_labels(centers, categories)
    ax.legend(list(series))
    return ax.image


def line_chart(x_labels: Sequence[str], series: dict[str, Sequence[float | None]], title: str,
               y_label: str, x_label: str = "", y_max: float = 1.0,
               notes: Sequence[str] | None = None) -> Image.Image:  # fmt: skip
    """One line with markers per series over categorical x positions; None leaves a gap."""
    for name, values in series.items():
        if len(values) != len(x_labels):
            raise ValueError(f"series {name!r} has {len(values)} values for {len(x_labels)} x positions")
    ax = Axes(title, y_label, x_label, y_max, bottom=100)
    step = (ax.right - ax.left) / max(len(x_labels), 1)
    xs = [ax.left + step * (i + 0.5) for i in range(len(x_labels))]
    for j, values in enumerate(series.values()):
        color = PALETTE[j % len(PALETTE)]
        points = [(x, ax.y(v)) if v is not None else None for x, v in zip(xs, values, strict=True)]
        for p, q in zip(points, points[1:], strict=False):
            if p is not None and q is not None:
                ax.draw.line([p, q], fill=color, width=3)
        for p in points:
            if p is not None:
                ax.draw.ellipse([p[0] - 5, p[1] - 5, p[0] + 5, p[1] + 5], fill=color, outline=(255, 255, 255))
    ax.x_labels(xs, x_labels, notes)
    ax.legend(list(series), marker="line")
    return ax.image


def tile(images: Sequence[Image.Image], titles: Sequence[str], columns: int, header: str = "",
         gap: int = 10, title_size: int = 15) -> Image.Image:  # fmt: skip
    """Images in a grid (row-major), each titled above, under an optional header line."""
    if not images:
        raise ValueError("nothing to tile")
    f, fh = font(title_size), font(title_size + 3)
    cw, ch = max(i.width for i in images), max(i.height for i in images)
    rows = -(-len(images) // columns)
    head = 34 if header else 0
    cell_h = ch + title_size + 12
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    width = max(
        columns * cw + (columns + 1) * gap, text_size(probe, header, fh)[0] + 2 * gap if header else 0
    )
    width = max([width] + [text_size(probe, t, f)[0] + 2 * gap for t in titles])
    canvas = Image.new("RGB", (width, head + rows * cell_h + (rows + 1) * gap), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    if header:
        draw.text((gap, 8), header, fill=TEXT, font=fh)
    for k, (im, title) in enumerate(zip(images, titles, strict=True)):
        r, c = divmod(k, columns)
        x = gap + c * (cw + gap)
        y = head + gap + r * (cell_h + gap)
        draw.text((x, y), title, fill=TEXT, font=f)
        canvas.paste(im, (x, y + title_size + 8))
        draw.rectangle(
            [x - 1, y + title_size + 7, x + im.width, y + title_size + 8 + im.height], outline=GRID
        )
    return canvas


def save_png(image: Image.Image, path: str | os.PathLike) -> Path:
    """Write atomically (temp file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    image.save(tmp, format="PNG")
    os.replace(tmp, path)
    return path
