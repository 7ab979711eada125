"""The privileged teacher: A* on the embodiment's inflated grid + a regulated pure pursuit.

``Teacher`` reads the simulator's privileged state (pose, goal, scene maps), plans when an
episode starts or the robot strays from its path, and returns (vx, vy, wz) commands for
all envs. Speed is regulated by path curvature, obstacle proximity and distance to the
goal (a gentle constant-deceleration stop), and clipped to the embodiment's limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from compass.sim.env import NavVecEnv
from compass.sim.locomotion import integrate_pose
from compass.teacher.planner import RoutePlanner, resample, to_robot_frame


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


class Teacher:
    """Batched classical controller over a ``NavVecEnv`` (privileged access)."""

    def __init__(self, env: NavVecEnv, cfg: TeacherCfg | None = None):
        self.env = env
        self.cfg = cfg or TeacherCfg()
        self.planner = RoutePlanner(env, self.cfg.inflation_margin, self.cfg.replan_deviation)
        self.inflation = self.planner.inflation

    # ------------------------------------------------------------------ planning
    @property
    def paths(self) -> list[np.ndarray | None]:
        """Each env's current A* path (world waypoints)."""
        return self.planner.paths

    @property
    def plan_failures(self) -> int:
        """Plans that found no path."""
        return self.planner.plan_failures

    def update_plans(self) -> None:
        """Plan for envs whose goal changed (new episode) or that strayed from the path."""
        self.planner.update()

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
            clearance = float(env.instances[int(env.instance[i])].omap.distance(pose[i : i + 1, :2])[0])
            margin = clearance - self.inflation
            v *= float(np.clip(0.4 + 0.6 * margin / cfg.slow_distance, 0.4, 1.0))
            v = min(v, float(np.sqrt(2.0 * cfg.decel * max(dist_goal - cfg.stop_radius, 0.0))))
            out[i, 0] = v
            out[i, 2] = float(np.clip(v * kappa, -w_cap, w_cap))
            if v < 0.15:  # close to the goal or squeezed: keep turning towards the target
                out[i, 2] = float(np.clip(1.5 * alpha, -w_cap, w_cap))
        return self.safety_filter(torch.from_numpy(out))

    def safety_filter(self, command: torch.Tensor) -> torch.Tensor:
        """Replace commands whose simulated next ``safety_horizon`` steps collide.

        Tries, in order: the command, half its speed, turning in place either way, backing
        up slowly, stopping.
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
        for cand in candidates:
            pose, vel = env.pose.clone(), env.loco.velocity.clone()
            hit = torch.zeros(env.num_envs, dtype=torch.bool)
            for _ in range(self.cfg.safety_horizon):
                vel = vel + torch.maximum(torch.minimum(cand - vel, max_step), -max_step)
                pose = integrate_pose(pose, vel, env.cfg.dt)
                hit |= env.collides(pose, env.instance)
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

    def planned_route(self, segments: int = 10, seg_length: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
        """The A* path as a route like the env's: (N, S, 4) robot-frame segments, (N, S) mask."""
        return self.planner.route(segments, seg_length)
