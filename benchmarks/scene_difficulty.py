"""How often the straight line to a sampled goal is blocked, per scene family and embodiment.

A task is "blocked" when the straight segment from start to goal leaves the embodiment's
traversable space (centre-free cells of its own occupancy grid), so a policy that just
drives at the goal fails and vision is needed. Prints one JSON object per (family, robot).

    python benchmarks/scene_difficulty.py [--tasks 1000] [--pool 8]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from compass.sim.env import NavVecEnv, SimCfg
from compass.sim.scenes import EVAL_FAMILIES


def blocked_fraction(family: str, embodiment: str, tasks: int, pool: int, seed: int) -> float:
    """Fraction of ``tasks`` sampled start/goal pairs whose straight route is blocked."""
    n = 100
    env = NavVecEnv(
        SimCfg(num_envs=n, scene=family, embodiment=embodiment, pool_size=pool, render=False, seed=seed)
    )
    blocked = 0
    for _ in range(max(1, tasks // n)):
        env.reset()
        blocked += int(env.route_blocked.sum())  # straight line leaves the robot's traversable cells
    return blocked / (max(1, tasks // n) * n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--pool", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--families", default=",".join((*EVAL_FAMILIES, "hospital")))
    parser.add_argument("--embodiments", default="carter,h1,g1,spot,digit")
    args = parser.parse_args()
    for family in args.families.split(","):
        for emb in args.embodiments.split(","):
            frac = blocked_fraction(family, emb, args.tasks, args.pool, args.seed)
            print(
                json.dumps(
                    {
                        "scene": family,
                        "embodiment": emb,
                        "tasks": args.tasks,
                        "blocked_fraction": round(frac, 4),
                    }
                )
            )


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
