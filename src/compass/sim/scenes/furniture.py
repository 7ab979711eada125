"""Furniture and fittings: the ``add_*`` helpers that place boxes on a ``SceneBuilder``.

Each helper draws what it needs from ``b.rng`` in a fixed order, so a family built from them
is a pure function of its generator. Movable objects (pallets, clutter, chairs, beds) are
wrapped in ``b.movable()``; racks, walls, desks, cabinets and benches are static.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from compass.sim.scenes.builder import SceneBuilder
from compass.sim.semantics import SemanticClass

C = SemanticClass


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
