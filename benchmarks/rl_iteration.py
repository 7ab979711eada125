"""Cost of one residual-PPO iteration (rollout + update) for each critic.

Trains a few iterations of the preset's residual PPO (its envs, steps and epochs) on one
robot with the MLP critic and with the depth critic at the given pooling factors, and
prints one JSON object per critic with the median seconds per iteration (the first
iteration is left out as warm-up), the env-steps per second of the whole loop (rollout of
simulator + frozen base + actor, and the PPO update) and the ratio to the MLP critic:

    python benchmarks/rl_iteration.py --base runs/standard/il [--pools 4,1] [--iterations 4]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import tempfile
import time

from compass.presets import get_preset
from compass.train.residual_rl import train_residual


def seconds_per_iteration(base: str, cfg, iterations: int) -> float:
    """Median wall seconds per iteration after the first."""
    stamps: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        run = dataclasses.replace(cfg, iterations=iterations, checkpoint_every=10**6)
        t0 = time.perf_counter()
        stamps.append(t0)
        train_residual(
            base, out, run, show_progress=False, on_iteration=lambda i, s: stamps.append(time.perf_counter())
        )
    laps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    return statistics.median(laps[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="runs/standard/il")
    parser.add_argument("--preset", default="standard")
    parser.add_argument("--embodiment", default="h1")
    parser.add_argument("--pools", default="4,1", help="depth-critic pooling factors to time")
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--route", default=None, help="SimCfg.route (default: the preset's)")
    args = parser.parse_args()
    cfg = dataclasses.replace(get_preset(args.preset).rl, embodiment=args.embodiment)
    if args.route is not None:
        cfg = dataclasses.replace(cfg, route=args.route)
    mlp = seconds_per_iteration(args.base, cfg, args.iterations)
    common = {
        "preset": args.preset,
        "embodiment": args.embodiment,
        "num_envs": cfg.num_envs,
        "cpus": os.cpu_count(),
    }
    steps = cfg.num_envs * cfg.steps_per_env
    row = {
        "critic": "mlp",
        "s_per_iteration": round(mlp, 2),
        "env_steps_per_s": round(steps / mlp),
        "ratio": 1.0,
    }
    print(json.dumps({**row, **common, "route": cfg.route}), flush=True)
    for pool in (int(p) for p in args.pools.split(",")):
        depth_cfg = dataclasses.replace(cfg, depth_critic=True, depth_critic_pool=pool)
        s = seconds_per_iteration(args.base, depth_cfg, args.iterations)
        row = {
            "critic": f"depth (pool {pool})",
            "s_per_iteration": round(s, 2),
            "env_steps_per_s": round(steps / s),
            "ratio": round(s / mlp, 2),
        }
        print(json.dumps({**row, **common}), flush=True)


if __name__ == "__main__":
    main()
