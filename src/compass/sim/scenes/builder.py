"""A scene and the builder that makes one: boxes with a semantic class, inside rectangular bounds.

A ``Scene`` is a list of boxes (axis-aligned or rotated about z), each with a class and a
colour. Boxes can float (rack shelves at ~1.45 m with open space below, table tops on legs),
which is what makes embodiments of different heights differ. ``SceneBuilder`` collects the
boxes (each family, scene file and ROS map builds through it) and adds walls and floor.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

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
