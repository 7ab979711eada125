"""Reward and termination terms: plain functions of the step's ``StepState``.

The env's config lists terms by name with a weight (``SimCfg.reward_weights``); each term's
per-episode sum is reported in ``infos["episode"]`` when an episode ends.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch


@dataclass
class StepState:
    """What the reward terms may look at after a control step (all tensors are (N,))."""

    prev_distance: torch.Tensor
    distance: torch.Tensor
    goal_reached: torch.Tensor
    collision: torch.Tensor
    fall: torch.Tensor


def progress_to_goal(s: StepState) -> torch.Tensor:
    """Metres of progress towards the goal during this step."""
    return s.prev_distance - s.distance


def goal_reached(s: StepState) -> torch.Tensor:
    """1 on the step the goal is reached (within radius, nearly stopped)."""
    return s.goal_reached.float()


def collision(s: StepState) -> torch.Tensor:
    """1 on the step the footprint hits an obstacle."""
    return s.collision.float()


def fall(s: StepState) -> torch.Tensor:
    """1 on the step the robot falls."""
    return s.fall.float()


REWARD_TERMS: dict[str, Callable[[StepState], torch.Tensor]] = {
    "progress": progress_to_goal,
    "goal_reached": goal_reached,
    "collision": collision,
    "fall": fall,
}
"""Reward terms by name, weighted by ``SimCfg.reward_weights``."""
