"""Closing the loop through the deployment runtime: the simulator driven only by ``Navigator``.

``NavigatorPolicy`` gives each simulated robot its own ``Navigator`` and talks to it the
way a robot would: a goal when a new one is assigned, the global planner's path whenever
the simulator plans one (``SimCfg.route`` ``planned`` / ``oracle``; the scene frame is the
odometry frame), then camera image, odometry velocity, odometry pose and a timestamp
every 0.1 s. It never touches PyTorch models.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from compass.runtime import Command, Navigator
from compass.sim.env import NavVecEnv


class NavigatorPolicy:
    """One ``Navigator`` per env; usable by ``evaluate`` (reset/act) and by videos (call)."""

    def __init__(self, env: NavVecEnv, model_path: str | Path, **navigator_kwargs: Any):
        self.env = env
        self.navigators = [
            Navigator(model_path, env.embodiment, **navigator_kwargs) for _ in range(env.num_envs)
        ]
        self.goals = torch.full((env.num_envs, 3), float("nan"))
        self.time = np.zeros(env.num_envs)
        self.dt = 1.0 / self.navigators[0].info.control_hz
        self.last: list[Command | None] = [None] * env.num_envs
        self.sent_paths: list[np.ndarray | None] = [None] * env.num_envs
        """The planner path last given to each ``Navigator`` (by identity: a new one is a replan)."""

    def reset(self, mask: torch.Tensor) -> None:
        """New episodes: send their goals."""
        for i in torch.nonzero(mask).flatten().tolist():
            self._send_goal(i)

    def _send_goal(self, i: int) -> None:
        goal = self.env.goal[i].clone()
        self.navigators[i].set_goal(goal.numpy())
        self.goals[i] = goal
        self.sent_paths[i] = None  # set_goal clears the route: send it again

    def _send_route(self, i: int) -> None:
        planner = self.env.planner
        if planner is None:
            return
        path = planner.paths[i]  # current: observe() updated the planner before this act()
        if path is not None and path is not self.sent_paths[i]:
            self.navigators[i].set_route(path)
            self.sent_paths[i] = path

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands for every env, each from its own ``Navigator.step``."""
        out = torch.zeros(self.env.num_envs, 3)
        rgb, speed = obs["rgb"].numpy(), obs["speed"].numpy()
        pose = self.env.pose.numpy()  # odometry: the robot knows its own pose
        changed = ~(self.env.goal == self.goals).all(1)
        for i in range(self.env.num_envs):
            if changed[i]:
                self._send_goal(i)
            self._send_route(i)
            self.time[i] += self.dt
            cmd = self.navigators[i].step(rgb[i], speed[i], pose[i], float(self.time[i]))
            self.last[i] = cmd
            out[i] = torch.from_numpy(cmd.as_array())
        return out

    def __call__(self, obs: Mapping[str, torch.Tensor], env: NavVecEnv) -> torch.Tensor:
        """The ``(obs, env) -> commands`` form used by ``record_video``."""
        return self.act(obs)


def model_camera(model_path: str | Path) -> tuple[int, int]:
    """Camera (height, width) an exported model expects."""
    return Navigator(model_path).info.image
