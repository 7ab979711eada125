"""The procedural scene families (``rng -> Scene``), ``SCENE_FAMILIES`` and ``make_scene``.

Training: ``warehouse_single_rack``, ``warehouse_multi_rack``, ``office``, ``lab`` (and the
mixes of them); evaluation: ``EVAL_FAMILIES``; held out: ``hospital``; the controlled learner
test's ``bend`` and ``detour`` (``benchmarks/learner_check.py``). ``make_scene`` also
takes a path to a scene file (``compass.sim.scenes.files``) or a ROS map (``compass.sim.rosmap``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from compass.config import ConfigError
from compass.sim.scenes.builder import Scene, SceneBuilder
from compass.sim.scenes.files import load_scene_file
from compass.sim.scenes.furniture import (
    add_aisle_stock,
    add_bed,
    add_bench,
    add_cabinet,
    add_chair,
    add_clutter,
    add_desk,
    add_door_clutter,
    add_rack_row,
    add_wall_with_doors,
    scatter,
)
from compass.sim.semantics import SemanticClass as C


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


BEND_SIDE, BEND_WIDTH = 4.4, 1.4
"""The ``bend`` scene's side and corridor width, metres."""
BEND_GOAL_DISTANCE = (3.5, 5.0)
"""Start-goal distances (m) that make every ``bend`` task round its corner: no two points of
one arm, 0.5 m from the walls, are 3.5 m apart."""


def bend(rng: np.random.Generator) -> Scene:
    """4.4 x 4.4 m L-shaped corridor, 1.4 m wide (the controlled learner test; no mix holds it).

    One wall block fills all but the bottom and right arms. With ``BEND_GOAL_DISTANCE`` every
    task takes the 90-degree turn, left or right, with the inner corner beside the robot as
    it turns: the place where a laggy humanoid clips what it has stopped seeing. The geometry
    is fixed (``rng`` is unused) so that the answer is known: the blind route follower solves it.
    """
    b = SceneBuilder((0.0, 0.0, BEND_SIDE, BEND_SIDE), rng)
    block = BEND_SIDE - BEND_WIDTH
    b.box(block / 2, BEND_WIDTH + block / 2, 0.0, block, block, 2.7, C.WALL)
    return b.build("bend", wall_height=2.7)


DETOUR_LENGTH, DETOUR_WIDTH = 6.0, 2.8
"""The ``detour`` corridor's length and width, metres."""
DETOUR_BOX = (0.6, 0.9, 1.0)
"""The ``detour`` box's length along the corridor, width across it and height, metres."""
DETOUR_GOAL_DISTANCE = (4.0, 5.5)
"""Start-goal distances (m) that put the start and the goal on opposite sides of the box."""


def detour(rng: np.random.Generator) -> Scene:
    """6 x 2.8 m corridor with one box in its middle that the building's map misses (a learner test).

    The box (``DETOUR_BOX``) stands across the corridor's centre line, 2.6-3.4 m along it and
    up to 0.3 m off centre, so the gap on its wider side is 0.95-1.25 m. With
    ``DETOUR_GOAL_DISTANCE`` every task passes it, so the stale map's straight route runs
    into it: the robot must go round it as the camera sees it, then pass it with the box
    beside it and out of view (the office's failure in one place). It is movable and the
    family's map mismatch is 1 (``compass.sim.mapping.MAP_MISMATCH``), so no map holds it
    where it stands. The blind route follower on the replanned route tells whether the route
    alone solves it.
    """
    b = SceneBuilder((0.0, 0.0, DETOUR_LENGTH, DETOUR_WIDTH), rng)
    length, width, height = DETOUR_BOX
    x = float(rng.uniform(2.6, 3.4))
    y = DETOUR_WIDTH / 2 + float(rng.uniform(-0.3, 0.3))
    with b.movable():
        b.box(x, y, 0.0, length, width, height, C.BOX)
    return b.build("detour", wall_height=2.7)


def _one_of(families: tuple[str, ...], rng: np.random.Generator) -> Scene:
    """A scene of one of ``families``, drawn uniformly (every mix draws this way)."""
    return SCENE_FAMILIES[families[int(rng.integers(len(families)))]](rng)


_TRAIN_MIX = ("warehouse_single_rack", "warehouse_multi_rack", "office", "lab")


def training_mix(rng: np.random.Generator) -> Scene:
    """One scene drawn from the training mix (warehouse single/multi rack, office, lab)."""
    return _one_of(_TRAIN_MIX, rng)


_DETOUR_MIX = (*_TRAIN_MIX, "detour")


def training_mix_detour(rng: np.random.Generator) -> Scene:
    """One scene drawn from the training mix plus the ``detour`` corridor (one draw in five).

    The detour is the map-blocked task's failure in one place (a box passed out of view);
    this mix gives residual PPO that case more often than the four families do.
    """
    return _one_of(_DETOUR_MIX, rng)


_WAREHOUSE_MIX = ("warehouse_single_rack", "warehouse_multi_rack")


def warehouse_mix(rng: np.random.Generator) -> Scene:
    """One warehouse scene (single or multi rack): the paper's warehouse-only training ablation."""
    return _one_of(_WAREHOUSE_MIX, rng)


SCENE_FAMILIES: dict[str, Callable[[np.random.Generator], Scene]] = {
    "warehouse_single_rack": warehouse_single_rack,
    "warehouse_multi_rack": warehouse_multi_rack,
    "office": office,
    "combined": combined,
    "hospital": hospital,
    "lab": lab,
    "training_mix": training_mix,
    "training_mix_detour": training_mix_detour,
    "warehouse_mix": warehouse_mix,
    "bend": bend,
    "detour": detour,
}
"""Procedural scene families by name."""

EVAL_FAMILIES = ("warehouse_single_rack", "warehouse_multi_rack", "office", "combined")
"""The four evaluation families of the paper's Table 1 (``hospital`` is held out)."""
HELD_OUT_FAMILIES = ("hospital",)
"""Families never trained on, evaluated beside (not in) the mean SR."""


def make_scene(family: str, rng: np.random.Generator) -> Scene:
    """Generate a scene of ``family``, or load one from a ``.yaml``/``.json``/ROS map path."""
    if family in SCENE_FAMILIES:
        return SCENE_FAMILIES[family](rng)
    path = Path(family)
    if path.suffix in (".yaml", ".yml", ".json") and path.is_file():
        from compass.sim.rosmap import is_ros_map, load_ros_map  # rosmap builds on this package

        if path.suffix != ".json" and is_ros_map(path):
            return load_ros_map(path)
        return load_scene_file(path)
    raise ConfigError(
        f"unknown scene '{family}' (families: {', '.join(SCENE_FAMILIES)}; or a .yaml/.json path)"
    )
