"""Global route planning: A* paths per env, followed as the robot moves.

``RoutePlanner`` is the planning half of the teacher and the "hierarchical stack" of the
design (§6): it plans on the embodiment's own inflated grid when an episode starts (or
its goal changes, or the robot strays from the path), tracks how far along the path each
robot is, and turns the rest of the path into a route like the simulator's straight one
(robot-frame 1 m segments). The simulator uses it for ``SimCfg.route = "planned"``; the
teacher uses it to know where to drive.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from compass.sim.occupancy import traversal_radius
from compass.teacher.astar import cost_map, plan_path

if TYPE_CHECKING:
    from compass.sim.env import NavVecEnv


class RoutePlanner:
    """Batched A* planner over a ``NavVecEnv``'s scene instances (privileged map and pose)."""

    def __init__(self, env: NavVecEnv, inflation_margin: float = 0.05, replan_deviation: float = 0.6):
        self.env = env
        self.inflation = traversal_radius(env.embodiment, inflation_margin)
        """Clearance (m) the path keeps from obstacles: the robot's traversal radius + margin."""
        self.replan_deviation = replan_deviation
        """Replan when the robot is further than this from its path, m."""
        n = env.num_envs
        self.paths: list[np.ndarray | None] = [None] * n
        """World (K, 2) waypoints of each env's current path, start to goal."""
        self.progress = np.zeros(n, dtype=np.int64)
        """Index of each robot's nearest path point (never moves backwards)."""
        self._goal_seen = np.full((n, 2), np.nan)
        self._pool_id = -1
        self._costs: list[np.ndarray] = []
        self.plan_failures = 0
        """Plans that found no path (the straight line is used instead)."""

    def _refresh_maps(self) -> None:
        if id(self.env.instances) != self._pool_id:
            self._costs = [cost_map(inst.omap, self.inflation) for inst in self.env.instances]
            self._pool_id = id(self.env.instances)
            self.paths = [None] * self.env.num_envs

    def _plan(self, i: int) -> None:
        env = self.env
        k = int(env.instance[i])
        start = env.pose[i, :2].numpy().astype(np.float64)
        goal = env.goal[i, :2].numpy().astype(np.float64)
        path = plan_path(env.instances[k].omap, self._costs[k], start, goal)
        if path is None:
            self.plan_failures += 1
            path = np.stack([start, goal])
        self.paths[i] = path
        self.progress[i] = 0
        self._goal_seen[i] = goal

    def _advance(self, i: int, xy: np.ndarray) -> int:
        """Index of the nearest path point at or after the current progress."""
        path = self.paths[i]
        assert path is not None
        j0 = int(self.progress[i])
        window = path[j0 : j0 + 60]
        j = j0 + int(np.argmin(np.linalg.norm(window - xy, axis=1)))
        self.progress[i] = j
        return j

    def update(self) -> None:
        """Plan for envs whose episode is new or goal changed, or that strayed from the path."""
        self._refresh_maps()
        env = self.env
        goals = env.goal[:, :2].numpy()
        poses = env.pose[:, :2].numpy()
        fresh = (env.step_count == 0).numpy()
        for i in range(env.num_envs):
            path = self.paths[i]
            if path is None or fresh[i] or not np.allclose(goals[i], self._goal_seen[i]):
                self._plan(i)
                continue
            j = self._advance(i, poses[i])
            if np.linalg.norm(path[j] - poses[i]) > self.replan_deviation:
                self._plan(i)

    def route(
        self, segments: int = 10, seg_length: float = 1.0, env_ids: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The rest of each path as (K, S, 4) robot-frame segments and a (K, S) mask.

        Like the straight route: segments of ``seg_length`` from the robot along the path
        (the last one shorter), zero-padded; a path longer than ``segments`` is cut.
        """
        env = self.env
        ids = np.arange(env.num_envs) if env_ids is None else env_ids.numpy()
        pose = env.pose.numpy().astype(np.float64)
        route = np.zeros((len(ids), segments, 4), dtype=np.float32)
        mask = np.zeros((len(ids), segments), dtype=bool)
        for row, i in enumerate(ids):
            path = self.paths[i]
            if path is None:
                continue
            j = int(self.progress[i])
            pts = resample(np.concatenate([pose[i : i + 1, :2], path[j + 1 :]]), seg_length, keep_end=True)
            local = to_robot_frame(pts, pose[i])
            k = min(segments, len(local) - 1)
            route[row, :k, :2], route[row, :k, 2:] = local[:k], local[1 : k + 1]
            mask[row, :k] = True
        return torch.from_numpy(route), torch.from_numpy(mask)


def resample(points: np.ndarray, spacing: float, keep_end: bool = False) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (the first point included)."""
    if len(points) < 2:
        return points.copy()
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    stations = np.arange(0.0, arc[-1] + 1e-9, spacing)
    if keep_end and arc[-1] - stations[-1] > 1e-6:
        stations = np.append(stations, arc[-1])
    return np.stack([np.interp(stations, arc, points[:, 0]), np.interp(stations, arc, points[:, 1])], 1)


def to_robot_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (K, 2) in the frame of ``pose`` = (x, y, yaw)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = points - pose[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)
