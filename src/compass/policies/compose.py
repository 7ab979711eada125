"""The two rules every stage-2/3 policy shares: what the residual sees, and what the robot gets."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDict

from compass.models.residual import depth_scan
from compass.sim.embodiments import VelocityLimits
from compass.teacher.controller import TeacherCfg, follow_route, follower_caps


def residual_input(policy_state: torch.Tensor, goal_heading: torch.Tensor) -> torch.Tensor:
    """p_hat = [p_t, goal heading] (N, P + 2): the residual actor's and the generalist's input."""
    return torch.cat([policy_state, goal_heading], -1)


def actor_input(
    policy_state: torch.Tensor,
    obs: Mapping[str, torch.Tensor],
    depth_pool: int = 0,
    embedding: torch.Tensor | None = None,
    scan: bool = False,
    follower: VelocityLimits | None = None,
) -> TensorDict:
    """The residual actor's observation groups (``obs`` rows match p_t's).

    ``policy`` = p_hat, with ``depth_pool`` > 0 ``depth_scan`` = the log depth image
    min-pooled ``depth_pool`` x, with ``scan`` ``scan`` = the costmap scan (metres per beam,
    ``compass.sim.env.NavVecEnv.costmap_scan``), and with an ``embedding`` ((E,) for every row, or (N, E))
    ``embedding``: the body's physical embedding, for a residual policy shared by several bodies.
    With ``follower`` (the driven robot's limits) ``follower`` = the blind route follower's
    command on the same route (``follower_command``).
    """
    groups = {"policy": residual_input(policy_state, obs["goal_heading"])}
    if depth_pool > 0:
        groups["depth_scan"] = depth_scan(obs["depth"], depth_pool)
    if scan:
        groups["scan"] = obs["scan"]
    if follower is not None:
        groups["follower"] = follower_command(obs, follower)
    if embedding is not None:
        groups["embedding"] = (
            embedding.expand(policy_state.shape[0], -1) if embedding.dim() == 1 else embedding
        )
    return TensorDict(groups, batch_size=[policy_state.shape[0]])


FOLLOWER_KEYS = ("route", "route_mask", "speed")
"""The observations ``follower_command`` reads."""


def follower_action(obs: Mapping[str, torch.Tensor], limits: VelocityLimits) -> torch.Tensor:
    """(N, 3) the blind route follower's (vx, vy, wz) on ``obs``' route, m/s and rad/s."""
    cfg = TeacherCfg()
    return follow_route(obs, cfg, *follower_caps(limits, cfg))


def follower_command(obs: Mapping[str, torch.Tensor], limits: VelocityLimits) -> torch.Tensor:
    """(N, 3) ``follower_action`` in units of ``limits``: the follower-reading actor's input."""
    return follower_action(obs, limits) / torch.tensor(
        [limits.vx_max, max(limits.vy_max, 1e-3), limits.wz_max]
    )


def compose(base_action: torch.Tensor, residual_action: torch.Tensor, residual: bool = True) -> torch.Tensor:
    """The command sent: a_base + a_res, or a_res alone for a policy learned from scratch."""
    return base_action + residual_action if residual else residual_action
