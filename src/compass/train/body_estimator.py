"""Training the body estimator (``compass.models.body_estimator``) on random bodies.

Each random body (``compass.sim.bodies``) is driven through its locomotion model
(``compass.sim.locomotion``): no scene and no camera, so it trains in seconds. Two kinds of
drive, in the share ``EstimatorCfg.tracking_share``:

- a calibration drive: piecewise-constant commands that reach beyond every body's limits, so
  the limits show where the executed velocity saturates and each step shows the lag;
- a tracking drive: smooth commands that ramp towards drifting targets, seen mid-motion, as
  a navigation policy sends them. An estimator trained on calibration drives alone misreads
  a robot from what its own policy sends (H1 read as accelerating at 4.1 m/s² with no delay,
  against 1.5 and 1 step: ``docs/experiments.md``), and in a deployment the generalist's own
  commands are all the estimator gets.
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
"""Range of the calibration commands per axis (vx, vy, wz): beyond every kind's limits."""
TRACKING_SPAN = ((-0.4, 2.4), (-0.3, 0.3), (-1.5, 1.5))
"""Range of a tracking drive's targets per axis: what navigation policies send (their 5-95 %
spans are about -0.2..1.3, -0.13..0.11 and -1.2..1.0 on the shipped robots)."""
TRACKING_SLEW = ((0.01, 0.2), (0.005, 0.06), (0.01, 0.25))
"""Range of a tracking drive's per-step command change per axis (the policies' median step
is about 0.03, their 90th percentile 0.1)."""


def drive(body: Embodiment, drives: int, generator: torch.Generator, tracking: bool = False) -> torch.Tensor:
    """(drives, HISTORY, 6) [command, executed velocity] of ``body`` under random commands.

    A calibration drive (the default) holds a command for 3-15 steps, then draws another (a
    fifth of them: stop). A tracking drive (``tracking``) ramps each axis towards a target at
    its own rate, draws a new target every 8 steps on average (a tenth of them: stop), and is
    recorded after ``HISTORY`` steps of the same, so its window starts mid-motion.
    """
    model = LocomotionModel(body, drives, 1.0 / CONTROL_HZ, generator)
    model.reset(torch.arange(drives))
    span = TRACKING_SPAN if tracking else COMMAND_SPAN
    lo = torch.tensor([s[0] for s in span])
    hi = torch.tensor([s[1] for s in span])
    command = torch.zeros(drives, 3)
    target = torch.zeros(drives, 3)
    left = torch.zeros(drives, dtype=torch.long)
    if tracking:
        slo = torch.tensor([s[0] for s in TRACKING_SLEW])
        shi = torch.tensor([s[1] for s in TRACKING_SLEW])
        slew = slo + (shi - slo) * torch.rand(drives, 3, generator=generator)
    warmup = HISTORY if tracking else 0
    out = torch.zeros(drives, HISTORY, 6)
    for t in range(warmup + HISTORY):
        draw = lo + (hi - lo) * torch.rand(drives, 3, generator=generator)
        if tracking:
            new = torch.rand(drives, generator=generator) < 1.0 / 8.0
            stop = torch.rand(drives, 1, generator=generator) < 0.1
            target = torch.where(new[:, None], torch.where(stop, torch.zeros_like(draw), draw), target)
            command = command + torch.maximum(torch.minimum(target - command, slew), -slew)
        else:
            new = left <= 0
            stop = torch.rand(drives, 1, generator=generator) < 0.2
            command = torch.where(new[:, None], torch.where(stop, torch.zeros_like(draw), draw), command)
            left = torch.where(new, torch.randint(3, 16, (drives,), generator=generator), left - 1)
        velocity, _ = model.step(command)
        if t >= warmup:
            out[:, t - warmup, :3] = command  # as sent: the limits show where the executed velocity saturates
            out[:, t - warmup, 3:] = velocity
    return out


def dataset(
    bodies: Sequence[Embodiment], drives: int, seed: int, tracking_share: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Histories (B, HISTORY, 6) and targets (B, len(ESTIMATED)) of ``bodies``.

    Each body drives ``drives`` times: ``round(drives * tracking_share)`` tracking drives
    after its calibration drives (``drive``).
    """
    g = torch.Generator().manual_seed(seed)
    n_track = int(round(drives * tracking_share))
    xs, ys = [], []
    for body in bodies:
        if drives - n_track:
            xs.append(drive(body, drives - n_track, g))
        if n_track:
            xs.append(drive(body, n_track, g, tracking=True))
        ys.append(targets(body).expand(drives, -1))
    return torch.cat(xs), torch.cat(ys)


def train_estimator(cfg: EstimatorCfg, bodies: Sequence[Embodiment] | None = None) -> BodyEstimator:
    """An estimator trained on ``bodies`` (default: ``cfg.bodies`` random ones of every kind)."""
    torch.manual_seed(cfg.seed)
    bodies = list(bodies) if bodies is not None else sample_bodies(cfg.bodies, seed=cfg.seed)
    x, y = dataset(bodies, cfg.drives, cfg.seed, cfg.tracking_share)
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
