"""How often a task needs more than its route shows, per scene family and embodiment.

Two numbers per (family, robot), over sampled start/goal pairs:

- ``map_blocked_fraction``: the route planned on the building's map (A* on the robot's own
  inflated grid of a map that misses or misplaces movable objects, the default task) runs
  into something the map does not show, so the camera must find the way round;
- ``straight_blocked_fraction``: the straight line start -> goal (the paper's route) leaves
  the robot's traversable cells, so a policy that drives at the goal fails.

With ``--detours``, how far the way round is for the blocked map routes: the A* path on the
true map (same planner, same inflation) is planned for each of them, and
``detour_within_1m`` / ``detour_within_2m`` are the shares of blocked tasks whose true path
never leaves 1 / 2 m of the map route (a sidestep the camera can see), ``detour_extra_m`` the
median of (true path length - map route length) and ``detour_unreachable`` the share with
no true path.

Prints one JSON object per (family, robot).

    python benchmarks/scene_difficulty.py [--tasks 1000] [--pool 8] [--mismatch 0.5] [--blocked-share 0.5] [--detours]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from compass.sim.astar import cost_map, plan_path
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
    detours: bool = False,
) -> dict[str, float]:
    """Shares of ``tasks`` sampled tasks whose planned / straight route is blocked (and detours)."""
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
    ways: list[tuple[float, float] | None] = []
    costs: dict[int, np.ndarray] = {}
    for _ in range(rounds):
        env.reset()
        straight += int(env.route_blocked.sum())
        planned += int(env.map_blocked.sum())
        if detours:
            ways += [_detour(env, int(i), costs) for i in np.flatnonzero(env.map_blocked.numpy())]
    unmapped = sum(inst.unmapped.size for inst in env.instances) / len(env.instances)
    out = {
        "map_blocked_fraction": round(planned / (rounds * n), 4),
        "straight_blocked_fraction": round(straight / (rounds * n), 4),
        "unmapped_objects_per_scene": round(unmapped, 1),
    }
    if detours:
        found = np.array([w for w in ways if w is not None]).reshape(-1, 2)
        share = max(1, len(ways))
        out |= {
            "detour_within_1m": round(float((found[:, 1] <= 1.0).sum()) / share, 4),
            "detour_within_2m": round(float((found[:, 1] <= 2.0).sum()) / share, 4),
            "detour_extra_m": round(float(np.median(found[:, 0])), 2) if len(found) else float("nan"),
            "detour_unreachable": round((len(ways) - len(found)) / share, 4),
        }
    return out


def _detour(env: NavVecEnv, i: int, costs: dict[int, np.ndarray]) -> tuple[float, float] | None:
    """(extra length m, furthest distance m from the map route) of env ``i``'s true-map path.

    ``costs`` caches each instance's true-map cost grid.
    """
    assert env.planner is not None
    k = int(env.instance[i])
    inst = env.instances[k]
    route = env.planner.paths[i]
    assert route is not None
    if k not in costs:
        costs[k] = cost_map(inst.omap, env.planner.inflation)
    cost = costs[k]
    true = plan_path(inst.omap, cost, route[0], env.goal[i].numpy().astype(np.float64))
    if true is None:
        return None
    return _length(true) - _length(route), float(_distance_to_polyline(true, route).max())


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _distance_to_polyline(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """(K,) distance from each point (K, 2) to the polyline ``path`` (M, 2)."""
    a, ab = path[:-1], np.diff(path, axis=0)
    t = ((points[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum((ab**2).sum(-1), 1e-12)
    nearest = a[None] + t.clip(0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=-1).min(axis=1)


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
    parser.add_argument(
        "--detours", action="store_true", help="also how far the true-map way round a blocked route is"
    )
    parser.add_argument("--families", default=",".join((*EVAL_FAMILIES, *HELD_OUT_FAMILIES)))
    parser.add_argument("--embodiments", default="carter,h1,g1,spot,digit")
    args = parser.parse_args()
    for family in args.families.split(","):
        for emb in args.embodiments.split(","):
            fr = blocked_fractions(
                family, emb, args.tasks, args.pool, args.seed, args.mismatch, args.blocked_share, args.detours
            )
            print(json.dumps({"scene": family, "embodiment": emb, "tasks": args.tasks, **fr}), flush=True)


if __name__ == "__main__":
    main()
