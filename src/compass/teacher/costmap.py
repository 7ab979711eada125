"""The teacher's costmap: the building's map, corrected by what its camera has seen.

A robot's costmap starts from the map and is updated by its sensors: obstacles the map
misses are marked where the camera sees them, and mapped objects that are gone are
cleared. ``Costmap`` keeps one such grid per env and updates it every step with a 2-D scan
of the true occupancy inside the camera's horizontal field of view and depth range (rays
stop at the first obstacle, so nothing behind it is seen).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from compass.sim.astar import cost_map
from compass.sim.occupancy import OccupancyMap, signed_distance


@njit(cache=True)
def scan_kernel(  # pragma: no cover - compiled
    truth: np.ndarray,
    belief: np.ndarray,
    x0: float,
    y0: float,
    yaw: float,
    hfov: float,
    max_range: float,
    n_rays: int,
    out_rows: np.ndarray,
    out_cols: np.ndarray,
    sensed: np.ndarray,
) -> tuple[int, int]:
    """Copy the true cells along ``n_rays`` rays (grid units) into ``belief``.

    Every cell a ray reaches is set in ``sensed``. Returns (newly marked obstacle cells,
    written to ``out_rows``/``out_cols`` up to their size; newly cleared cells).
    """
    h, w = truth.shape
    marked = 0
    cleared = 0
    for k in range(n_rays):
        a = yaw - 0.5 * hfov + hfov * (k + 0.5) / n_rays
        dx, dy = math.cos(a), math.sin(a)
        t = 0.0
        while t < max_range:
            c = int(math.floor(x0 + dx * t))
            r = int(math.floor(y0 + dy * t))
            if r < 0 or r >= h or c < 0 or c >= w:
                break
            sensed[r, c] = True
            if truth[r, c]:
                if not belief[r, c]:
                    belief[r, c] = True
                    if marked < out_rows.size:
                        out_rows[marked] = r
                        out_cols[marked] = c
                    marked += 1
                break
            if belief[r, c]:
                belief[r, c] = False
                cleared += 1
            t += 0.5
    return marked, cleared


class Costmap:
    """Per-env occupancy the teacher believes: its instance's map plus camera observations."""

    def __init__(
        self, num_envs: int, grid_shape: tuple[int, int], hfov_deg: float, max_range: float, rays: int
    ):
        self.grids = torch.ones(num_envs, *grid_shape, dtype=torch.bool)
        """(N, H, W) believed occupancy (outside an instance's own grid: occupied)."""
        self.maps: list[OccupancyMap | None] = [None] * num_envs
        """Each env's believed map with its SDF as of its last plan (None: not yet built)."""
        self.dirty = np.zeros(num_envs, dtype=bool)
        """The grid changed since ``maps`` was built."""
        self.sensed = np.zeros((num_envs, *grid_shape), dtype=bool)
        """(N, H, W) cells the robot has seen itself this episode (camera rays, proximity ring)."""
        self.hfov = math.radians(hfov_deg)
        self.max_range = max_range
        self.rays = rays
        self._rows = np.zeros(4096, dtype=np.int64)
        self._cols = np.zeros(4096, dtype=np.int64)

    def reset(self, i: int, omap: OccupancyMap) -> None:
        """Env ``i`` starts over from the building's map ``omap``."""
        h, w = omap.shape
        self.grids[i] = True
        self.grids[i, :h, :w] = torch.from_numpy(omap.occupied)
        self.maps[i] = omap
        self.dirty[i] = False
        self.sensed[i] = False

    def observe(self, i: int, truth: OccupancyMap, camera_xy: np.ndarray, yaw: float) -> np.ndarray:
        """Scan the true world from the camera; world (K, 2) centres of newly seen obstacle cells."""
        h, w = truth.shape
        grid = self.grids[i, :h, :w].numpy()
        res = truth.resolution
        x0 = (camera_xy[0] - truth.origin[0]) / res
        y0 = (camera_xy[1] - truth.origin[1]) / res
        marked, cleared = scan_kernel(
            truth.occupied,
            grid,
            x0,
            y0,
            yaw,
            self.hfov,
            self.max_range / res,
            self.rays,
            self._rows,
            self._cols,
            self.sensed[i, :h, :w],
        )
        if marked or cleared:
            self.dirty[i] = True
        k = min(marked, self._rows.size)
        return truth.cell_to_world(self._rows[:k], self._cols[:k])

    def sense_near(self, i: int, truth: OccupancyMap, xy: np.ndarray, radius: float) -> np.ndarray:
        """Copy the true cells within ``radius`` of the robot's centre (its proximity ring).

        Returns the world (K, 2) centres of obstacle cells it newly marks (like ``observe``).

        The camera never sees the ground under and beside the robot; without this a map
        object drawn where the robot stands (a misplaced one) pins it in place, and it could
        back or turn into something the map misses.
        """
        res = truth.resolution
        (r,), (c,) = truth.world_to_cell(np.asarray(xy[:2], dtype=np.float64)[None])
        k = int(np.ceil(radius / res))
        h, w = truth.shape
        r0, r1, c0, c1 = max(0, r - k), min(h, r + k + 1), max(0, c - k), min(w, c + k + 1)
        if r1 <= r0 or c1 <= c0:
            return np.zeros((0, 2))
        rr, cc = np.mgrid[r0:r1, c0:c1]
        disc = (rr - r) ** 2 + (cc - c) ** 2 <= k * k
        grid = self.grids[i, :h, :w].numpy()
        window, seen = grid[r0:r1, c0:c1], truth.occupied[r0:r1, c0:c1]
        self.sensed[i, r0:r1, c0:c1] |= disc
        new = disc & seen & ~window
        if (window[disc] != seen[disc]).any():
            window[disc] = seen[disc]
            self.dirty[i] = True
        nr, nc = np.nonzero(new)
        return truth.cell_to_world(nr + r0, nc + c0)

    def current(self, i: int, template: OccupancyMap) -> OccupancyMap:
        """Env ``i``'s believed map with an up-to-date SDF (recomputed only if it changed)."""
        cached = self.maps[i]
        if cached is not None and not self.dirty[i]:
            return cached
        h, w = template.shape
        occ = self.grids[i, :h, :w].numpy().copy()
        omap = OccupancyMap(
            occ, signed_distance(occ, template.resolution), template.origin, template.resolution
        )
        self.maps[i] = omap
        self.dirty[i] = False
        return omap

    def optimistic_cost(self, i: int, template: OccupancyMap, inflation: float, penalty: float) -> np.ndarray:
        """A* costs where only obstacles the robot has sensed are walls; the map's others cost ``penalty``.

        The recovery when the believed map leaves no path (a map object drawn across a
        doorway or on the goal): the plan crosses as few unconfirmed map cells as it can,
        and the camera confirms or clears them as the robot turns that way.
        """
        h, w = template.shape
        belief = self.grids[i, :h, :w].numpy()
        confirmed = belief & self.sensed[i, :h, :w]
        cost = cost_map(
            OccupancyMap(confirmed, signed_distance(confirmed, template.resolution), template.origin,
                         template.resolution),
            inflation,
        )  # fmt: skip
        believed = self.current(i, template)
        return np.where(believed.sdf < inflation, cost + penalty, cost)
