"""Stage-1 speed: IL training frames/s and one-env inference latency of the base policy.

Training runs ``sequence_losses`` + backward + AdamW on random (B, T) batches of the default
model (64x96 images) with all cores (``--threads N``: N); inference times ``BaseNavigator.step`` for one env on
one CPU thread (the deploy case). Prints one JSON object.

    python benchmarks/il_throughput.py [--steps 20]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable

import numpy as np
import torch

from compass import threads
from compass.models.config import WorldModelCfg
from compass.models.world_model import BaseNavigator
from compass.train.config import ILCfg
from compass.train.il import sequence_losses


def random_batch(b: int, t: int, mc: WorldModelCfg) -> dict[str, torch.Tensor]:
    """A random (B, T) training batch of the IL fields, at the model's image size."""
    h, w = mc.image_height, mc.image_width
    return {
        "rgb": torch.randint(0, 255, (b, t, h, w, 3), dtype=torch.uint8),
        "semantics": torch.randint(0, 8, (b, t, h, w), dtype=torch.uint8),
        "speed": torch.randn(b, t, 3),
        "route": torch.randn(b, t, 10, 4),
        "route_mask": torch.ones(b, t, 10, dtype=torch.bool),
        "prev_action": torch.randn(b, t, 3),
        "action": torch.randn(b, t, 3),
        "path": torch.randn(b, t, 5, 2),
    }


def timed_il_steps(
    steps: int, before_step: Callable[[], int] = threads.adapt, warmup: int = 2
) -> tuple[float, list[int]]:
    """Seconds for ``steps`` IL steps of the standard model on one random batch, after ``warmup``.

    ``before_step`` runs before each step, as ``threads.adapt`` does in ``compass.train.il``;
    its values (the pool size) come back for the timed steps.
    """
    cfg, mc = ILCfg(), WorldModelCfg()
    torch.manual_seed(0)
    model = BaseNavigator(mc)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    batch = random_batch(cfg.batch_size, cfg.seq_len, mc)
    values = []
    for i in range(steps + warmup):
        if i == warmup:
            t0 = time.perf_counter()
        values.append(before_step())
        loss = sequence_losses(model, batch, cfg)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    return time.perf_counter() - t0, values[warmup:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--seq", type=int, default=8)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="training threads")
    args = parser.parse_args()
    cfg = ILCfg(batch_size=args.batch, seq_len=args.seq)
    mc = WorldModelCfg()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = BaseNavigator(mc)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    b, t = args.batch, args.seq
    batch = random_batch(b, t, mc)
    for i in range(args.steps + 3):
        if i == 3:
            t0 = time.perf_counter()
        loss = sequence_losses(model, batch, cfg)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    train_fps = args.steps * b * t / (time.perf_counter() - t0)

    torch.set_num_threads(1)
    model.eval()
    state = model.initial_state(1)
    one = {k: v[:1, 0] for k, v in batch.items()}
    times = []
    with torch.no_grad():
        for i in range(230):
            s = time.perf_counter()
            out = model.step(
                state, one["rgb"], one["speed"], one["route"], one["route_mask"], one["prev_action"]
            )
            state = out.state
            if i >= 30:
                times.append(time.perf_counter() - s)
    ms = np.array(times) * 1000
    print(
        json.dumps(
            {
                "train_frames_per_s": round(train_fps, 1),
                "batch": b,
                "seq_len": t,
                "params_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
                "infer_p50_ms_1thread": round(float(np.percentile(ms, 50)), 2),
                "infer_p95_ms_1thread": round(float(np.percentile(ms, 95)), 2),
                "cpus": os.cpu_count(),
            }
        )
    )


if __name__ == "__main__":
    main()
