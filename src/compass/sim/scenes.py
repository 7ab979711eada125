"""Scenes: sets of boxes with a semantic class, and the procedural scene families.

A ``Scene`` is a list of boxes (axis-aligned or rotated about z), each with a class and a
colour, inside rectangular bounds. Boxes can float (rack shelves at ~1.45 m with open space
below, table tops on legs), which is what makes embodiments of different heights differ.

Families are functions ``rng -> Scene`` registered in ``SCENE_FAMILIES``. Scenes also load
from a YAML/JSON box list (``load_scene_file``) and a ROS map (``compass.sim.rosmap``).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compass.config import ConfigError, load_yaml
from compass.sim.semantics import CLASS_COLORS, SemanticClass

C = SemanticClass


@dataclass(frozen=True)
class Scene:
    """Boxes in a rectangular area. Arrays are float32 except ``classes`` (uint8)."""

    name: str
    centers: np.ndarray
    """(B, 3) box centres, metres."""
    sizes: np.ndarray
    """(B, 3) full extents along the box's own x, y, z."""
    yaws: np.ndarray
    """(B,) rotation about z, radians."""
    classes: np.ndarray
    """(B,) ``SemanticClass`` values."""
    colors: np.ndarray
    """(B, 3) RGB in [0, 1]."""
    bounds: tuple[float, float, float, float]
    """(xmin, ymin, xmax, ymax) of the walkable area."""
    movable: np.ndarray | None = None
    """(B,) int32 object id of each box, -1 for static structure (walls, racks, fixed furniture).
    Boxes of one movable object (a pallet and its load, a chair's seat and back) share an id;
    a building's map may miss or misplace them (``compass.sim.mapping``). None: all static."""

    @property
    def object_ids(self) -> np.ndarray:
        """(B,) int32 movable-object id per box, -1 = static (see ``movable``)."""
        if self.movable is None:
            return np.full(self.num_boxes, -1, dtype=np.int32)
        return self.movable

    @property
    def num_boxes(self) -> int:
        """Number of boxes, floor included."""
        return int(self.centers.shape[0])

    @property
    def z_ranges(self) -> np.ndarray:
        """(B, 2) bottom and top height of each box."""
        half = 0.5 * self.sizes[:, 2]
        return np.stack([self.centers[:, 2] - half, self.centers[:, 2] + half], axis=1)


class SceneBuilder:
    """Collects boxes, then freezes them into a ``Scene`` (floor added automatically)."""

    def __init__(self, bounds: tuple[float, float, float, float], rng: np.random.Generator):
        self.bounds = bounds
        self.rng = rng
        self._boxes: list[tuple[float, ...]] = []
        self._objects: list[int] = []
        self._object = -1
        self._n_objects = 0

    @contextlib.contextmanager
    def movable(self) -> Iterator[None]:
        """Boxes added inside this block form one movable object (absent from or misplaced on maps)."""
        outer = self._object
        if outer < 0:
            self._object, self._n_objects = self._n_objects, self._n_objects + 1
        try:
            yield
        finally:
            self._object = outer

    def box(
        self,
        x: float,
        y: float,
        z0: float,
        sx: float,
        sy: float,
        sz: float,
        cls: SemanticClass,
        yaw: float = 0.0,
        color: tuple[float, float, float] | None = None,
    ) -> None:
        """Add a box with its base at height ``z0`` and centre (x, y)."""
        if color is None:
            base = CLASS_COLORS[int(cls)]
            color = tuple(np.clip(base * self.rng.uniform(0.8, 1.2, 3), 0, 1))
        self._boxes.append((x, y, z0 + 0.5 * sz, sx, sy, sz, yaw, float(cls), *color))
        self._objects.append(self._object)

    def free_area(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Whether no box (other than floor) overlaps the xy rectangle (coarse check)."""
        for b in self._boxes:
            bx, by, sx, sy = b[0], b[1], b[3], b[4]
            r = 0.5 * max(sx, sy) if b[6] else 0.0
            hx, hy = (r, r) if r else (0.5 * sx, 0.5 * sy)
            if bx + hx > x0 and bx - hx < x1 and by + hy > y0 and by - hy < y1:
                return False
        return True

    def build(self, name: str, wall_height: float = 3.0) -> Scene:
        """Enclose the bounds with walls, add the floor and freeze."""
        xmin, ymin, xmax, ymax = self.bounds
        t = 0.2
        w, h = xmax - xmin, ymax - ymin
        self.box(xmin + w / 2, ymin - t / 2, 0, w + 2 * t, t, wall_height, C.WALL)
        self.box(xmin + w / 2, ymax + t / 2, 0, w + 2 * t, t, wall_height, C.WALL)
        self.box(xmin - t / 2, ymin + h / 2, 0, t, h, wall_height, C.WALL)
        self.box(xmax + t / 2, ymin + h / 2, 0, t, h, wall_height, C.WALL)
        self.box(xmin + w / 2, ymin + h / 2, -0.1, w + 2 * t, h + 2 * t, 0.1, C.FLOOR)
        arr = np.array(self._boxes, dtype=np.float32)
        return Scene(
            name=name,
            centers=arr[:, 0:3].copy(),
            sizes=arr[:, 3:6].copy(),
            yaws=arr[:, 6].copy(),
            classes=arr[:, 7].astype(np.uint8),
            colors=arr[:, 8:11].copy(),
            bounds=self.bounds,
            movable=np.array(self._objects, dtype=np.int32),
        )


# ----------------------------------------------------------------------------------------
# Building blocks
# ----------------------------------------------------------------------------------------


def add_rack_row(
    b: SceneBuilder, x: float, y0: float, y1: float, depth: float, open_below_prob: float
) -> None:
    """A rack row along y at x: bays of posts, shelf boards at ~1.45 m and ~2.5 m.

    Each bay is either filled at ground level (pallets and boxes: blocks every robot) or,
    with ``open_below_prob``, left open below the first shelf (low robots pass under).
    """
    rng = b.rng
    bay = 2.7
    n_bays = max(1, int((y1 - y0) // bay))
    shelf_z = float(rng.uniform(1.45, 1.5))
    post = 0.1
    for i in range(n_bays + 1):
        yy = y0 + i * bay
        for dx in (-0.5 * depth + post / 2, 0.5 * depth - post / 2):
            b.box(x + dx, yy, 0, post, post, 3.0, C.RACK)
    for i in range(n_bays):
        yc = y0 + (i + 0.5) * bay
        for z in (shelf_z, 2.5):
            b.box(x, yc, z, depth, bay, 0.06, C.RACK)
        # goods on the shelves (visible, above every robot but H1's camera line)
        if rng.random() < 0.8:
            b.box(x, yc + rng.uniform(-0.4, 0.4), shelf_z + 0.06, depth * 0.8, 1.2, 0.5, C.BOX)
        if rng.random() >= open_below_prob:
            # ground level filled: a bottom beam and pallets with boxes
            b.box(x, yc, 0.0, depth, bay - post, 0.15, C.RACK)
            b.box(x, yc, 0.15, depth * 0.9, bay * 0.8, float(rng.uniform(0.6, 1.2)), C.BOX)


def add_pallet_stack(b: SceneBuilder, x: float, y: float) -> None:
    """A pallet with a stack of boxes on it, slightly rotated (movable)."""
    yaw = float(b.rng.uniform(-0.3, 0.3))
    with b.movable():
        b.box(x, y, 0, 1.2, 1.0, 0.15, C.BOX, yaw=yaw)
        b.box(x, y, 0.15, 1.0, 0.8, float(b.rng.uniform(0.3, 1.3)), C.BOX, yaw=yaw)


def add_clutter(b: SceneBuilder, x: float, y: float) -> None:
    """One random low obstacle, cart or person at (x, y) (movable)."""
    rng = b.rng
    kind = rng.integers(4)
    yaw = float(rng.uniform(-np.pi, np.pi))
    with b.movable():
        _clutter(b, x, y, int(kind), yaw)


def _clutter(b: SceneBuilder, x: float, y: float, kind: int, yaw: float) -> None:
    if kind == 0:
        b.box(x, y, 0, 0.35, 0.35, 0.6, C.LOW_OBSTACLE)  # cone / bin
    elif kind == 1:
        b.box(x, y, 0, 1.0, 0.6, 0.9, C.PERSON_CART, yaw=yaw)  # cart
    elif kind == 2:
        b.box(x, y, 0, 0.45, 0.35, 1.75, C.PERSON_CART, yaw=yaw)  # person
    else:
        add_pallet_stack(b, x, y)


def scatter(
    b: SceneBuilder, n: int, area: tuple[float, float, float, float], add: Callable, margin=0.8
) -> None:
    """Place up to ``n`` objects with ``add(b, x, y)`` at free spots in ``area``."""
    x0, y0, x1, y1 = area
    for _ in range(n * 6):
        if n <= 0:
            break
        x, y = b.rng.uniform(x0 + margin, x1 - margin), b.rng.uniform(y0 + margin, y1 - margin)
        if b.free_area(x - margin, y - margin, x + margin, y + margin):
            add(b, x, y)
            n -= 1


def add_wall_with_doors(
    b: SceneBuilder,
    start: tuple[float, float],
    end: tuple[float, float],
    n_doors: int,
    door: float = 1.1,
    height: float = 2.7,
) -> list[tuple[float, float, bool]]:
    """An axis-aligned interior wall from ``start`` to ``end`` with ``n_doors`` gaps.

    Returns each doorway's centre (x, y) and whether the wall runs along x.
    """
    (x0, y0), (x1, y1) = start, end
    horizontal = abs(y1 - y0) < 1e-6
    length = abs(x1 - x0) if horizontal else abs(y1 - y0)
    t = 0.12
    cuts = sorted(b.rng.uniform(door, length - door, n_doors)) if length > 2 * door else []
    pieces, pos = [], 0.0
    for c in cuts:
        if c - door / 2 > pos:
            pieces.append((pos, c - door / 2))
        pos = max(pos, c + door / 2)
    pieces.append((pos, length))
    lo = min(x0, x1) if horizontal else min(y0, y1)
    doors = [((lo + c, y0) if horizontal else (x0, lo + c)) for c in cuts]
    for a, z in pieces:
        if z - a < 0.05:
            continue
        mid = lo + (a + z) / 2
        if horizontal:
            b.box(mid, y0, 0, z - a, t, height, C.WALL)
        else:
            b.box(x0, mid, 0, t, z - a, height, C.WALL)
    return [(float(x), float(y), horizontal) for x, y in doors]


def add_door_clutter(b: SceneBuilder, doors: list[tuple[float, float, bool]], prob: float) -> None:
    """With ``prob`` per doorway, a movable object (chair, bin, person, cart) just beside it.

    It stands 0.5-1.0 m from the wall on a random side, off the door's centre line: the
    door stays passable, but the straight approach a map-based route takes may not be.
    """
    rng = b.rng
    for x, y, horizontal in doors:
        if rng.random() >= prob:
            continue
        normal = float(rng.uniform(0.5, 1.0)) * (1.0 if rng.random() < 0.5 else -1.0)
        lateral = float(rng.uniform(-0.5, 0.5))
        px, py = (x + lateral, y + normal) if horizontal else (x + normal, y + lateral)
        if not b.free_area(px - 0.3, py - 0.3, px + 0.3, py + 0.3):
            continue
        if rng.random() < 0.4:
            add_chair(b, px, py)
        else:
            with b.movable():
                _clutter(b, px, py, int(rng.integers(3)), float(rng.uniform(-np.pi, np.pi)))


def add_desk(b: SceneBuilder, x: float, y: float) -> None:
    """A desk: top at ~0.75 m on four legs, a modesty panel, and a chair in front."""
    rng = b.rng
    rot = rng.random() < 0.5
    sx, sy = (1.4, 0.7) if not rot else (0.7, 1.4)
    top = float(rng.uniform(0.72, 0.76))
    b.box(x, y, top, sx, sy, 0.04, C.FURNITURE)
    for ddx in (-1, 1):
        for ddy in (-1, 1):
            b.box(
                x + ddx * (sx / 2 - 0.04),
                y + ddy * (sy / 2 - 0.04),
                0,
                0.05,
                0.05,
                top,
                C.FURNITURE,
            )
    if rng.random() < 0.6:
        if rot:
            b.box(x + sx / 2 - 0.03, y, 0.3, 0.03, sy - 0.1, top - 0.3, C.FURNITURE)
        else:
            b.box(x, y + sy / 2 - 0.03, 0.3, sx - 0.1, 0.03, top - 0.3, C.FURNITURE)
    cx, cy = (x, y - sy / 2 - 0.35) if not rot else (x - sx / 2 - 0.35, y)
    add_chair(b, cx, cy)


def add_chair(b: SceneBuilder, x: float, y: float) -> None:
    """An office chair: seat block on a base, and a backrest (movable)."""
    yaw = float(b.rng.uniform(-np.pi, np.pi))
    with b.movable():
        b.box(x, y, 0, 0.5, 0.5, 0.48, C.FURNITURE, yaw=yaw)
        b.box(x + 0.22 * np.cos(yaw), y + 0.22 * np.sin(yaw), 0.48, 0.08, 0.45, 0.5, C.FURNITURE, yaw=yaw)


def add_cabinet(b: SceneBuilder, x: float, y: float) -> None:
    """A tall cabinet or shelf unit."""
    b.box(x, y, 0, float(b.rng.uniform(0.4, 1.0)), 0.5, float(b.rng.uniform(0.9, 2.0)), C.FURNITURE)


def add_bench(b: SceneBuilder, x: float, y: float) -> None:
    """A lab bench (top at 0.9 m on legs) with equipment on it."""
    sx, sy = 1.8, 0.8
    b.box(x, y, 0.88, sx, sy, 0.05, C.FURNITURE)
    for ddx in (-1, 1):
        for ddy in (-1, 1):
            b.box(
                x + ddx * (sx / 2 - 0.05),
                y + ddy * (sy / 2 - 0.05),
                0,
                0.06,
                0.06,
                0.88,
                C.FURNITURE,
            )
    b.box(x, y, 0.1, sx - 0.1, sy - 0.1, 0.05, C.FURNITURE)  # lower shelf
    b.box(x + b.rng.uniform(-0.5, 0.5), y, 0.93, 0.4, 0.4, 0.35, C.BOX)


def add_bed(b: SceneBuilder, x: float, y: float) -> None:
    """A hospital bed, rotated along x or y (movable)."""
    with b.movable():
        if b.rng.random() < 0.5:
            b.box(x, y, 0, 2.0, 0.95, 0.65, C.FURNITURE)
        else:
            b.box(x, y, 0, 0.95, 2.0, 0.65, C.FURNITURE)


# ----------------------------------------------------------------------------------------
# Families
# ----------------------------------------------------------------------------------------


def warehouse_single_rack(rng: np.random.Generator) -> Scene:
    """24 x 38 m warehouse with one rack row down the middle and sparse low obstacles."""
    b = SceneBuilder((0.0, 0.0, 24.0, 38.0), rng)
    x = float(rng.uniform(10, 14))
    add_rack_row(b, x, 6.0, 32.0, 1.1 * 2, open_below_prob=0.3)
    scatter(b, int(rng.integers(8, 14)), (0, 0, 24, 38), add_clutter)
    return b.build("warehouse_single_rack", wall_height=6.0)


def _multi_rack_area(b: SceneBuilder, area: tuple[float, float, float, float]) -> None:
    rng = b.rng
    x0, y0, x1, y1 = area
    depth = 2.2
    x = x0 + float(rng.uniform(1.8, 2.4))
    segments_y = _split_with_cross_aisles(rng, y0 + 1.5, y1 - 1.5)
    rows = []
    while x + depth / 2 < x1 - 1.5:
        for sa, sb in segments_y:
            add_rack_row(b, x, sa, sb, depth, open_below_prob=0.2)
        rows.append(x)
        x += depth + float(rng.uniform(2.0, 2.8))
    scatter(b, int(rng.integers(12, 20)), area, add_clutter, margin=0.7)
    aisles = [(a + depth / 2, c - depth / 2) for a, c in zip(rows[:-1], rows[1:], strict=False)]
    stock = int((x1 - x0) * (y1 - y0) * rng.uniform(0.03, 0.042))  # 27-38 in a 24 x 38 m hall
    add_aisle_stock(b, stock, aisles, (y0 + 1.5, y1 - 1.5))


def add_aisle_stock(
    b: SceneBuilder, n: int, aisles: list[tuple[float, float]], span: tuple[float, float]
) -> None:
    """Up to ``n`` movable objects left in aisles (x ranges) between rack rows: pallets, carts, people.

    They stand off the aisle's centre line, so most leave a gap on one side; they are what
    a warehouse's map is most often wrong about.
    """
    if not aisles:
        return
    rng = b.rng
    for _ in range(n * 6):
        if n <= 0:
            break
        xa, xb = aisles[int(rng.integers(len(aisles)))]
        x = 0.5 * (xa + xb) + float(rng.uniform(-0.3, 0.3)) * (xb - xa)
        y = float(rng.uniform(*span))
        if b.free_area(x - 0.6, y - 0.7, x + 0.6, y + 0.7):
            kind = int(rng.integers(4))
            yaw = float(rng.uniform(-0.3, 0.3)) + (0.5 * np.pi if rng.random() < 0.5 else 0.0)
            with b.movable():
                _clutter(b, x, y, kind, yaw)
            n -= 1


def _split_with_cross_aisles(rng: np.random.Generator, y0: float, y1: float) -> list[tuple[float, float]]:
    n_cross = int(rng.integers(1, 3))
    cuts = np.sort(rng.uniform(y0 + 5, y1 - 5, n_cross))
    edges = [y0, *[c for cut in cuts for c in (cut - 1.4, cut + 1.4)], y1]
    return [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2) if edges[i + 1] - edges[i] > 2.7]


def warehouse_multi_rack(rng: np.random.Generator) -> Scene:
    """24 x 38 m warehouse: several rack rows, aisles, cross aisles, pallets, carts, people."""
    b = SceneBuilder((0.0, 0.0, 24.0, 38.0), rng)
    _multi_rack_area(b, (0.0, 0.0, 24.0, 38.0))
    return b.build("warehouse_multi_rack", wall_height=6.0)


def _office_area(b: SceneBuilder, area: tuple[float, float, float, float]) -> None:
    rng = b.rng
    x0, y0, x1, y1 = area
    # split into rooms with one vertical and one or two horizontal walls, each with doors
    xs = float(rng.uniform(x0 + 0.4 * (x1 - x0), x0 + 0.6 * (x1 - x0)))
    doors = add_wall_with_doors(b, (xs, y0), (xs, y1), n_doors=int(rng.integers(1, 3)))
    for xa, xb in ((x0, xs), (xs, x1)):
        ys = float(rng.uniform(y0 + 0.35 * (y1 - y0), y0 + 0.65 * (y1 - y0)))
        doors += add_wall_with_doors(b, (xa, ys), (xb, ys), n_doors=1)
    scatter(b, int(rng.integers(4, 8)), area, add_desk, margin=0.9)
    scatter(b, int(rng.integers(2, 5)), area, add_cabinet, margin=0.6)
    scatter(b, int(rng.integers(2, 5)), area, add_chair, margin=0.5)
    add_door_clutter(b, doors, prob=0.8)


def office(rng: np.random.Generator) -> Scene:
    """10 x 10 m office: walls with doorways into rooms, desks, chairs and cabinets."""
    b = SceneBuilder((0.0, 0.0, 10.0, 10.0), rng)
    _office_area(b, (0.0, 0.0, 10.0, 10.0))
    return b.build("office", wall_height=2.7)


def combined(rng: np.random.Generator) -> Scene:
    """30 x 38 m: a multi-rack warehouse area and an office area behind a wall with doors."""
    b = SceneBuilder((0.0, 0.0, 30.0, 38.0), rng)
    split = 26.0
    _multi_rack_area(b, (0.0, 0.0, 30.0, split))
    add_wall_with_doors(b, (0.0, split), (30.0, split), n_doors=3, door=1.6)
    _office_area(b, (0.0, split, 15.0, 38.0))
    _office_area(b, (15.0, split, 30.0, 38.0))
    return b.build("combined", wall_height=6.0)


def hospital(rng: np.random.Generator) -> Scene:
    """20 x 30 m hospital (evaluation only): a corridor spine, wards with beds, carts, people."""
    b = SceneBuilder((0.0, 0.0, 20.0, 30.0), rng)
    cx = float(rng.uniform(9, 11))
    corridor = 2.6
    for side, (xa, xb) in ((-1, (0.0, cx - corridor / 2)), (1, (cx + corridor / 2, 20.0))):
        xw = cx + side * corridor / 2
        add_wall_with_doors(b, (xw, 0.0), (xw, 30.0), n_doors=5, door=1.3)
        y = 0.0
        while y < 30.0 - 4:
            y += float(rng.uniform(5, 7))
            if y < 29:
                add_wall_with_doors(b, (xa, y), (xb, y), n_doors=0)
        scatter(b, 8, (xa, 0.0, xb, 30.0), add_bed, margin=1.2)
    scatter(b, 6, (cx - corridor / 2, 0.0, cx + corridor / 2, 30.0), add_clutter, margin=0.4)
    return b.build("hospital", wall_height=3.0)


def lab(rng: np.random.Generator) -> Scene:
    """12 x 12 m lab (training only): benches in rows, equipment, cabinets, carts."""
    b = SceneBuilder((0.0, 0.0, 12.0, 12.0), rng)
    for row in range(int(rng.integers(2, 4))):
        y = 2.5 + row * float(rng.uniform(3.0, 3.6))
        for x in np.arange(2.0, 10.5, float(rng.uniform(2.4, 3.2))):
            if rng.random() < 0.8:
                add_bench(b, float(x), y)
    scatter(b, int(rng.integers(2, 5)), (0, 0, 12, 12), add_cabinet, margin=0.6)
    scatter(b, int(rng.integers(2, 5)), (0, 0, 12, 12), add_clutter, margin=0.6)
    return b.build("lab", wall_height=3.0)


_TRAIN_MIX = ("warehouse_single_rack", "warehouse_multi_rack", "office", "lab")


def training_mix(rng: np.random.Generator) -> Scene:
    """One scene drawn from the training mix (warehouse single/multi rack, office, lab)."""
    return SCENE_FAMILIES[_TRAIN_MIX[int(rng.integers(len(_TRAIN_MIX)))]](rng)


_WAREHOUSE_MIX = ("warehouse_single_rack", "warehouse_multi_rack")


def warehouse_mix(rng: np.random.Generator) -> Scene:
    """One warehouse scene (single or multi rack): the paper's warehouse-only training ablation."""
    return SCENE_FAMILIES[_WAREHOUSE_MIX[int(rng.integers(len(_WAREHOUSE_MIX)))]](rng)


SCENE_FAMILIES: dict[str, Callable[[np.random.Generator], Scene]] = {
    "warehouse_single_rack": warehouse_single_rack,
    "warehouse_multi_rack": warehouse_multi_rack,
    "office": office,
    "combined": combined,
    "hospital": hospital,
    "lab": lab,
    "training_mix": training_mix,
    "warehouse_mix": warehouse_mix,
}
"""Procedural scene families by name."""

EVAL_FAMILIES = ("warehouse_single_rack", "warehouse_multi_rack", "office", "combined")
"""The four evaluation families of the paper's Table 1 (``hospital`` is held out)."""


def make_scene(family: str, rng: np.random.Generator) -> Scene:
    """Generate a scene of ``family``, or load one from a ``.yaml``/``.json``/ROS map path."""
    if family in SCENE_FAMILIES:
        return SCENE_FAMILIES[family](rng)
    path = Path(family)
    if path.suffix in (".yaml", ".yml", ".json") and path.is_file():
        from compass.sim.rosmap import is_ros_map, load_ros_map

        if path.suffix != ".json" and is_ros_map(path):
            return load_ros_map(path)
        return load_scene_file(path)
    raise ConfigError(
        f"unknown scene '{family}' (families: {', '.join(SCENE_FAMILIES)}; or a .yaml/.json path)"
    )


_CLASS_NAMES = {c.name.lower(): c for c in SemanticClass}

MOVABLE_CLASSES = (C.LOW_OBSTACLE, C.PERSON_CART)
"""Classes whose boxes in a scene file are movable objects (maps may miss them)."""


MAX_SCENE_SIDE = 200.0
"""Largest scene side, metres. At the simulator's 5 cm cells a 200 m side is 4,000 cells, and
each scene instance keeps several grids of it per robot (about 0.2 GB at 200 x 200 m)."""


def check_scene_size(bounds: Sequence[float], where: str) -> None:
    """Refuse, in one line, a scene too large for the simulator's grids."""
    w, h = bounds[2] - bounds[0], bounds[3] - bounds[1]
    if max(w, h) > MAX_SCENE_SIDE:
        raise ConfigError(
            f"{where}: the scene is {w:g} x {h:g} m; the simulator takes scenes up to "
            f"{MAX_SCENE_SIDE:g} m a side (5 cm occupancy cells); crop or split the map"
        )


def scene_from_dict(data: object, where: str) -> Scene:
    """Build a scene from ``{name, bounds: [xmin, ymin, xmax, ymax], boxes: [...]}``.

    Each box: ``{center: [x, y, z], size: [sx, sy, sz], class: rack, yaw: 0.0,
    color: [r, g, b]}``; ``yaw`` and ``color`` are optional. Walls around the bounds and the
    floor are added. Boxes of a ``MOVABLE_CLASSES`` class are each a movable object.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping with 'bounds' and 'boxes'")
    unknown = sorted(set(data) - {"name", "bounds", "boxes"})
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' (known: name, bounds, boxes)")
    bounds = _floats(data.get("bounds"), 4, f"{where}.bounds")
    if bounds[2] <= bounds[0] or bounds[3] <= bounds[1]:
        raise ConfigError(f"{where}.bounds: need xmin < xmax and ymin < ymax")
    check_scene_size(bounds, f"{where}.bounds")
    boxes = data.get("boxes")
    if not isinstance(boxes, list):
        raise ConfigError(f"{where}.boxes: expected a list of boxes")
    b = SceneBuilder((bounds[0], bounds[1], bounds[2], bounds[3]), np.random.default_rng(0))
    for i, box in enumerate(boxes):
        w = f"{where}.boxes[{i}]"
        if not isinstance(box, dict):
            raise ConfigError(f"{w}: expected a mapping")
        unknown = sorted(set(box) - {"center", "size", "class", "yaw", "color"})
        if unknown:
            raise ConfigError(f"{w}: unknown field '{unknown[0]}'")
        c = _floats(box.get("center"), 3, f"{w}.center")
        s = _floats(box.get("size"), 3, f"{w}.size")
        if min(s) <= 0:
            raise ConfigError(f"{w}.size: all extents must be > 0")
        cls_name = str(box.get("class", "other")).lower()
        if cls_name not in _CLASS_NAMES:
            raise ConfigError(f"{w}.class: unknown class '{cls_name}' (known: {', '.join(_CLASS_NAMES)})")
        yaw = _floats([box.get("yaw", 0.0)], 1, f"{w}.yaw")[0]
        color = tuple(_floats(box["color"], 3, f"{w}.color")) if "color" in box else None
        cls = _CLASS_NAMES[cls_name]
        with b.movable() if cls in MOVABLE_CLASSES else contextlib.nullcontext():
            b.box(c[0], c[1], c[2] - s[2] / 2, s[0], s[1], s[2], cls, yaw, color)  # type: ignore[arg-type]
    return b.build(str(data.get("name", Path(where).stem)))


def _floats(value: object, n: int, where: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ConfigError(f"{where}: expected a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise ConfigError(f"{where}: expected finite numbers, got {value!r}")
        out.append(float(v))
    return out


def load_scene_file(path: str | Path) -> Scene:
    """Load a box-list scene from YAML or JSON (see ``scene_from_dict`` for the schema)."""
    path = Path(path)
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ConfigError(f"{path}: malformed JSON (line {err.lineno}: {err.msg})") from err
    else:
        data = load_yaml(path)
    return scene_from_dict(data, str(path))
