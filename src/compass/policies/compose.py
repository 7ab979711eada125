"""The two rules every stage-2/3 policy shares: what the residual sees, and what the robot gets."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from compass.models.residual import depth_scan
from compass.sim.embodiments import Embodiment, VelocityLimits, get_embodiment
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
    follower: torch.Tensor | None = None,
) -> TensorDict:
    """The residual actor's observation groups (``obs`` rows match p_t's).

    ``policy`` = p_hat, with ``depth_pool`` > 0 ``depth_scan`` = the log depth image
    min-pooled ``depth_pool`` x, with ``scan`` ``scan`` = the costmap scan (metres per beam,
    ``compass.sim.env.NavVecEnv.costmap_scan``), and with an ``embedding`` ((E,) for every row, or (N, E))
    ``embedding``: the body's physical embedding, for a residual policy shared by several bodies.
    ``follower`` (N, 3), the blind route follower's command in units of the robot's limits
    (``FollowerUse.apply``), is the group of that name.
    """
    groups = {"policy": residual_input(policy_state, obs["goal_heading"])}
    if depth_pool > 0:
        groups["depth_scan"] = depth_scan(obs["depth"], depth_pool)
    if scan:
        groups["scan"] = obs["scan"]
    if follower is not None:
        groups["follower"] = follower
    if embedding is not None:
        groups["embedding"] = (
            embedding.expand(policy_state.shape[0], -1) if embedding.dim() == 1 else embedding
        )
    return TensorDict(groups, batch_size=[policy_state.shape[0]])


FOLLOWER_KEYS = ("route", "route_mask", "speed")
"""The observations the blind follower's command is computed from."""


@dataclass(frozen=True)
class FollowerUse:
    """How a residual policy uses the blind route follower's command (``RouteFollower``'s rule).

    As an actor input (``ResidualPPOCfg.follower_actor``), as its base (``follower_base``), or both.
    """

    limits: VelocityLimits
    """The driven robot's command limits: the follower's caps and the input's units."""
    as_input: bool
    as_base: bool

    @classmethod
    def of(cls, embodiment: Embodiment | str, as_input: bool, as_base: bool) -> FollowerUse | None:
        """The use for a robot (an ``Embodiment`` or its name / YAML path); None when neither."""
        if not (as_input or as_base):
            return None
        emb = embodiment if isinstance(embodiment, Embodiment) else get_embodiment(embodiment)
        return cls(emb.limits, as_input, as_base)

    def apply(
        self, obs: Mapping[str, torch.Tensor], base_action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(the residual's base command, the actor's ``follower`` group or None), the pursuit run once."""
        cfg = TeacherCfg()
        action = follow_route(obs, cfg, *follower_caps(self.limits, cfg))
        lim = self.limits
        scale = torch.tensor([lim.vx_max, max(lim.vy_max, 1e-3), lim.wz_max])
        return (action if self.as_base else base_action), (action / scale if self.as_input else None)


def compose(base_action: torch.Tensor, residual_action: torch.Tensor, residual: bool = True) -> torch.Tensor:
    """The command sent: a_base + a_res, or a_res alone for a policy learned from scratch."""
    return base_action + residual_action if residual else residual_action
