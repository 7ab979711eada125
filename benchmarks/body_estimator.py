"""How well the body estimator reads a body's dynamic embedding fields (prints JSON lines).

Trains ``compass.models.body_estimator`` on random bodies, then drives held-out random
bodies (another seed) and the five shipped robots and prints, per field of ``ESTIMATED`` and
in its own units, the estimator's mean absolute error over the held-out bodies beside the
error of the best constant guess (their mean), on each kind of drive (calibration: steps
beyond the limits; tracking: smooth commands, as a policy sends them), then each shipped
robot's estimate beside its declared value. The estimate of a body is the mean over its
``--drives`` 3-second drives.

With ``--replay RUN`` each shipped robot is also read from the commands a navigation policy
really sent: windows of the run's recorded specialist episodes (``RUN/data/<robot>.h5``;
Digit, which has no specialist, replays H1's), fed through the robot's locomotion model after
3 s of the same commands, as the generalist's own commands reach the estimator in a
deployment.

    python benchmarks/body_estimator.py
    python benchmarks/body_estimator.py --tracking-share 0 --replay runs/standard   # calibration drives only
    python benchmarks/body_estimator.py --bodies 768 --steps 6000 --held-out 192
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from compass import threads
from compass.data.specialists import load_specialist_data
from compass.interface import CONTROL_HZ
from compass.models.body_estimator import (
    ESTIMATED,
    HISTORY,
    INDEX,
    BodyEstimator,
    estimate,
    targets,
    to_units,
)
from compass.sim.bodies import FEATURE_HI, FEATURE_LO, sample_bodies
from compass.sim.embodiments import Embodiment, builtin_embodiments, get_embodiment
from compass.sim.locomotion import LocomotionModel
from compass.train.body_estimator import dataset, train_estimator
from compass.train.config import EstimatorCfg

REPLAY_DATA = {"digit": "h1"}
"""Shipped robots without a specialist dataset, and whose recorded commands they replay."""


def held_out_errors(model: BodyEstimator, held: list[Embodiment], drives: int, seed: int, share: float):
    """Per-field mean absolute errors (units) of the estimator and of the constant guess."""
    x, y = dataset(held, drives, seed=seed, tracking_share=share)
    with torch.no_grad():
        pred = model(x).view(len(held), drives, -1).mean(1).clamp(0, 1)
    truth = y.view(len(held), drives, -1)[:, 0]
    span = torch.tensor((FEATURE_HI - FEATURE_LO)[INDEX], dtype=torch.float32)
    err = ((pred - truth).abs() * span).mean(0)
    const = ((truth - truth.mean(0)).abs() * span).mean(0)
    return (
        {f: round(float(e), 3) for f, e in zip(ESTIMATED, err, strict=True)},
        {f: round(float(e), 3) for f, e in zip(ESTIMATED, const, strict=True)},
    )


def replay(body: Embodiment, data: Path, windows: int = 256, seed: int = 0) -> torch.Tensor:
    """(windows, HISTORY, 6) histories of ``body`` driven by recorded commands (``data``'s actions).

    Each window replays 2 * HISTORY consecutive commands of one episode from rest and keeps
    the second half, so the robot is in motion when the window starts.
    """
    arrays, _ = load_specialist_data(data, ("action", "episode"))
    actions, episodes = arrays["action"], arrays["episode"]
    starts = []
    for e in np.unique(episodes):
        idx = np.flatnonzero(episodes == e)
        if len(idx) >= 2 * HISTORY:
            starts += list(idx[: len(idx) - 2 * HISTORY + 1])
    if not starts:
        raise SystemExit(f"body_estimator.py: error: {data}: no episode of {2 * HISTORY} steps to replay")
    rng = np.random.default_rng(seed)
    pick = rng.choice(starts, size=min(windows, len(starts)), replace=False)
    command = torch.tensor(np.stack([actions[s : s + 2 * HISTORY] for s in pick]), dtype=torch.float32)
    loco = LocomotionModel(body, len(pick), 1.0 / CONTROL_HZ, torch.Generator().manual_seed(seed))
    loco.reset(torch.arange(len(pick)))
    out = torch.zeros(len(pick), HISTORY, 6)
    for t in range(2 * HISTORY):
        velocity, _ = loco.step(command[:, t])
        if t >= HISTORY:
            out[:, t - HISTORY, :3] = command[:, t]
            out[:, t - HISTORY, 3:] = velocity
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    d = EstimatorCfg()
    parser.add_argument("--bodies", type=int, default=d.bodies)
    parser.add_argument("--drives", type=int, default=d.drives)
    parser.add_argument("--steps", type=int, default=d.steps)
    parser.add_argument("--tracking-share", type=float, default=d.tracking_share)
    parser.add_argument("--held-out", type=int, default=96, help="random bodies it never saw")
    parser.add_argument("--replay", type=Path, help="a run folder: also read its recorded commands")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    threads.configure(args.threads)  # PyTorch and numba together (compass.threads)
    try:
        cfg = EstimatorCfg(
            bodies=args.bodies,
            drives=args.drives,
            steps=args.steps,
            seed=args.seed,
            tracking_share=args.tracking_share,
        )
    except ValueError as e:
        parser.error(str(e))
    t0 = time.perf_counter()
    model = train_estimator(cfg)
    train_s = time.perf_counter() - t0
    held = sample_bodies(args.held_out, seed=1000 + args.seed)
    errors = {}
    for style, share in (("calibration", 0.0), ("tracking", 1.0)):
        mae, const = held_out_errors(model, held, cfg.drives, 1000 + args.seed, share)
        errors[style] = {"mae": mae, "mae_of_the_mean": const}
    print(
        json.dumps(
            {
                "trained_on_bodies": cfg.bodies,
                "drives": cfg.drives,
                "tracking_share": cfg.tracking_share,
                "steps": cfg.steps,
                "train_s": round(train_s, 1),
                "threads": args.threads,
                "held_out_bodies": len(held),
                **errors,
            }
        )
    )
    for name in builtin_embodiments():
        body = get_embodiment(name)
        reads = {
            style: to_units(estimate(model, dataset([body], cfg.drives, 2000 + args.seed, share)[0]))
            for style, share in (("calibration", 0.0), ("tracking", 1.0))
        }
        if args.replay is not None:
            reads["replayed"] = to_units(
                estimate(model, replay(body, args.replay / "data" / f"{REPLAY_DATA.get(name, name)}.h5"))
            )
        row = {"robot": name, "declared": {k: round(v, 3) for k, v in to_units(targets(body)).items()}}
        row.update({style: {k: round(v, 3) for k, v in got.items()} for style, got in reads.items()})
        print(json.dumps(row))


if __name__ == "__main__":
    main()
