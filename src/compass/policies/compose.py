"""The two rules every stage-2/3 policy shares: what the residual sees, and what the robot gets."""

from __future__ import annotations

import torch


def residual_input(policy_state: torch.Tensor, goal_heading: torch.Tensor) -> torch.Tensor:
    """p_hat = [p_t, goal heading] (N, P + 2): the residual actor's and the generalist's input."""
    return torch.cat([policy_state, goal_heading], -1)


def compose(base_action: torch.Tensor, residual_action: torch.Tensor, residual: bool = True) -> torch.Tensor:
    """The command sent: a_base + a_res, or a_res alone for a policy learned from scratch."""
    return base_action + residual_action if residual else residual_action
