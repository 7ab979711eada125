"""A body that tells its own embedding: RMA's adaptation module, on velocities.

``BodyEstimator`` reads the last ``HISTORY`` control steps of commanded and executed body
velocity (vx, vy, wz) and predicts the dynamic features of the physical embedding
(``ESTIMATED``: the speed limits, lag, acceleration limit, command delay and tracking
noise), each in the embedding's normalised [0, 1] units (``compass.sim.bodies``). It is
trained by ``compass.train.body_estimator`` on random bodies driven through their
locomotion model.

    from compass.train.body_estimator import train_estimator
    from compass.train.config import EstimatorCfg
    est = train_estimator(EstimatorCfg())
    feats = estimate(est, history)          # (len(ESTIMATED),) normalised features
    to_units(feats)                         # {"lag_tau": 0.36, ...}
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

from compass.sim.bodies import FEATURE_NORM, physical_features
from compass.sim.embodiments import Embodiment
from compass.sim.estimation import ESTIMATED, HISTORY, INDEX, in_units

__all__ = [
    "ESTIMATED",
    "HISTORY",
    "INDEX",
    "BodyEstimator",
    "estimate",
    "load_estimator",
    "targets",
    "to_units",
]

CHECKPOINT = "estimator.pt"
"""A trained estimator's file in its folder (``compass train estimator``; ONNX: ``estimator.onnx``)."""


class BodyEstimator(nn.Module):
    """MLP on the flattened (HISTORY, 6) history of [command, velocity] -> ESTIMATED features."""

    def __init__(self, hidden: Sequence[int] = (256, 256)):
        super().__init__()
        self.hidden = tuple(int(h) for h in hidden)
        layers: list[nn.Module] = []
        d = HISTORY * 6
        for h in hidden:
            layers += [nn.Linear(d, h), nn.ReLU()]
            d = h
        layers.append(nn.Linear(d, len(ESTIMATED)))
        self.mlp = nn.Sequential(*layers)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        """(B, HISTORY, 6) -> (B, len(ESTIMATED)) normalised features."""
        return self.mlp(history.flatten(1))


def targets(body: Embodiment) -> torch.Tensor:
    """(len(ESTIMATED),) the body's true normalised features the estimator should predict."""
    return torch.tensor(physical_features(body), dtype=torch.float32)[INDEX]


def estimate(model: BodyEstimator, history: torch.Tensor) -> torch.Tensor:
    """Normalised ESTIMATED features from histories (B, HISTORY, 6): the mean over the B drives."""
    with torch.no_grad():
        return model(history).mean(0).clamp(0.0, 1.0)


def to_units(features: torch.Tensor) -> dict[str, float]:
    """Normalised ESTIMATED features (len(ESTIMATED),) -> each field in its own units."""
    return in_units(features.numpy())


def load_estimator(path: str | Path) -> BodyEstimator:
    """A trained estimator from its folder or ``estimator.pt``, refused in one line if it is not one.

    One trained on another normalisation of the physical embedding (``FEATURE_NORM``) is refused.
    """
    p = Path(path)
    f = p / CHECKPOINT if p.is_dir() else p
    if not f.is_file():
        raise FileNotFoundError(f"{p}: no body estimator here (train one with `compass train estimator`)")
    ckpt = torch.load(f, map_location="cpu", weights_only=False)
    if not isinstance(ckpt, dict) or ckpt.get("kind") != "body_estimator":
        raise ValueError(f"{f}: not a body estimator checkpoint")
    if ckpt.get("physical_norm") != FEATURE_NORM or tuple(ckpt.get("features", ())) != ESTIMATED:
        raise ValueError(
            f"{f}: trained for embedding {ckpt.get('physical_norm')!r} with features {ckpt.get('features')}, "
            f"this version has {FEATURE_NORM!r}: train it again"
        )
    model = BodyEstimator(ckpt["hidden"])
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()
