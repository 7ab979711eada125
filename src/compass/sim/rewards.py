"""Reward and termination terms: plain functions of the step's ``StepState``.

The env's config lists terms by name with a weight (``SimCfg.reward_weights``); each term's
per-episode sum is reported in ``infos["episode"]`` when an episode ends.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the terms only call tensor methods: importing this module needs no torch
    import torch


@dataclass
class StepState:
    """What the reward terms may look at after a control step (all tensors are (N,))."""

    prev_distance: torch.Tensor
    distance: torch.Tensor
    goal_reached: torch.Tensor
    collision: torch.Tensor
    fall: torch.Tensor
    clearance: torch.Tensor | None = None
    """Metres from the footprint to the nearest obstacle (only when ``proximity`` is weighted)."""
    replaced: torch.Tensor | None = None
    """Whether the collision check replaced the step's command (only with ``SimCfg.collision_check``)."""


PROXIMITY_MARGIN = 0.3
"""Clearance (m) below which the ``proximity`` term starts to penalise."""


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


def proximity(s: StepState) -> torch.Tensor:
    """0 with ``PROXIMITY_MARGIN`` of clearance or more, rising linearly to 1 at contact.

    Not one of the paper's terms (off by default): a dense signal before the sparse
    collision penalty, for shaping experiments (give it a negative weight).
    """
    assert s.clearance is not None
    return (1.0 - s.clearance / PROXIMITY_MARGIN).clamp(0.0, 1.0)


def check_replaced(s: StepState) -> torch.Tensor:
    """1 on a step whose command the collision check replaced (``SimCfg.collision_check``).

    Not one of the paper's terms (off by default): with a negative weight, a policy trained
    behind the check pays for each command it asks for that the check refuses, so leaning on
    the check (standing at a wall, asking to go on) costs something before the time-out.
    """
    assert s.replaced is not None
    return s.replaced.float()


def distance_to_goal(s: StepState) -> torch.Tensor:
    """Distance to the goal after the step, metres (give it a negative weight: a cost per step).

    The COMPASS authors' main term (-||goal|| x 0.1 s per step): unlike ``progress``, it
    makes standing still cost, so a policy cannot trade reaching the goal for a safe stall.
    """
    return s.distance


REWARD_TERMS: dict[str, Callable[[StepState], torch.Tensor]] = {
    "progress": progress_to_goal,
    "distance": distance_to_goal,
    "goal_reached": goal_reached,
    "collision": collision,
    "fall": fall,
    "proximity": proximity,
    "check_replaced": check_replaced,
}
"""Reward terms by name, weighted by ``SimCfg.reward_weights``."""
