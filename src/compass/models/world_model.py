"""X-Mobility-style world model and base policy, scaled for CPU.

- image -> CNN and speed -> MLP give the observation embedding;
- RSSM: GRU deterministic state h_t and Gaussian stochastic z_t, conditioned on a_{t-1};
- semantic decoder on [h, z] (the world-model loss);
- VectorNet route encoder (any number of segments);
- self-attention over the two tokens (latent, route) -> policy state p_t;
- command head (tanh, scaled to m/s and rad/s) and path head (5 xy points).

``BaseNavigator.step`` runs one control step for a batch with an explicit recurrent
``WorldState`` (h, z); ``forward_sequence`` unrolls a (B, T) batch of demonstrations.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from compass.models.config import WorldModelCfg
from compass.sim.semantics import NUM_CLASSES


@dataclass
class WorldState:
    """Recurrent state per env: deterministic ``h`` (B, deter) and stochastic ``z`` (B, stoch)."""

    h: torch.Tensor
    z: torch.Tensor

    def masked(self, keep: torch.Tensor) -> WorldState:
        """Zero the state where ``keep`` (B,) is False (episode starts)."""
        k = keep.float()[:, None]
        return WorldState(self.h * k, self.z * k)


@dataclass
class StepOutput:
    """What one step of the base navigator returns."""

    action: torch.Tensor
    """(B, 3) command in m/s, rad/s."""
    path: torch.Tensor
    """(B, P, 2) predicted path points, robot frame."""
    policy_state: torch.Tensor
    """(B, policy_dim) the fused state p_t (the residual policy's input)."""
    state: WorldState
    post_mean: torch.Tensor
    post_std: torch.Tensor
    prior_mean: torch.Tensor
    prior_std: torch.Tensor


class ImageEncoder(nn.Module):
    """Four stride-2 conv blocks and a linear projection."""

    def __init__(self, cfg: WorldModelCfg):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for c in cfg.channels:
            layers += [nn.Conv2d(c_in, c, 4, 2, 1), nn.GroupNorm(1, c), nn.SiLU()]
            c_in = c
        self.conv = nn.Sequential(*layers)
        flat = c_in * (cfg.image_height // 16) * (cfg.image_width // 16)
        self.proj = nn.Sequential(nn.Linear(flat, cfg.embed_dim), nn.SiLU())

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 -> (B, embed_dim)."""
        # scale while the pixels are contiguous, then view them as (B, 3, H, W): the same
        # values and strides as permuting first, at an eighth of the cost
        x = (rgb.float() * (1.0 / 127.5) - 1.0).permute(0, 3, 1, 2)
        return self.proj(self.conv(x).flatten(1))


class RouteEncoder(nn.Module):
    """VectorNet polyline subgraph: per-segment MLP, masked max-pool, concat, repeat."""

    def __init__(self, cfg: WorldModelCfg):
        super().__init__()
        self.layers = nn.ModuleList()
        d = 4
        for _ in range(cfg.route_layers):
            self.layers.append(
                nn.Sequential(nn.Linear(d, cfg.route_hidden), nn.LayerNorm(cfg.route_hidden), nn.ReLU())
            )
            d = 2 * cfg.route_hidden
        self.out_dim = d

    def forward(self, route: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, S, 4) segments with (B, S) mask -> (B, out_dim); S may be any length."""
        neg = torch.finfo(route.dtype).min
        m = mask[..., None]
        x = route
        for layer in self.layers:
            y = layer(x)
            pooled = torch.where(m, y, torch.full_like(y, neg)).amax(dim=1, keepdim=True)
            pooled = torch.where(mask.any(1)[:, None, None], pooled, torch.zeros_like(pooled))
            x = torch.cat([y, pooled.expand_as(y)], dim=-1)
        out = torch.where(m, x, torch.full_like(x, neg)).amax(dim=1)
        return torch.where(mask.any(1)[:, None], out, torch.zeros_like(out))


class SemanticDecoder(nn.Module):
    """Latent -> (B, classes, H, W) logits: three upsample+conv stages to H/2, then bilinear."""

    def __init__(self, cfg: WorldModelCfg):
        super().__init__()
        c = cfg.decoder_channels
        self.h0, self.w0 = cfg.image_height // 16, cfg.image_width // 16
        self.fc = nn.Linear(cfg.latent_dim, c * 2 * self.h0 * self.w0)
        blocks: list[nn.Module] = []
        c_in = 2 * c
        for c_out in (c, c, c // 2):
            blocks += [
                nn.Upsample(scale_factor=2, mode="nearest"),
                nn.Conv2d(c_in, c_out, 3, 1, 1),
                nn.GroupNorm(1, c_out),
                nn.SiLU(),
            ]
            c_in = c_out
        self.up = nn.Sequential(*blocks)
        self.head = nn.Conv2d(c_in, NUM_CLASSES, 1)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        """(B, latent_dim) -> (B, classes, H, W) logits."""
        x = self.fc(latent).view(latent.shape[0], -1, self.h0, self.w0)
        logits = self.head(self.up(x))
        return F.interpolate(logits, scale_factor=2.0, mode="bilinear", align_corners=False)


def _gaussian_head(d_in: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_in), nn.SiLU(), nn.Linear(d_in, 2 * d_out))


def _split_std(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    mean, raw = x.chunk(2, dim=-1)
    return mean, 2.0 * torch.sigmoid(raw / 2.0) + 0.1


class BaseNavigator(nn.Module):
    """World model (encoder, RSSM, semantic decoder) + route encoder + fused policy heads."""

    def __init__(self, cfg: WorldModelCfg | None = None):
        super().__init__()
        cfg = cfg or WorldModelCfg()
        self.cfg = cfg
        self.image_encoder = ImageEncoder(cfg)
        self.speed_encoder = nn.Sequential(
            nn.Linear(3, cfg.speed_dim),
            nn.ReLU(),
            nn.Linear(cfg.speed_dim, cfg.speed_dim),
            nn.ReLU(),
        )
        self.prior_action = nn.Sequential(nn.Linear(3, cfg.action_embed_dim), nn.SiLU())
        self.post_action = nn.Sequential(nn.Linear(3, cfg.action_embed_dim), nn.SiLU())
        self.pre_gru = nn.Sequential(
            nn.Linear(cfg.stoch_dim + cfg.action_embed_dim, cfg.deter_dim), nn.SiLU()
        )
        self.gru = nn.GRUCell(cfg.deter_dim, cfg.deter_dim)
        self.prior_head = _gaussian_head(cfg.deter_dim, cfg.stoch_dim)
        obs_dim = cfg.embed_dim + cfg.speed_dim
        self.post_head = _gaussian_head(cfg.deter_dim + obs_dim + cfg.action_embed_dim, cfg.stoch_dim)
        self.semantic_decoder = SemanticDecoder(cfg)
        self.route_encoder = RouteEncoder(cfg)
        self.latent_token = nn.Linear(cfg.latent_dim, cfg.policy_dim)
        self.route_token = nn.Linear(self.route_encoder.out_dim, cfg.policy_dim)
        self.attention = nn.MultiheadAttention(cfg.policy_dim, cfg.attn_heads, batch_first=True)
        self.fuse = nn.Sequential(nn.Linear(2 * cfg.policy_dim, cfg.policy_dim), nn.SiLU())
        self.command_head = nn.Sequential(
            nn.Linear(cfg.policy_dim, cfg.policy_dim), nn.SiLU(), nn.Linear(cfg.policy_dim, 3)
        )
        self.path_head = nn.Sequential(
            nn.Linear(cfg.policy_dim, cfg.policy_dim),
            nn.SiLU(),
            nn.Linear(cfg.policy_dim, 2 * cfg.path_points),
        )
        self.action_scale: torch.Tensor
        self.register_buffer("action_scale", torch.tensor(cfg.action_scale), persistent=False)

    def initial_state(self, batch: int) -> WorldState:
        """Zero recurrent state."""
        return WorldState(torch.zeros(batch, self.cfg.deter_dim), torch.zeros(batch, self.cfg.stoch_dim))

    def transition(
        self, state: WorldState, prev_action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Prior step: new h and the prior (mean, std) over z."""
        a = self.prior_action(prev_action)
        h = self.gru(self.pre_gru(torch.cat([state.z, a], -1)), state.h)
        mean, std = _split_std(self.prior_head(h))
        return h, mean, std

    def fuse_policy(
        self, latent: torch.Tensor, route: torch.Tensor, route_mask: torch.Tensor
    ) -> torch.Tensor:
        """Self-attention over the (latent, route) tokens -> policy state p_t."""
        tokens = torch.stack(
            [self.latent_token(latent), self.route_token(self.route_encoder(route, route_mask))], 1
        )
        attended, _ = self.attention(tokens, tokens, tokens, need_weights=False)
        return self.fuse(attended.flatten(1))

    def heads(self, policy_state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Command (B, 3) in physical units and path (B, P, 2) from p_t."""
        action = torch.tanh(self.command_head(policy_state)) * self.action_scale
        path = torch.tanh(self.path_head(policy_state)) * self.cfg.path_scale
        return action, path.view(-1, self.cfg.path_points, 2)

    def step(
        self,
        state: WorldState,
        rgb: torch.Tensor,
        speed: torch.Tensor,
        route: torch.Tensor,
        route_mask: torch.Tensor,
        prev_action: torch.Tensor,
        sample: bool = False,
        image_embed: torch.Tensor | None = None,
    ) -> StepOutput:
        """One control step: observe, update the state, act. ``sample`` draws z (training).

        ``image_embed``: ``image_encoder(rgb)`` computed beforehand (IL encodes a whole
        sequence's frames in one batch, since the encoder does not depend on the state).
        """
        h, prior_mean, prior_std = self.transition(state, prev_action)
        if image_embed is None:
            image_embed = self.image_encoder(rgb)
        embed = torch.cat([image_embed, self.speed_encoder(speed / self.cfg.speed_scale)], -1)
        post_in = torch.cat([h, embed, self.post_action(prev_action)], -1)
        post_mean, post_std = _split_std(self.post_head(post_in))
        z = post_mean + post_std * torch.randn_like(post_std) if sample else post_mean
        latent = torch.cat([h, z], -1)
        policy_state = self.fuse_policy(latent, route, route_mask)
        action, path = self.heads(policy_state)
        return StepOutput(
            action, path, policy_state, WorldState(h, z), post_mean, post_std, prior_mean, prior_std
        )

    def step_obs(
        self,
        state: WorldState,
        obs: Mapping[str, torch.Tensor],
        sample: bool = False,
        image_embed: torch.Tensor | None = None,
    ) -> StepOutput:
        """``step`` on an observation mapping with the simulator's policy keys."""
        return self.step(
            state,
            obs["rgb"],
            obs["speed"],
            obs["route"],
            obs["route_mask"],
            obs["prev_action"],
            sample=sample,
            image_embed=image_embed,
        )

    def decode_semantics(self, state: WorldState) -> torch.Tensor:
        """Semantic logits (B, C, H, W) from a state."""
        return self.semantic_decoder(torch.cat([state.h, state.z], -1))

    def imagine(self, state: WorldState, actions: torch.Tensor) -> list[WorldState]:
        """Prior-only rollout over actions (B, T, 3): the world model dreaming ahead."""
        out = []
        for t in range(actions.shape[1]):
            h, mean, _ = self.transition(state, actions[:, t])
            state = WorldState(h, mean)
            out.append(state)
        return out


def balanced_kl(
    post_mean: torch.Tensor,
    post_std: torch.Tensor,
    prior_mean: torch.Tensor,
    prior_std: torch.Tensor,
    alpha: float = 0.75,
) -> torch.Tensor:
    """Balanced KL: alpha KL(sg(post) || prior) + (1 - alpha) KL(post || sg(prior)).

    Summed over the latent dimensions; sg is stop-gradient.
    """

    def kl(m1: torch.Tensor, s1: torch.Tensor, m2: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
        return (torch.log(s2 / s1) + (s1**2 + (m1 - m2) ** 2) / (2 * s2**2) - 0.5).sum(-1)

    lhs = kl(post_mean.detach(), post_std.detach(), prior_mean, prior_std)
    rhs = kl(post_mean, post_std, prior_mean.detach(), prior_std.detach())
    return alpha * lhs + (1 - alpha) * rhs


def semantic_loss(
    logits: torch.Tensor, labels: torch.Tensor, class_weights: torch.Tensor | None = None
) -> torch.Tensor:
    """Cross-entropy at full, 1/2 and 1/4 resolution, each discounted by 1/factor."""
    total = F.cross_entropy(logits, labels.long(), weight=class_weights)
    for factor in (2, 4):
        lg = F.avg_pool2d(logits, factor)
        lb = labels[:, factor // 2 :: factor, factor // 2 :: factor].long()
        total = total + F.cross_entropy(lg, lb, weight=class_weights) / factor
    return total
