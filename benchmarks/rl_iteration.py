"""Cost of one residual-PPO iteration (rollout + update) for each critic.

Trains a few iterations of the preset's residual PPO (its envs, steps and epochs) on one
robot with the MLP critic and with the depth critic at the given pooling factors, and
prints one JSON object per critic with the median seconds per iteration (the first
iteration is left out as warm-up), the env-steps per second of the whole loop (rollout of
simulator + frozen base + actor, and the PPO update) and the ratio to the MLP critic:

    python benchmarks/rl_iteration.py --base runs/standard/il [--pools 4,1] [--iterations 4]

``--bodies K`` also times the MLP-critic loop on the first K random bodies of the zero-shot
stage (``ZeroShotCfg``: kinds in turn, none near a shipped robot), each with its ratio to
``--embodiment``: what one body's specialist costs per iteration against a shipped robot's.
``--pools ''`` skips the depth critics.

``--breakdown`` instead profiles the MLP-critic loop (cProfile, set-up left out) and prints
the share of the loop's time in each part: the simulator's step (its ray casting, shading and
task drawing with A* planning inside it), the frozen base's forward pass and the PPO update.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import json
import os
import pstats
import statistics
import tempfile
import time
from pathlib import Path

from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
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


PARTS = {
    "sim_step": ("compass/sim/env.py", "step"),
    "sim_render": ("compass/sim/env.py", "_render"),
    "sim_ray_cast": ("compass/sim/raycast.py", "cast"),
    "sim_shade": ("compass/sim/camera.py", "shade"),
    "sim_task_drawing": ("compass/sim/tasks.py", "draw_task"),
    "sim_route_planning": ("compass/sim/planner.py", "plan"),
    "base_forward": ("compass/models/world_model.py", "step"),
    "ppo_update": ("rsl_rl/algorithms/ppo.py", "update"),
}
"""Functions whose cumulative time is reported (the sim_* parts are inside ``sim_step``)."""


def breakdown(base: str, cfg, iterations: int) -> dict:
    """Cumulative seconds and shares of the training loop (after set-up) per part in ``PARTS``."""
    stamps: list[float] = []
    profile = cProfile.Profile()

    def lap(i: int, stats: dict) -> None:
        stamps.append(time.perf_counter())
        if i == 1:  # the first iteration's end: profile from here (set-up and warm-up left out)
            profile.enable()

    with tempfile.TemporaryDirectory() as out:
        run = dataclasses.replace(cfg, iterations=iterations + 1, checkpoint_every=10**6)
        train_residual(base, out, run, show_progress=False, on_iteration=lap)
    profile.disable()
    loop = stamps[-1] - stamps[0]
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    row: dict = {"iterations": iterations, "loop_s": round(loop, 2)}
    for part, (file, name) in PARTS.items():
        cum = sum(v[3] for (f, _, fn), v in stats.items() if f.endswith(file) and fn == name)
        row[f"{part}_s"] = round(cum, 2)
        row[f"{part}_share"] = round(cum / loop, 3)
    return row


def _random_bodies(preset: str, n: int) -> list[Path]:
    """The first ``n`` bodies the zero-shot stage would train, written to a temporary folder."""
    from compass.pipeline.zero_shot import random_bodies
    from compass.sim.bodies import save_body

    if n == 0:
        return []
    bodies = random_bodies(dataclasses.replace(get_preset(preset).zero_shot_cfg, bodies=(n,)))
    folder = Path(tempfile.mkdtemp(prefix="bodies_"))
    return [save_body(b, folder) for b in bodies]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="runs/standard/il")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--embodiment", default="h1")
    parser.add_argument("--pools", default="4,1", help="depth-critic pooling factors to time")
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--route", default=None, help="SimCfg.route (default: the preset's)")
    parser.add_argument("--breakdown", action="store_true", help="where the MLP-critic loop's time goes")
    parser.add_argument("--bodies", type=int, default=0, help="also time this many zero-shot random bodies")
    args = parser.parse_args()
    cfg = dataclasses.replace(get_preset(args.preset).rl, embodiment=args.embodiment)
    if args.route is not None:
        cfg = dataclasses.replace(cfg, route=args.route)
    if args.breakdown:
        row = breakdown(args.base, cfg, args.iterations)
        steps = cfg.num_envs * cfg.steps_per_env * args.iterations
        print(json.dumps({**row, "env_steps_per_s": round(steps / row["loop_s"]), "preset": args.preset,
                          "embodiment": args.embodiment, "num_envs": cfg.num_envs, "cpus": os.cpu_count()}))  # fmt: skip
        return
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
    for path in _random_bodies(args.preset, args.bodies):
        s = seconds_per_iteration(args.base, dataclasses.replace(cfg, embodiment=str(path)), args.iterations)
        row = {"critic": "mlp", "s_per_iteration": round(s, 2), "env_steps_per_s": round(steps / s)}
        print(json.dumps({**row, "ratio": round(s / mlp, 2), **common, "embodiment": path.stem}), flush=True)
    for pool in (int(p) for p in args.pools.split(",") if p):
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
