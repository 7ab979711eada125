"""Training the body estimator (``compass.models.body_estimator``) on random bodies.

Each random body (``compass.sim.bodies``) is driven by random piecewise-constant commands
through its locomotion model (``compass.sim.locomotion``): no scene and no camera, so it
trains in seconds. The commands reach beyond every body's limits, as a calibration drive
would, so the limits show where the executed velocity saturates.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import torch

from compass.export import export_estimator
from compass.files import atomic_output
from compass.interface import CONTROL_HZ, FORMAT
from compass.models.body_estimator import CHECKPOINT, ESTIMATED, HISTORY, BodyEstimator, targets
from compass.sim.bodies import FEATURE_NORM, sample_bodies
from compass.sim.embodiments import Embodiment
from compass.sim.locomotion import LocomotionModel
from compass.train.config import EstimatorCfg

COMMAND_SPAN = ((-0.8, 3.2), (-1.2, 1.2), (-2.8, 2.8))
"""Range of the random commands per axis (vx, vy, wz): beyond every kind's limits."""


def drive(body: Embodiment, drives: int, generator: torch.Generator) -> torch.Tensor:
    """(drives, HISTORY, 6) [command, executed velocity] of ``body`` under random commands.

    Each drive holds a command for 3–15 steps, then draws another (a fifth of them: stop).
    """
    model = LocomotionModel(body, drives, 1.0 / CONTROL_HZ, generator)
    model.reset(torch.arange(drives))
    lo = torch.tensor([s[0] for s in COMMAND_SPAN])
    hi = torch.tensor([s[1] for s in COMMAND_SPAN])
    command = torch.zeros(drives, 3)
    left = torch.zeros(drives, dtype=torch.long)
    out = torch.zeros(drives, HISTORY, 6)
    for t in range(HISTORY):
        new = left <= 0
        draw = lo + (hi - lo) * torch.rand(drives, 3, generator=generator)
        stop = torch.rand(drives, 1, generator=generator) < 0.2
        command = torch.where(new[:, None], torch.where(stop, torch.zeros_like(draw), draw), command)
        left = torch.where(new, torch.randint(3, 16, (drives,), generator=generator), left - 1)
        velocity, _ = model.step(command)
        out[:, t, :3] = command  # as sent: the limits show where the executed velocity saturates
        out[:, t, 3:] = velocity
    return out


def dataset(bodies: Sequence[Embodiment], drives: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Histories (B, HISTORY, 6) and targets (B, len(ESTIMATED)) of ``bodies``."""
    g = torch.Generator().manual_seed(seed)
    xs, ys = [], []
    for body in bodies:
        xs.append(drive(body, drives, g))
        ys.append(targets(body).expand(drives, -1))
    return torch.cat(xs), torch.cat(ys)


def train_estimator(cfg: EstimatorCfg, bodies: Sequence[Embodiment] | None = None) -> BodyEstimator:
    """An estimator trained on ``bodies`` (default: ``cfg.bodies`` random ones of every kind)."""
    torch.manual_seed(cfg.seed)
    bodies = list(bodies) if bodies is not None else sample_bodies(cfg.bodies, seed=cfg.seed)
    x, y = dataset(bodies, cfg.drives, cfg.seed)
    model = BodyEstimator(cfg.hidden)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(cfg.seed)
    for _ in range(cfg.steps):
        idx = torch.randint(len(x), (cfg.batch_size,), generator=g)
        loss = ((model(x[idx]) - y[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return model.eval()


def save_estimator(model: BodyEstimator, cfg: EstimatorCfg, folder: str | Path) -> Path:
    """``<folder>/estimator.pt`` (``load_estimator``) and ``estimator.onnx`` (``Navigator``)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    info = {
        "format": FORMAT,
        "kind": "body_estimator",
        "features": list(ESTIMATED),
        "history": HISTORY,
        "physical_norm": FEATURE_NORM,
    }
    ckpt = {**info, "hidden": model.hidden, "cfg": dataclasses.asdict(cfg), "state_dict": model.state_dict()}
    with atomic_output(out / CHECKPOINT) as tmp:
        torch.save(ckpt, tmp)
    export_estimator(model, out / "estimator.onnx", info)
    return out
