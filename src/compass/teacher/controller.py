"""The teacher: A* on the building's map plus what it has sensed, and a regulated pure pursuit.

``Teacher`` drives the task a real robot has: it plans on the building's map (which misses
or misplaces movable objects, ``SceneInstance.map``) with the embodiment's inflated grid,
corrected by what its depth camera and proximity ring sense (``compass.sim.replanner``:
the simulator's replanning route, Nav2's global planner). On the default task
(``SimCfg.route = "replanned"``) it drives on the env's own planner, so its path and the
policy's route are one path; on another route kind it keeps a planner of the same class.
It reads its own pose and goal (odometry), and returns (vx, vy, wz) commands for all
envs. Speed is regulated by path curvature, obstacle proximity and distance to the goal
(a gentle constant-deceleration stop), and clipped to the embodiment's limits; a safety
filter rejects commands its believed map says would collide.

``RouteFollower`` is the blind reference: the same pursuit on the route the policy sees,
with no camera and no costmap of its own (the planner's own share of a score).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from compass.sim.embodiments import VelocityLimits
from compass.sim.env import NavVecEnv
from compass.sim.occupancy import OccupancyMap, traversal_radius
from compass.sim.planner import RoutePlanner
from compass.sim.replanner import ReplanningPlanner
from compass.sim.route import resample, to_robot_frame
from compass.sim.safety import Plan, candidates, first_safe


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
    path_spacing: float = 0.5
    """Spacing of the ``path_ahead`` points, m."""
    oracle_map: bool = False
    """Plan on the true map and ignore the camera (the privileged teacher of the paper's task)."""


def pursuit(
    cfg: TeacherCfg, tx: float, ty: float, dist_goal: float, v_cap: float, w_cap: float, slow: float = 1.0
) -> tuple[float, float]:
    """Regulated pure pursuit towards the robot-frame target (tx, ty): (vx, wz).

    Turns in place above ``rotate_threshold``; otherwise the speed falls with curvature,
    ``slow`` (a clearance factor in [0.4, 1]) and a constant-deceleration stop at the goal.
    """
    if dist_goal < cfg.stop_radius:
        return 0.0, 0.0
    alpha = float(np.arctan2(ty, tx))
    if abs(alpha) > cfg.rotate_threshold:
        return 0.0, float(np.sign(alpha) * w_cap * 0.8)
    kappa = 2.0 * ty / max(tx * tx + ty * ty, 1e-6)
    v = v_cap / (1.0 + cfg.curvature_gain * abs(kappa)) * slow
    v = min(v, float(np.sqrt(2.0 * cfg.decel * max(dist_goal - cfg.stop_radius, 0.0))))
    w = float(np.clip(v * kappa, -w_cap, w_cap))
    if v < 0.15:  # close to the goal or squeezed: keep turning towards the target
        w = float(np.clip(1.5 * alpha, -w_cap, w_cap))
    return v, w


class Teacher:
    """Batched classical controller over a ``NavVecEnv`` (privileged access)."""

    def __init__(self, env: NavVecEnv, cfg: TeacherCfg | None = None):
        self.env = env
        self.cfg = cfg or TeacherCfg()
        self.inflation = traversal_radius(env.embodiment, self.cfg.inflation_margin)
        self.planner: RoutePlanner = self._planner()
        self._pool: object = None

    def _planner(self) -> RoutePlanner:
        """The env's replanning planner on the default task, otherwise one of its own."""
        env = self.env
        if self.cfg.oracle_map:
            return RoutePlanner(env.num_envs, self.inflation)
        own = env.planner
        if isinstance(own, ReplanningPlanner) and abs(own.inflation - self.inflation) < 1e-9:
            return own
        return env.make_replanner(self.inflation)

    # ------------------------------------------------------------------ planning
    @property
    def shares_env_planner(self) -> bool:
        """Whether the teacher drives on the env's own planner (the default task)."""
        return self.planner is self.env.planner

    @property
    def paths(self) -> list[np.ndarray | None]:
        """Each env's current A* path (world waypoints)."""
        return self.planner.paths

    @property
    def plan_failures(self) -> int:
        """Plans that found no path."""
        return self.planner.plan_failures

    @property
    def replans(self) -> np.ndarray:
        """Plans after the first one in each env's current episode (0 for an oracle teacher)."""
        if isinstance(self.planner, ReplanningPlanner):
            return self.planner.replans
        return np.zeros(self.env.num_envs, dtype=np.int64)

    def update_plans(self) -> None:
        """Plan for new episodes, sense, replan where the path is blocked or left.

        On the env's own planner this was done when the env made its observation.
        """
        if self.shares_env_planner:
            return
        env = self.env
        if self._pool is not env.pool:  # a new scene pool: new maps
            self._pool = env.pool
            truths = [inst.omap for inst in env.instances]
            if isinstance(self.planner, ReplanningPlanner):
                self.planner.set_maps([inst.map for inst in env.instances], truths)
            else:
                self.planner.set_maps(truths)
        pose = env.pose.numpy().astype(np.float64)
        goal = env.goal.numpy().astype(np.float64)
        instance = env.instance.numpy()
        fresh = (env.step_count == 0).numpy()
        if isinstance(self.planner, ReplanningPlanner):
            active = (~env.parked).numpy()
            self.planner.update(pose, goal, instance, fresh, env.step_count.numpy(), active, env.sensing)
        else:
            self.planner.update(pose, goal, instance, fresh)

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
            dist_goal = float(np.linalg.norm(path[-1] - pose[i, :2]))
            clearance = float(self._believed(i).distance(pose[i : i + 1, :2])[0])
            slow = float(np.clip(0.4 + 0.6 * (clearance - self.inflation) / cfg.slow_distance, 0.4, 1.0))
            out[i, 0], out[i, 2] = pursuit(cfg, tx, ty, dist_goal, v_cap, w_cap, slow)
        return self.safety_filter(torch.from_numpy(out))

    def _believed(self, i: int) -> OccupancyMap:
        """Env i's believed map as of its last plan (the true map for an oracle teacher)."""
        if isinstance(self.planner, ReplanningPlanner):
            return self.planner.believed(i)
        return self.env.instances[int(self.env.instance[i])].omap

    def safety_filter(self, command: torch.Tensor) -> torch.Tensor:
        """Replace commands whose simulated next ``safety_horizon`` steps collide on the believed map.

        ``compass.sim.safety.first_safe`` with the teacher's own simpler model of the robot
        (acceleration limits only, no lag, delay or falls) and no braking candidate: the
        command, half its speed, turning in place either way, backing up slowly, stopping.
        """
        env = self.env
        grids = self.planner.costmap.grids if isinstance(self.planner, ReplanningPlanner) else None
        instance = env.instance

        def collides(pose: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
            return env.collides(pose, instance[rows], grids, None if grids is None else rows)

        chosen, _ = first_safe(
            self._accel_rollout,
            env.pose,
            candidates(command, None),
            collides,
            self.cfg.safety_horizon,
            env.cfg.substeps,
            env.cfg.dt,
            None,
        )
        return chosen

    def _accel_rollout(
        self, plan: Plan, steps: int, rows: torch.Tensor
    ) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """The teacher's model of the robot: its velocity moves towards the command within the acceleration limits."""
        velocity = self.env.loco.velocity[rows].clone()
        max_step = self.env.loco.max_step
        never = torch.zeros(rows.numel(), dtype=torch.bool)
        for _ in range(steps):
            given = plan(velocity, rows)
            velocity = velocity + torch.maximum(torch.minimum(given - velocity, max_step), -max_step)
            yield given, velocity, never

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


class RouteFollower:
    """The blind route follower: regulated pure pursuit on the route the policy sees.

    It reads only ``route``, ``route_mask`` and ``speed`` (no camera, no costmap, no safety
    filter): on the default task it follows the replanned route, so its score is what the
    planner alone gives, and a camera policy's margin over it is what the camera adds.
    """

    def __init__(self, env: NavVecEnv, cfg: TeacherCfg | None = None):
        self.cfg = cfg or TeacherCfg()
        self.v_cap, self.w_cap = follower_caps(env.embodiment.limits, self.cfg)

    def reset(self, mask: torch.Tensor) -> None:
        """Nothing to forget: the route says it all."""

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(N, 3) commands from the route segments (robot frame) and the measured speed."""
        return follow_route(obs, self.cfg, self.v_cap, self.w_cap)


def follower_caps(limits: VelocityLimits, cfg: TeacherCfg) -> tuple[float, float]:
    """The follower's speed and yaw-rate caps on a robot with these limits."""
    return min(cfg.max_speed, limits.vx_max), min(cfg.max_yaw_rate, limits.wz_max)


def follow_route(
    obs: Mapping[str, torch.Tensor], cfg: TeacherCfg, v_cap: float, w_cap: float
) -> torch.Tensor:
    """(N, 3) regulated pure pursuit commands on ``route`` / ``route_mask`` at the measured ``speed``.

    The blind follower's whole rule (``RouteFollower``), and the route-follower input of a
    residual actor (``ResidualPPOCfg.follower_actor``).
    """
    route, mask = obs["route"].numpy(), obs["route_mask"].numpy()
    speed = obs["speed"][:, 0].numpy()
    out = np.zeros((route.shape[0], 3), dtype=np.float32)
    for i in range(route.shape[0]):
        k = int(mask[i].sum())
        if k == 0:
            continue  # the route has ended
        pts = np.concatenate([route[i, :1, :2], route[i, :k, 2:]]).astype(np.float64)
        look = min(cfg.lookahead_min + cfg.lookahead_gain * abs(float(speed[i])), cfg.lookahead_max)
        dense = resample(pts, 0.05, keep_end=True)
        ahead = np.nonzero(np.linalg.norm(dense, axis=1) >= look)[0]
        tx, ty = dense[ahead[0]] if ahead.size else dense[-1]
        remaining = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        out[i, 0], out[i, 2] = pursuit(cfg, float(tx), float(ty), remaining, v_cap, w_cap)
    return torch.from_numpy(out)
