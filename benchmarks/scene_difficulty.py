"""How often a task needs more than its route shows, per scene family and embodiment.

Two numbers per (family, robot), over sampled start/goal pairs:

- ``map_blocked_fraction``: the route planned on the building's map (A* on the robot's own
  inflated grid of a map that misses or misplaces movable objects, the default task) runs
  into something the map does not show, so the camera must find the way round;
- ``straight_blocked_fraction``: the straight line start -> goal (the paper's route) leaves
  the robot's traversable cells, so a policy that drives at the goal fails.

Prints one JSON object per (family, robot).

    python benchmarks/scene_difficulty.py [--tasks 1000] [--pool 8] [--mismatch 0.5] [--blocked-share 0.5]
"""

from __future__ import annotations

import argparse
import json

from compass.sim.env import NavVecEnv
from compass.sim.scenes import EVAL_FAMILIES, HELD_OUT_FAMILIES
from compass.sim.simcfg import SimCfg


def blocked_fractions(
    family: str,
    embodiment: str,
    tasks: int,
    pool: int,
    seed: int,
    mismatch: float | None,
    blocked_share: float | None = None,
) -> dict[str, float]:
    """Shares of ``tasks`` sampled tasks whose planned / straight route is blocked."""
    n = 100
    cfg = SimCfg(
        num_envs=n,
        scene=family,
        embodiment=embodiment,
        pool_size=pool,
        render=False,
        seed=seed,
        route="planned",
        map_mismatch=mismatch,
        blocked_share=blocked_share,
    )
    env = NavVecEnv(cfg)
    rounds = max(1, tasks // n)
    straight = planned = 0
    for _ in range(rounds):
        env.reset()
        straight += int(env.route_blocked.sum())
        planned += int(env.map_blocked.sum())
    unmapped = sum(inst.unmapped.size for inst in env.instances) / len(env.instances)
    return {
        "map_blocked_fraction": round(planned / (rounds * n), 4),
        "straight_blocked_fraction": round(straight / (rounds * n), 4),
        "unmapped_objects_per_scene": round(unmapped, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=1000)
    parser.add_argument("--pool", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mismatch", type=float, default=None, help="map mismatch (default: per family)")
    parser.add_argument(
        "--blocked-share",
        type=float,
        default=None,
        help="draw tasks as training does (SimCfg.blocked_share, e.g. 0.5; default: as they come)",
    )
    parser.add_argument("--families", default=",".join((*EVAL_FAMILIES, *HELD_OUT_FAMILIES)))
    parser.add_argument("--embodiments", default="carter,h1,g1,spot,digit")
    args = parser.parse_args()
    for family in args.families.split(","):
        for emb in args.embodiments.split(","):
            fr = blocked_fractions(
                family, emb, args.tasks, args.pool, args.seed, args.mismatch, args.blocked_share
            )
            print(json.dumps({"scene": family, "embodiment": emb, "tasks": args.tasks, **fr}), flush=True)


if __name__ == "__main__":
    main()
