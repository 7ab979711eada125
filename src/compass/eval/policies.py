"""Policies that ``evaluate`` can run: the trained base navigator and the teacher."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch

from compass.models.world_model import BaseNavigator, WorldState
from compass.sim.env import NavVecEnv
from compass.teacher.controller import Teacher


class BasePolicy:
    """The stage-1 world model + policy in closed loop, with per-env recurrent state."""

    def __init__(self, model: BaseNavigator, num_envs: int):
        self.model = model.eval()
        self.state: WorldState = model.initial_state(num_envs)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the state of envs whose episode (re)starts."""
        self.state = self.state.masked(~mask)

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands from camera, speed, route and previous action."""
        out = self.model.step(
            self.state,
            obs["rgb"],
            obs["speed"],
            obs["route"],
            obs["route_mask"],
            obs["prev_action"],
        )
        self.state = out.state
        return out.action


class TeacherPolicy:
    """The privileged classical teacher behind the ``Policy`` interface (for reference SR)."""

    def __init__(self, env: NavVecEnv):
        self.teacher = Teacher(env)

    def reset(self, mask: torch.Tensor) -> None:
        """The teacher replans by itself when a goal changes."""

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands from the privileged map and pose (not from ``obs``)."""
        return self.teacher.act()


def policy_factory(spec: str) -> tuple[str, Callable[[NavVecEnv], BasePolicy | TeacherPolicy]]:
    """``teacher`` or a base-policy run folder -> (name, factory)."""
    if spec == "teacher":
        return "teacher", TeacherPolicy
    from compass.train.il import load_base_policy

    model = load_base_policy(spec)
    return f"base:{spec}", lambda env: BasePolicy(model, env.num_envs)
