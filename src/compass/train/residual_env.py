"""The stage-2 environment: the simulator with the frozen base navigator inside.

``ResidualNavEnv`` is an rsl_rl ``VecEnv``. It runs the frozen base (world model +
policy) for all envs in one batch, keeps each env's recurrent state and zeroes it when
that env's episode ends, gives PPO the residual state ``p_hat = [p_t, goal heading]``,
and applies ``a_base + a_res`` to the simulator. With ``residual=False`` it applies
``a_res`` alone (RL from scratch on the same latent state). The route the base sees is
the simulator's (``SimCfg.route``: by default replanned on what the robot has sensed). With ``bodies`` the batch mixes several robots (``compass.sim.mix.BodyMix``) and every
observation also holds each row's physical embedding (group ``embedding``), so one residual
policy learns for all of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from compass.models.generalist import physical_embedding
from compass.models.world_model import BaseNavigator, WorldState
from compass.policies.compose import FollowerUse, actor_input, compose
from compass.sim.embodiments import Embodiment
from compass.sim.env import NavVecEnv
from compass.sim.mix import BodyMix
from compass.sim.simcfg import SimCfg


class ResidualNavEnv(VecEnv):
    """rsl_rl view of ``NavVecEnv`` + frozen base; observation groups ``policy`` (+ ``depth_scan``, ``depth``, ``embedding``)."""

    def __init__(
        self,
        cfg: SimCfg,
        base: BaseNavigator,
        residual: bool = True,
        depth: bool = False,
        depth_pool: int = 0,
        bodies: Sequence[Embodiment] = (),
        scan: bool = False,
        follower: bool = False,
        follower_base: bool = False,
    ):
        self.sim: NavVecEnv | BodyMix = BodyMix(cfg, bodies) if bodies else NavVecEnv(cfg)
        self.embedding: torch.Tensor | None = None
        """With ``bodies``: (N, 16) each row's physical embedding (the ``embedding`` group)."""
        if isinstance(self.sim, BodyMix):
            self.embedding = torch.stack([physical_embedding(b) for b in bodies])[self.sim.body_index]
        self.base = base.eval()
        for p in self.base.parameters():
            p.requires_grad_(False)
        self.residual = residual
        self.depth = depth
        self.depth_pool = depth_pool
        """> 0: the actor's ``depth_scan`` group, the depth image min-pooled this much."""
        self.scan = scan
        """The actor's ``scan`` group: the costmap scan (``NavVecEnv.costmap_scan``)."""
        self.follower = FollowerUse.of(cfg.embodiment, follower, follower_base)
        """The blind follower's command as the actor's ``follower`` group and/or the residual's base."""
        self._follower_input: torch.Tensor | None = None
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.num_actions = 3
        self.max_episode_length = cfg.episode_length
        self.device = "cpu"
        self.state: WorldState = base.initial_state(self.num_envs)
        obs, _ = self.sim.reset()
        self._advance_base(obs)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps taken in each env's current episode."""
        return self.sim.step_count

    @torch.no_grad()
    def _advance_base(self, obs: dict[str, torch.Tensor]) -> None:
        out = self.base.step_obs(self.state, obs)
        self.state = out.state
        self.base_action = out.action
        if self.follower is not None:
            self.base_action, self._follower_input = self.follower.apply(obs, out.action)
        self.policy_state = out.policy_state
        self._obs = obs

    def get_observations(self) -> TensorDict:
        """Current observation groups.

        ``policy`` = p_hat (N, P + 2), ``depth_scan`` for a depth-seeing actor, ``depth`` (the
        full image) for the depth critic, ``embedding`` (N, 16) with several bodies.
        """
        groups = actor_input(
            self.policy_state, self._obs, self.depth_pool, self.embedding, self.scan, self._follower_input
        )
        if self.depth:
            groups["depth"] = self._obs["depth"]
        return groups

    def composite_action(self, residual_action: torch.Tensor) -> torch.Tensor:
        """What the simulator receives for a residual action."""
        return compose(self.base_action, residual_action, self.residual)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Apply a_base + a_res; returns next observations, rewards, dones, extras."""
        obs, rewards, term, trunc, infos = self.sim.step(self.composite_action(actions))
        done = term | trunc
        self.state = self.state.masked(~done)
        self._advance_base(obs)
        extras: dict[str, Any] = {"time_outs": trunc, "infos": infos}
        return self.get_observations(), rewards, done, extras
