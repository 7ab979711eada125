"""Global route planning: batched A* paths on per-instance maps, followed as robots move.

``RoutePlanner`` is the global planner of the design's hierarchical stack (§6). It knows
maps and poses, not an env: given one ``OccupancyMap`` per scene instance (the planner
map, which may differ from the world, see ``compass.sim.mapping``), it plans for each robot
when its episode starts, its goal changes or it strays from its path, tracks how far along
the path each robot is, and turns the rest of the path into the policy's route segments
(``compass.sim.route.path_segments``, shared with the deployment runtime). The simulator
uses it for ``SimCfg.route = "planned"`` / ``"oracle"``; the teacher uses the same class
with its own costmap (the map plus what its camera has seen).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from compass.interface import ROUTE_SEGMENTS, SEGMENT_LENGTH_M
from compass.sim.astar import cost_map, plan_path
from compass.sim.occupancy import OccupancyMap
from compass.sim.route import advance, path_segments


class RoutePlanner:
    """A* routes for ``num_envs`` robots on per-instance planner maps."""

    def __init__(self, num_envs: int, inflation: float, replan_deviation: float = 0.6):
        self.num_envs = num_envs
        self.inflation = inflation
        """Clearance (m) a path keeps from obstacles: the robot's traversal radius + margin."""
        self.replan_deviation = replan_deviation
        """Replan when the robot is further than this from its path, m."""
        self.paths: list[np.ndarray | None] = [None] * num_envs
        """World (K, 2) waypoints of each env's current path, start to goal."""
        self.progress = np.zeros(num_envs, dtype=np.int64)
        """Index of each robot's nearest path point (never moves backwards)."""
        self.maps: list[OccupancyMap] = []
        self.costs: list[np.ndarray] = []
        self._goal_seen = np.full((num_envs, 2), np.nan)
        self.plans = 0
        """A* searches run so far."""
        self.plan_failures = 0
        """Plans that found no path (the straight line is used instead)."""
        self.failed = np.zeros(num_envs, dtype=bool)
        """Each env's current path is such a straight line (its last plan found no path)."""

    def set_maps(self, maps: Sequence[OccupancyMap]) -> None:
        """New planner maps, one per scene instance; forgets every path."""
        self.maps = list(maps)
        self.costs = [cost_map(m, self.inflation) for m in self.maps]
        self.paths = [None] * self.num_envs

    def plan(
        self,
        i: int,
        start: np.ndarray,
        goal: np.ndarray,
        instance: int,
        omap: OccupancyMap | None = None,
        cost: np.ndarray | None = None,
    ) -> np.ndarray:
        """Plan env ``i`` from ``start`` to ``goal`` on its instance's map (or on ``omap``/``cost``)."""
        start = np.asarray(start[:2], dtype=np.float64)
        goal = np.asarray(goal[:2], dtype=np.float64)
        if omap is None:
            omap, cost = self.maps[instance], self.costs[instance]
        elif cost is None:
            cost = cost_map(omap, self.inflation)
        self.plans += 1
        found = plan_path(omap, cost, start, goal)
        if found is None:
            self.plan_failures += 1
        path = np.stack([start, goal]) if found is None else found
        self.set_path(i, path, goal)
        self.failed[i] = found is None
        return path

    def set_path(self, i: int, path: np.ndarray, goal: np.ndarray | None = None) -> None:
        """Give env ``i`` a path planned elsewhere (progress restarts at its first point)."""
        self.paths[i] = path
        self.failed[i] = False
        self.progress[i] = 0
        self._goal_seen[i] = path[-1] if goal is None else goal[:2]

    def needs_plan(self, i: int, goal: np.ndarray, fresh: bool) -> bool:
        """Whether env ``i`` has no path for ``goal`` yet (none, a new episode, or a new goal)."""
        if self.paths[i] is None or bool(fresh):
            return True
        # np.allclose's rule (rtol 1e-5, atol 1e-8) on two floats, without its 0.2 ms per call
        seen = self._goal_seen[i]
        return not all(
            abs(float(g) - float(s)) <= 1e-8 + 1e-5 * abs(float(s))
            for g, s in zip(goal[:2], seen, strict=True)
        )

    def strayed(self, i: int, pose: np.ndarray) -> bool:
        """Advance env ``i``'s progress to ``pose``; whether it is too far from its path."""
        path = self.paths[i]
        assert path is not None
        j = advance(path, int(self.progress[i]), pose)
        self.progress[i] = j
        return bool(np.linalg.norm(path[j] - pose[:2]) > self.replan_deviation)

    def update(
        self, pose: np.ndarray, goal: np.ndarray, instance: np.ndarray, fresh: np.ndarray
    ) -> list[int]:
        """Plan for envs whose episode is ``fresh``, whose goal changed or that strayed; returns them."""
        planned = []
        for i in range(self.num_envs):
            if self.needs_plan(i, goal[i], fresh[i]) or self.strayed(i, pose[i]):
                self.plan(i, pose[i], goal[i], int(instance[i]))
                planned.append(i)
        return planned

    def route(
        self,
        pose: np.ndarray,
        segments: int = ROUTE_SEGMENTS,
        seg_length: float = SEGMENT_LENGTH_M,
        env_ids: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rest of each path as (K, S, 4) robot-frame segments and a (K, S) mask.

        ``pose`` holds every env's pose (N, 3); ``env_ids`` picks the rows (default: all).
        """
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        route = np.zeros((len(ids), segments, 4), dtype=np.float32)
        mask = np.zeros((len(ids), segments), dtype=bool)
        for row, i in enumerate(ids):
            path = self.paths[i]
            if path is not None:
                route[row], mask[row] = path_segments(
                    path, int(self.progress[i]), pose[i], segments, seg_length
                )
        return route, mask
