"""Residual actor-critic for stage 2, as rsl_rl models.

The actor maps the residual state p_hat = [p_t, goal heading] (and, with a depth scan, the
log depth image min-pooled to a coarse grid, ``depth_scan``) to a residual command:
a linear projection from its input (initialised to the identity on p_t and zero on the goal
heading and the scan, so the copied layers start from the base's own features), then a copy of the base
policy's command head with its last layer zeroed, so at initialisation ``a_res = 0`` exactly
and base + residual equals the base.
The Gaussian has a state-independent std (init 0.1). The critic is an MLP on p_hat, or a
small CNN on the privileged depth image (the paper's ablation), min-pooled 4x by default so
that its PPO update costs about as much as the MLP critic's on a CPU.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from rsl_rl.models import MLPModel
from rsl_rl.modules import HiddenState
from tensordict import TensorDict
from torch import nn

from compass.models.world_model import BaseNavigator


class ResidualActor(MLPModel):
    """rsl_rl actor whose network is [Linear(input -> p), base command head (last layer zeroed)].

    Its input is the observation groups ``obs_groups[obs_set]``: ``policy`` (p_hat) first, then
    ``depth_scan`` for an actor that sees depth.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        base: BaseNavigator,
        init_std: float = 0.1,
        zero_last_layer: bool = True,
    ) -> None:
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            hidden_dims=(8,),
            distribution_cfg={
                "class_name": "GaussianDistribution",
                "init_std": init_std,
                "std_type": "scalar",
            },
        )
        head = copy.deepcopy(base.command_head)
        last = head[-1]
        assert isinstance(last, nn.Linear) and last.out_features == output_dim
        if zero_last_layer:
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)
        projection = nn.Linear(self.obs_dim, base.cfg.policy_dim)
        with torch.no_grad():  # identity on p_t, zero on the goal heading: the head sees what the base sees
            projection.weight.zero_()
            projection.weight[:, : base.cfg.policy_dim] = torch.eye(base.cfg.policy_dim)
            projection.bias.zero_()
        self.mlp = nn.Sequential(projection, *head)
        for p in self.mlp.parameters():
            p.requires_grad_(True)


def min_pool(depth: torch.Tensor, k: int) -> torch.Tensor:
    """(N, 1, H, W) depth -> (N, 1, ceil(H/k), ceil(W/k)): the nearest depth in each k x k block."""
    return depth if k <= 1 else -F.max_pool2d(-depth, k, ceil_mode=True)


def log_depth(depth: torch.Tensor, pool: int) -> torch.Tensor:
    """(N, H, W) depth in metres -> (N, 1, h, w) log depth, min-pooled ``pool`` x, 0.1 m floor.

    The one depth preprocessing of stage 2: the depth critic's CNN input, and flattened
    (``depth_scan``) the depth-seeing residual actor's.
    """
    return torch.log(min_pool(depth.float()[:, None], pool).clamp_min(0.1))


def depth_scan(depth: torch.Tensor, pool: int) -> torch.Tensor:
    """(N, H, W) depth -> (N, ceil(H/pool) * ceil(W/pool)): ``log_depth`` flattened."""
    return log_depth(depth, pool).flatten(1)


def depth_scan_size(height: int, width: int, pool: int) -> int:
    """Features of ``depth_scan`` for an H x W image."""
    return -(-height // pool) * -(-width // pool)


class DepthCritic(nn.Module):
    """Value function on the privileged depth image (N, H, W) concatenated with p_hat."""

    is_recurrent: bool = False

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        pool: int = 1,
    ) -> None:
        super().__init__()
        self.obs_groups = obs_groups[obs_set]
        self.pool = pool
        """The depth image is min-pooled by this factor first (nearest obstacle per block)."""
        self.cnn = nn.Sequential(
            nn.Conv2d(1, 16, 5, 2, 2),
            nn.ELU(),
            nn.Conv2d(16, 32, 3, 2, 1),
            nn.ELU(),
            nn.Conv2d(32, 32, 3, 2, 1),
            nn.ELU(),
            nn.AdaptiveAvgPool2d((2, 3)),
            nn.Flatten(),
        )
        vec = sum(obs[g].shape[-1] for g in self.obs_groups if g != "depth")
        self.head = nn.Sequential(nn.Linear(32 * 6 + vec, 256), nn.ELU(), nn.Linear(256, output_dim))

    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """Value (N, 1)."""
        depth = log_depth(obs["depth"], self.pool)
        vec = [obs[g] for g in self.obs_groups if g != "depth"]
        return self.head(torch.cat([self.cnn(depth), *vec], -1))

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        """No recurrent state."""

    def get_hidden_state(self) -> HiddenState:
        """No recurrent state."""
        return None

    def update_normalization(self, obs: TensorDict) -> None:
        """No observation normalisation."""
