"""The teacher: A* on the building's map, a costmap from its camera, a regulated pure pursuit.

``Teacher`` drives the task a real robot has: it plans on the building's map (which misses
or misplaces movable objects, ``SceneInstance.map``) with the embodiment's inflated grid,
and sees the true world only inside its camera's horizontal field of view and depth range
(``compass.teacher.costmap``). When the camera shows an obstacle on its path it replans on
what it now believes; it also replans when an episode starts or the robot strays from its
path. It reads its own pose and goal (odometry), and returns (vx, vy, wz) commands for all
envs. Speed is regulated by path curvature, obstacle proximity and distance to the goal
(a gentle constant-deceleration stop), and clipped to the embodiment's limits; a safety
filter rejects commands its believed map says would collide.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from compass.interface import ROUTE_SEGMENTS, SEGMENT_LENGTH_M
from compass.sim.env import NavVecEnv
from compass.sim.locomotion import integrate_pose
from compass.sim.occupancy import OccupancyMap, traversal_radius
from compass.sim.planner import RoutePlanner
from compass.sim.route import resample, to_robot_frame
from compass.teacher.costmap import Costmap


@dataclass(frozen=True)
class TeacherCfg:
    """Planner and path-follower parameters."""

    max_speed: float = 1.2
    """Cruise speed, m/s (clipped to the embodiment's limit)."""
    max_yaw_rate: float = 1.2
    decel: float = 0.7
    """Planned deceleration towards the goal, m/s^2."""
    lookahead_min: float = 0.5
    lookahead_max: float = 1.4
    lookahead_gain: float = 0.6
    """Lookahead = min + gain * |v| metres, capped at max."""
    curvature_gain: float = 1.2
    """Speed is divided by (1 + gain * |curvature|)."""
    rotate_threshold: float = 0.9
    """Heading error (rad) above which the robot turns in place."""
    slow_distance: float = 0.7
    """Below this clearance (m beyond the footprint), speed is scaled down to 40%."""
    stop_radius: float = 0.2
    """Within this distance of the goal the teacher commands a stop."""
    inflation_margin: float = 0.05
    """Extra inflation beyond the footprint's traversal radius, m (the env's own margin)."""
    safety_horizon: int = 6
    """Steps (0.1 s) a command is simulated ahead to check it is collision-free."""
    replan_deviation: float = 0.6
    """Replan when the robot is further than this from its path, m."""
    path_spacing: float = 0.5
    """Spacing of the ``path_ahead`` points, m."""
    sensor_range: float = 20.0
    """How far the camera sees obstacles, m (the camera's depth range)."""
    sensor_rays: int = 192
    """Rays of the costmap scan across the camera's horizontal field of view."""
    proximity_range: float = 0.3
    """Beyond its footprint's circumscribed radius, how far the robot senses all round (bumpers,
    proximity sensors); everything else it knows of the world comes from the map and camera."""
    recovery_penalty: float = 25.0
    """When the believed map leaves no path, the cost of crossing one cell the map says is
    occupied but the robot has not sensed (the optimistic recovery plan)."""
    recovery_replan_steps: int = 5
    """While on a recovery plan, replan this often (steps) as the camera corrects the map."""
    oracle_map: bool = False
    """Plan on the true map and ignore the camera (the privileged teacher of the paper's task)."""


class Teacher:
    """Batched classical controller over a ``NavVecEnv`` (privileged access)."""

    def __init__(self, env: NavVecEnv, cfg: TeacherCfg | None = None):
        self.env = env
        self.cfg = cfg or TeacherCfg()
        self.inflation = traversal_radius(env.embodiment, self.cfg.inflation_margin)
        self.planner = RoutePlanner(env.num_envs, self.inflation, self.cfg.replan_deviation)
        self.costmap = Costmap(
            env.num_envs, env.grid_shape, env.cfg.camera.hfov_deg, self.cfg.sensor_range, self.cfg.sensor_rays
        )
        self._pool_id = -1
        self.replans = np.zeros(env.num_envs, dtype=np.int64)
        """Plans made because the camera showed an obstacle on the path, per env (cumulative)."""
        self.recovering = np.zeros(env.num_envs, dtype=bool)
        """Env follows an optimistic recovery plan (its believed map had no path)."""
        self._recovered_at = np.zeros(env.num_envs, dtype=np.int64)

    # ------------------------------------------------------------------ planning
    @property
    def paths(self) -> list[np.ndarray | None]:
        """Each env's current A* path (world waypoints)."""
        return self.planner.paths

    @property
    def plan_failures(self) -> int:
        """Plans that found no path."""
        return self.planner.plan_failures

    def _map(self, i: int) -> OccupancyMap:
        """The map env ``i`` plans on before its camera corrects it."""
        inst = self.env.instances[int(self.env.instance[i])]
        return inst.omap if self.cfg.oracle_map else inst.map

    def _start_episode(self, i: int, pose: np.ndarray, goal: np.ndarray) -> None:
        """Plan a new episode on the map (the env's own plan if it is the same plan)."""
        env = self.env
        omap = self._map(i) if self.cfg.oracle_map else self.costmap.current(i, self._map(i))
        shared = (
            not self.costmap.dirty[i]
            and omap is self._map(i)
            and env.planner is not None
            and env.cfg.route == ("oracle" if self.cfg.oracle_map else "planned")
            and abs(env.planner.inflation - self.inflation) < 1e-9
            and env.planner.paths[i] is not None
            and not env.planner.failed[i]
            and int(env.planner.progress[i]) == 0
            and env.step_count[i] == 0
        )
        if shared:
            assert env.planner is not None
            path = env.planner.paths[i]
            assert path is not None
            self.planner.set_path(i, path, goal)
            self.recovering[i] = False
        else:
            self._plan_or_recover(i, pose, goal, omap)

    def update_plans(self) -> None:
        """Plan for new episodes, look with the camera, replan where the path is blocked or left."""
        env = self.env
        pose = env.pose.numpy().astype(np.float64)
        goal = env.goal.numpy().astype(np.float64)
        fresh = (env.step_count == 0).numpy()
        cam_x, cam_y = self._camera_xy(pose)
        for i in range(env.num_envs):
            if env.parked[i]:
                continue
            replan = False
            if self.planner.needs_plan(i, goal[i], fresh[i]):
                self.costmap.reset(i, self._map(i))
                if not self.cfg.oracle_map:
                    self._sense_near(i, pose[i])
                self._start_episode(i, pose[i], goal[i])
                near = np.zeros((0, 2))
            else:
                near = np.zeros((0, 2)) if self.cfg.oracle_map else self._sense_near(i, pose[i])
                replan = self.planner.strayed(i, pose[i])
                if (
                    self.recovering[i]
                    and int(env.step_count[i]) - self._recovered_at[i] >= self.cfg.recovery_replan_steps
                ):
                    replan = True
            if not self.cfg.oracle_map:
                truth = env.instances[int(env.instance[i])].omap
                seen = self.costmap.observe(i, truth, np.array([cam_x[i], cam_y[i]]), float(pose[i, 2]))
                seen = np.concatenate([near, seen]) if len(near) else seen
                if len(seen) and self._on_path(i, seen):
                    replan = True
                    self.replans[i] += 1
            if replan:
                omap = self.costmap.current(i, self._map(i)) if not self.cfg.oracle_map else self._map(i)
                self._plan_or_recover(i, pose[i], goal[i], omap)

    def _sense_near(self, i: int, pose: np.ndarray) -> np.ndarray:
        """What the proximity ring newly shows: world (K, 2) obstacle cells."""
        truth = self.env.instances[int(self.env.instance[i])].omap
        radius = self.env.embodiment.footprint.circumscribed_radius + self.cfg.proximity_range
        return self.costmap.sense_near(i, truth, pose, radius)

    def _plan_or_recover(self, i: int, pose: np.ndarray, goal: np.ndarray, omap: OccupancyMap) -> None:
        """Plan on ``omap``; if it leaves no path, plan optimistically and keep replanning.

        The recovery plan treats the map's obstacles that the robot has not sensed itself
        as passable at a cost (``recovery_penalty`` a cell): a misplaced map object across a
        doorway or on the goal. Following it, the camera clears or confirms them; every
        ``recovery_replan_steps`` the teacher tries a normal plan again.
        """
        self.planner.plan(i, pose, goal, 0, omap)
        self.recovering[i] = bool(self.planner.failed[i]) and not self.cfg.oracle_map
        if self.recovering[i]:
            template = self._map(i)
            cost = self.costmap.optimistic_cost(i, template, self.inflation, self.cfg.recovery_penalty)
            self.planner.plan(i, pose, goal, 0, template, cost)
            self._recovered_at[i] = int(self.env.step_count[i])

    def _camera_xy(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        fwd = self.env.embodiment.camera.forward
        return pose[:, 0] + fwd * np.cos(pose[:, 2]), pose[:, 1] + fwd * np.sin(pose[:, 2])

    def _on_path(self, i: int, cells: np.ndarray) -> bool:
        """Whether obstacle cells (K, 2) lie within the inflated clearance of env i's remaining path."""
        path = self.paths[i]
        assert path is not None
        rest = path[int(self.planner.progress[i]) :: 2]
        near = self.inflation + 0.5 * self.env.cfg.occupancy_resolution
        lo, hi = rest.min(0) - near, rest.max(0) + near
        cells = cells[((cells >= lo) & (cells <= hi)).all(1)]
        if not len(cells):
            return False
        d = np.linalg.norm(cells[:, None, :] - rest[None, :, :], axis=2)
        return bool(d.min() < near)

    # ------------------------------------------------------------------ control
    def act(self) -> torch.Tensor:
        """Commands (N, 3) for the current state of every env."""
        self.update_plans()
        env, cfg = self.env, self.cfg
        lim = env.embodiment.limits
        v_cap = min(cfg.max_speed, lim.vx_max)
        w_cap = min(cfg.max_yaw_rate, lim.wz_max)
        pose = env.pose.numpy().astype(np.float64)
        speed = env.loco.velocity[:, 0].numpy()
        out = np.zeros((env.num_envs, 3), dtype=np.float32)
        for i in range(env.num_envs):
            path = self.paths[i]
            assert path is not None
            x, y, yaw = pose[i]
            j = int(self.planner.progress[i])
            look = min(cfg.lookahead_min + cfg.lookahead_gain * abs(speed[i]), cfg.lookahead_max)
            d = np.linalg.norm(path[j:] - pose[i, :2], axis=1)
            ahead = np.nonzero(d >= look)[0]
            target = path[j + ahead[0]] if ahead.size else path[-1]
            dx, dy = target[0] - x, target[1] - y
            c, s = np.cos(yaw), np.sin(yaw)
            tx, ty = c * dx + s * dy, -s * dx + c * dy
            alpha = np.arctan2(ty, tx)
            dist_goal = float(np.linalg.norm(path[-1] - pose[i, :2]))
            if dist_goal < cfg.stop_radius:
                continue
            if abs(alpha) > cfg.rotate_threshold:
                out[i, 2] = np.sign(alpha) * w_cap * 0.8
                continue
            kappa = 2.0 * ty / max(tx * tx + ty * ty, 1e-6)
            v = v_cap / (1.0 + cfg.curvature_gain * abs(kappa))
            clearance = float(self._believed(i).distance(pose[i : i + 1, :2])[0])
            margin = clearance - self.inflation
            v *= float(np.clip(0.4 + 0.6 * margin / cfg.slow_distance, 0.4, 1.0))
            v = min(v, float(np.sqrt(2.0 * cfg.decel * max(dist_goal - cfg.stop_radius, 0.0))))
            out[i, 0] = v
            out[i, 2] = float(np.clip(v * kappa, -w_cap, w_cap))
            if v < 0.15:  # close to the goal or squeezed: keep turning towards the target
                out[i, 2] = float(np.clip(1.5 * alpha, -w_cap, w_cap))
        return self.safety_filter(torch.from_numpy(out))

    def _believed(self, i: int) -> OccupancyMap:
        """Env i's believed map as of its last plan (the true map for an oracle teacher)."""
        if self.cfg.oracle_map:
            return self._map(i)
        omap = self.costmap.maps[i]
        return omap if omap is not None else self._map(i)

    def safety_filter(self, command: torch.Tensor) -> torch.Tensor:
        """Replace commands whose simulated next ``safety_horizon`` steps collide on the believed map.

        Tries, in order: the command, half its speed, turning in place either way, backing
        up slowly, stopping. The next step is checked at the simulator's substeps.
        """
        env = self.env
        v, w = command[:, 0:1], command[:, 2:3]
        zero = torch.zeros_like(v)
        turn = torch.where(w.abs() > 0.05, w.sign(), torch.ones_like(w)) * 0.8
        candidates = [
            command,
            torch.cat([0.5 * v, command[:, 1:2], w], 1),
            torch.cat([zero, zero, turn], 1),
            torch.cat([zero, zero, -turn], 1),
            torch.cat([zero - 0.2, zero, zero], 1),
        ]
        chosen = torch.zeros_like(command)
        open_ = torch.ones(env.num_envs, dtype=torch.bool)
        max_step = env.loco.max_step
        grids = None if self.cfg.oracle_map else self.costmap.grids
        sub = env.cfg.substeps
        for cand in candidates:
            if not open_.any():
                break
            pose, vel = env.pose.clone(), env.loco.velocity.clone()
            hit = torch.zeros(env.num_envs, dtype=torch.bool)
            for k in range(self.cfg.safety_horizon):
                vel = vel + torch.maximum(torch.minimum(cand - vel, max_step), -max_step)
                parts = sub if k == 0 else 1  # the next step at the simulator's collision substeps
                for _ in range(parts):
                    pose = integrate_pose(pose, vel, env.cfg.dt / parts)
                    hit |= env.collides(pose, env.instance, grids)
            take = open_ & ~hit
            chosen[take] = cand[take]
            open_ &= hit
        return chosen

    # ------------------------------------------------------------------ labels
    def path_ahead(self, num_points: int = 5) -> torch.Tensor:
        """(N, num_points, 2) next path points every ``path_spacing`` m, robot frame."""
        env = self.env
        pose = env.pose.numpy().astype(np.float64)
        out = np.zeros((env.num_envs, num_points, 2), dtype=np.float32)
        for i in range(env.num_envs):
            path = self.paths[i]
            if path is None:
                continue
            j = int(self.planner.progress[i])
            pts = resample(np.concatenate([pose[i : i + 1, :2], path[j + 1 :]]), self.cfg.path_spacing)
            pts = pts[1 : num_points + 1]
            if len(pts) < num_points:
                pad = pts[-1:] if len(pts) else pose[i : i + 1, :2]
                pts = np.concatenate([pts, np.repeat(pad, num_points - len(pts), 0)])
            out[i] = to_robot_frame(pts, pose[i])
        return torch.from_numpy(out)

    def planned_route(
        self, segments: int = ROUTE_SEGMENTS, seg_length: float = SEGMENT_LENGTH_M
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The teacher's own path as a route like the env's: (N, S, 4) robot-frame segments, (N, S) mask."""
        route, mask = self.planner.route(self.env.pose.numpy().astype(np.float64), segments, seg_length)
        return torch.from_numpy(route), torch.from_numpy(mask)

    def with_planned_route(self, obs: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """``obs`` with this teacher's route in place of the env's, its plans updated first.

        What a global planner that replans on its costmap (Nav2's with an obstacle layer)
        hands a policy: the stale map plus what the camera has seen. ``obs`` must be the
        env's current observation (the plans follow the env's poses).
        """
        self.update_plans()
        out = dict(obs)
        out["route"], out["route_mask"] = self.planned_route()
        return out
