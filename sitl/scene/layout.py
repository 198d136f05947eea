"""Seeded procedural city layout: a street grid, blocks split into parcels, buildings, trees, water.

Everything is in the scene's local frame (x east, y north, metres; z up, ground at 0), centred on
the anchor. The scene square is surrounded by a margin of open field (or lake) so oblique views
that look past the block still hit ground. Presets differ in block size, street widths and what the
parcels hold: ``block`` (dense, narrow alleys, towers), ``campus`` (large buildings, parks, trees),
``lakeside`` (a lake along the south edge with a promenade, then city blocks).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofs_mission.sitl.scene.mesh import Box

Rect = tuple[float, float, float, float]


@dataclass(frozen=True)
class Building:
    """One building: a kind, its solid boxes, facade and roof material names."""

    kind: str  # lowrise | midrise | lshape | courtyard | tower | overhang
    boxes: tuple[Box, ...]
    facade: str
    roof: str

    @property
    def height_m(self) -> float:
        """Top of the highest box."""
        return max(b.z1 for b in self.boxes)


@dataclass(frozen=True)
class Tree:
    x: float
    y: float
    height_m: float
    crown_radius_m: float


@dataclass(frozen=True)
class Preset:
    """Knobs of one scene style."""

    block_m: tuple[float, float]
    street_widths_m: tuple[float, ...]
    parcel_m: tuple[float, float]
    weights: dict[str, float]
    sidewalk_tree_p: float
    park_tree_per_100m2: float
    lake_fraction: float = 0.0


PRESETS: dict[str, Preset] = {
    "block": Preset(block_m=(32.0, 55.0), street_widths_m=(5.0, 9.0, 12.0), parcel_m=(16.0, 30.0),
                    weights={"lowrise": 2, "midrise": 3, "lshape": 2, "courtyard": 2, "tower": 1, "overhang": 1,
                             "park": 1, "plaza": 0.5}, sidewalk_tree_p=0.35, park_tree_per_100m2=0.6),
    "campus": Preset(block_m=(50.0, 80.0), street_widths_m=(10.0, 14.0), parcel_m=(26.0, 40.0),
                     weights={"lowrise": 1, "midrise": 1, "lshape": 2, "courtyard": 2, "tower": 0.3,
                              "overhang": 1, "park": 1.5, "plaza": 0.5}, sidewalk_tree_p=0.7, park_tree_per_100m2=0.9),
    "lakeside": Preset(block_m=(35.0, 60.0), street_widths_m=(8.0, 12.0), parcel_m=(18.0, 32.0),
                       weights={"lowrise": 2, "midrise": 2, "lshape": 1, "courtyard": 1, "tower": 1, "overhang": 1,
                                "park": 1.5, "plaza": 1}, sidewalk_tree_p=0.5, park_tree_per_100m2=0.7,
                       lake_fraction=0.3),
}
PROMENADE_M = 6.0


@dataclass
class Layout:
    """The placed contents of a scene (mutable while being generated)."""

    size_m: tuple[float, float]
    margin_m: float
    ground: list[tuple[Rect, str]] = field(default_factory=list)
    markings: list[Rect] = field(default_factory=list)
    buildings: list[Building] = field(default_factory=list)
    trees: list[Tree] = field(default_factory=list)

    @property
    def extent(self) -> Rect:
        """The scene square (x0, y0, x1, y1) centred on the anchor."""
        sx, sy = self.size_m
        return (-sx / 2, -sy / 2, sx / 2, sy / 2)


def generate_layout(seed: int, size_m: tuple[float, float], preset: str, max_height_m: float,
                    margin_m: float = 250.0) -> Layout:
    """Place streets, parcels, buildings, trees and water for ``seed`` (pure function of its inputs)."""
    params = PRESETS[preset]
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5CE7E]))
    layout = Layout(size_m=size_m, margin_m=margin_m)
    ex0, ey0, ex1, ey1 = layout.extent
    shore = ey0 + params.lake_fraction * (ey1 - ey0) if params.lake_fraction > 0 else None
    _margin(layout, shore)
    grid_y0 = ey0
    if shore is not None:
        layout.ground.append(((ex0, ey0, ex1, shore), "water"))
        layout.ground.append(((ex0, shore, ex1, shore + PROMENADE_M), "paving"))
        for x in np.arange(ex0 + 6.0, ex1 - 3.0, 12.0):
            _add_tree(layout, rng, float(x), shore + PROMENADE_M / 2, 0.9)
        grid_y0 = shore + PROMENADE_M
    xs = _intervals(rng, ex0, ex1, params)
    ys = _intervals(rng, grid_y0, ey1, params)
    blocks = sum(1 for x in xs if not x[2]) * sum(1 for y in ys if not y[2])
    pond_block = -1 if shore is not None else int(rng.integers(max(blocks, 1)))  # every scene has water
    k = 0
    for xa, xb, x_street in xs:
        for ya, yb, y_street in ys:
            rect = (xa, ya, xb, yb)
            if x_street or y_street:
                layout.ground.append((rect, "asphalt"))
                if x_street != y_street:
                    _dashes(layout, rect, along_y=x_street)
            else:
                _block(layout, rng, rect, params, max_height_m, pond=(k == pond_block))
                k += 1
    return layout


def _margin(layout: Layout, shore: float | None) -> None:
    ex0, ey0, ex1, ey1 = layout.extent
    m = layout.margin_m
    wx0, wy0, wx1, wy1 = ex0 - m, ey0 - m, ex1 + m, ey1 + m
    south = "water" if shore is not None else "field"
    layout.ground.append(((wx0, wy0, wx1, ey0), south))
    layout.ground.append(((wx0, ey1, wx1, wy1), "field"))
    for a, b in ((wx0, ex0), (ex1, wx1)):
        if shore is None:
            layout.ground.append(((a, ey0, b, ey1), "field"))
        else:
            layout.ground.append(((a, ey0, b, shore), "water"))
            layout.ground.append(((a, shore, b, ey1), "field"))


def _intervals(rng: np.random.Generator, lo: float, hi: float, p: Preset) -> list[tuple[float, float, bool]]:
    """Alternating (start, end, is_street) intervals covering [lo, hi], starting with a street."""
    out: list[tuple[float, float, bool]] = []
    pos = lo
    while pos < hi - 1e-6:
        width = float(rng.choice(p.street_widths_m))
        out.append((pos, min(pos + width, hi), True))
        pos += width
        if pos >= hi - 1e-6:
            break
        length = float(rng.uniform(*p.block_m))
        if hi - (pos + length) < 0.6 * p.block_m[0]:
            length = hi - pos
        out.append((pos, min(pos + length, hi), False))
        pos += length
    return [(round(a, 3), round(b, 3), s) for a, b, s in out]


def _dashes(layout: Layout, rect: Rect, along_y: bool) -> None:
    x0, y0, x1, y1 = rect
    if (x1 - x0 if along_y else y1 - y0) < 8.0:
        return
    c = (x0 + x1) / 2 if along_y else (y0 + y1) / 2
    a, b = (y0, y1) if along_y else (x0, x1)
    for s in np.arange(a + 2.0, b - 3.0, 6.0):
        layout.markings.append((c - 0.08, s, c + 0.08, s + 3.0) if along_y else (s, c - 0.08, s + 3.0, c + 0.08))


def ring(outer: Rect, inner: Rect) -> list[Rect]:
    """Four rectangles that tile ``outer`` minus ``inner`` (inner lies inside outer)."""
    ox0, oy0, ox1, oy1 = outer
    ix0, iy0, ix1, iy1 = inner
    parts = [(ox0, oy0, ox1, iy0), (ox0, iy1, ox1, oy1), (ox0, iy0, ix0, iy1), (ix1, iy0, ox1, iy1)]
    return [r for r in parts if r[2] - r[0] > 1e-6 and r[3] - r[1] > 1e-6]


def _shrink(rect: Rect, d: float) -> Rect:
    return (rect[0] + d, rect[1] + d, rect[2] - d, rect[3] - d)


def _block(layout: Layout, rng: np.random.Generator, rect: Rect, p: Preset, max_h: float,
           pond: bool = False) -> None:
    x0, y0, x1, y1 = rect
    walk = 2.5 if min(x1 - x0, y1 - y0) > 16 else 1.5
    inner = _shrink(rect, walk)
    layout.ground += [(r, "paving") for r in ring(rect, inner)]
    if rng.uniform() < p.sidewalk_tree_p:
        for t in np.arange(x0 + 5.0, x1 - 4.0, float(rng.uniform(8, 12))):
            _add_tree(layout, rng, float(t), y0 + walk / 2, 0.7)
    along_x = (inner[2] - inner[0]) >= (inner[3] - inner[1])
    length = (inner[2] - inner[0]) if along_x else (inner[3] - inner[1])
    count = max(1, int(round(length / rng.uniform(*p.parcel_m))))
    cuts = np.linspace(0.0, length, count + 1)
    for j, (a, b) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
        parcel = ((inner[0] + a, inner[1], inner[0] + b, inner[3]) if along_x
                  else (inner[0], inner[1] + a, inner[2], inner[1] + b))
        _parcel(layout, rng, parcel, p, max_h, pond=pond and j == 0)


def _parcel(layout: Layout, rng: np.random.Generator, rect: Rect, p: Preset, max_h: float,
            pond: bool = False) -> None:
    w, h = rect[2] - rect[0], rect[3] - rect[1]
    kinds = [k for k in p.weights if _fits(k, min(w, h), max_h)]
    weights = np.array([p.weights[k] for k in kinds])
    kind = "park" if pond else str(rng.choice(kinds, p=weights / weights.sum()))
    if kind in ("park", "plaza"):
        _open_space(layout, rng, rect, kind, p, pond)
        return
    layout.ground.append((rect, "concrete"))
    layout.buildings.append(_building(rng, rect, kind, max_h))


def _fits(kind: str, short_m: float, max_h: float) -> bool:
    need = {"courtyard": 26.0, "lshape": 16.0, "tower": 16.0, "overhang": 12.0}.get(kind, 8.0)
    if kind == "tower" and max_h < 40.0:
        return False
    return short_m >= need or kind in ("park", "plaza")


def _building(rng: np.random.Generator, rect: Rect, kind: str, max_h: float) -> Building:
    x0, y0, x1, y1 = rect
    cap = lambda z: float(min(z, max_h))  # noqa: E731
    facades = {"tower": ("glass", "window_grid"), "lowrise": ("brick", "plaster", "window_grid")}
    facade = str(rng.choice(facades.get(kind, ("window_grid", "plaster", "brick", "glass"))))
    roof = str(rng.choice(("roof_gravel", "roof_metal", "concrete")))
    if kind in ("lowrise", "midrise"):
        inset = float(rng.uniform(0.0, 2.0))
        lo, hi = (6.0, 15.0) if kind == "lowrise" else (15.0, 32.0)
        boxes = [Box(x0 + inset, y0 + inset, x1 - inset, y1 - inset, 0.0, cap(rng.uniform(lo, hi)))]
    elif kind == "lshape":
        d, z = float(rng.uniform(8, 12)), cap(rng.uniform(10, 25))
        boxes = [Box(x0, y0, x1, y0 + d, 0.0, z), Box(x0, y0 + d, x0 + d, y1, 0.0, z)]
    elif kind == "courtyard":
        d, z = float(rng.uniform(8, 11)), cap(rng.uniform(12, 24))
        boxes = [Box(x0, y0, x1, y0 + d, 0.0, z), Box(x0, y1 - d, x1, y1, 0.0, z),
                 Box(x0, y0 + d, x0 + d, y1 - d, 0.0, z), Box(x1 - d, y0 + d, x1, y1 - d, 0.0, z)]
    elif kind == "tower":
        podium = cap(rng.uniform(5, 9))
        f = float(rng.uniform(0.2, 0.3))
        tx0, ty0, tx1, ty1 = x0 + f * (x1 - x0), y0 + f * (y1 - y0), x1 - f * (x1 - x0), y1 - f * (y1 - y0)
        boxes = [Box(x0 + 1, y0 + 1, x1 - 1, y1 - 1, 0.0, podium),
                 Box(tx0, ty0, tx1, ty1, podium, cap(rng.uniform(40, 100)))]
    else:  # overhang: a narrow ground floor under a wider cantilevered body
        base = cap(rng.uniform(4, 7))
        boxes = [Box(x0 + 3, y0 + 3, x1 - 3, y1 - 3, 0.0, base),
                 Box(x0 + 0.5, y0 + 0.5, x1 - 0.5, y1 - 0.5, base, cap(base + rng.uniform(8, 20)))]
    if kind != "tower" and rng.uniform() < 0.5:
        top = max(boxes, key=lambda b: (b.x1 - b.x0) * (b.y1 - b.y0))
        cx, cy = float(rng.uniform(top.x0 + 2, top.x1 - 4)), float(rng.uniform(top.y0 + 2, top.y1 - 3))
        boxes.append(Box(cx, cy, cx + 2.0, cy + 1.5, top.z1, top.z1 + 1.5))  # rooftop plant
    return Building(kind=kind, boxes=tuple(boxes), facade=facade, roof=roof)


def _open_space(layout: Layout, rng: np.random.Generator, rect: Rect, kind: str, p: Preset,
                force_pond: bool = False) -> None:
    x0, y0, x1, y1 = rect
    surface = "grass" if kind == "park" else "paving"
    w, h = x1 - x0, y1 - y0
    pond = None
    if kind == "park" and (force_pond or (min(w, h) > 14 and rng.uniform() < 0.6)):
        fx, fy = rng.uniform(0.25, 0.4, 2)
        pond = (x0 + fx * w, y0 + fy * h, x1 - fx * w, y1 - fy * h)
        layout.ground.append((pond, "water"))
        layout.ground += [(r, surface) for r in ring(rect, pond)]
    else:
        layout.ground.append((rect, surface))
    count = int(rng.poisson(p.park_tree_per_100m2 * w * h / 100.0 * (1.0 if kind == "park" else 0.3)))
    for _ in range(count):
        tx, ty = float(rng.uniform(x0 + 2, x1 - 2)), float(rng.uniform(y0 + 2, y1 - 2))
        if pond is not None and pond[0] - 1 < tx < pond[2] + 1 and pond[1] - 1 < ty < pond[3] + 1:
            continue
        _add_tree(layout, rng, tx, ty, 1.0)


def _add_tree(layout: Layout, rng: np.random.Generator, x: float, y: float, scale: float) -> None:
    height = float(rng.uniform(6.0, 14.0)) * scale
    layout.trees.append(Tree(x=x, y=y, height_m=height, crown_radius_m=float(rng.uniform(0.22, 0.35)) * height))
