"""Stage 3: the generalist policy and embodiment embeddings.

The generalist is an MLP on ``[p_hat, e]`` that outputs the *absolute* command mean (base +
residual, as the authors' generalist does), with one global, state-independent std.
``e`` is either the paper's one-hot over the trained robots, or (beyond the paper) a
*physical* embedding computed from the embodiment spec, so that a robot never trained on
(digit, or a user's YAML robot) still gets a meaningful embedding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from compass.models.config import PHYSICAL_DIM, GeneralistCfg, onehot_size
from compass.sim.bodies import body_distance, physical_features
from compass.sim.embodiments import Embodiment, get_embodiment


def physical_embedding(emb: Embodiment) -> torch.Tensor:
    """(16,) embedding from size, camera height, velocity limits and response parameters.

    The features of ``compass.sim.bodies.physical_features``, normalised by the body
    generator's fixed ranges (never by the robots trained on).
    """
    feats = physical_features(emb)
    assert len(feats) == PHYSICAL_DIM
    return torch.tensor(feats, dtype=torch.float32)


def onehot_embedding(name: str, trained: Sequence[str], nearest: str | None = None) -> torch.Tensor:
    """One-hot of ``name`` among ``trained`` (``onehot_size`` slots); an unseen robot uses ``nearest``'s slot."""
    key = name if name in trained else nearest
    if key is None or key not in trained:
        raise ValueError(f"one-hot embedding: '{name}' was not trained on; give the nearest trained robot")
    out = torch.zeros(onehot_size(len(trained)))
    out[list(trained).index(key)] = 1.0
    return out


def nearest_trained(emb: Embodiment, trained: Sequence[str]) -> str:
    """The entry of ``trained`` (a robot name or YAML path) closest to ``emb`` (``body_distance``)."""
    dists = [body_distance(emb, get_embodiment(t)) for t in trained]
    return trained[dists.index(min(dists))]


class Generalist(nn.Module):
    """MLP on [p_hat, e] -> command mean (3,), plus a global std (3,).

    ``cfg.condition == "every"``: e is concatenated to every layer's input, not the first only,
    so no layer can lose it (``mlp`` then holds the linear layers alone).
    """

    def __init__(self, cfg: GeneralistCfg):
        super().__init__()
        self.cfg = cfg
        e = cfg.embedding_dim
        d = cfg.input_dim
        self.mlp: nn.Sequential | nn.ModuleList
        if cfg.condition == "input":
            layers: list[nn.Module] = []
            d += e
            for h in cfg.hidden:
                layers += [nn.Linear(d, h), nn.ReLU()]
                d = h
            layers.append(nn.Linear(d, 3))
            self.mlp = nn.Sequential(*layers)
        else:
            linears = []
            for h in cfg.hidden:
                linears.append(nn.Linear(d + e, h))
                d = h
            linears.append(nn.Linear(d + e, 3))
            self.mlp = nn.ModuleList(linears)
        self.log_std = nn.Parameter(torch.full((3,), math.log(cfg.init_std)))

    def forward(self, p_hat: torch.Tensor, embedding: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean (B, 3) and std (B, 3)."""
        e = embedding.expand(p_hat.shape[0], -1) if embedding.ndim == 1 else embedding
        if isinstance(self.mlp, nn.Sequential):
            mean = self.mlp(torch.cat([p_hat, e], -1))
        else:
            *hidden, out = self.mlp
            x = p_hat
            for linear in hidden:
                x = torch.relu(linear(torch.cat([x, e], -1)))
            mean = out(torch.cat([x, e], -1))
        return mean, self.log_std.exp().expand_as(mean)


def gaussian_kl(
    mu_t: torch.Tensor, sigma_t: torch.Tensor, mu_s: torch.Tensor, sigma_s: torch.Tensor
) -> torch.Tensor:
    """KL(teacher || student) of diagonal Gaussians, per dimension."""
    return torch.log(sigma_s / sigma_t) + (sigma_t**2 + (mu_t - mu_s) ** 2) / (2 * sigma_s**2) - 0.5
