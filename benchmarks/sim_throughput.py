"""Simulator throughput: env-steps per second and the ray engine's share of a step.

Prints one JSON object per env count. Each step includes locomotion, collision, rewards,
auto-resets and rendering RGB + depth + semantics for every env. ``--bodies K`` steps K random
bodies (``compass.sim.bodies.sample_bodies``, seed 0) as one batch (``compass.sim.mix.BodyMix``:
each body gets num_envs / K envs and its own scene instances) instead of one robot:

    python benchmarks/sim_throughput.py [--envs 1,8,64,256] [--seconds 3]
    python benchmarks/sim_throughput.py --envs 64 --bodies 16 --seconds 10
    python benchmarks/sim_throughput.py --envs 64 --seconds 10 --route planned   # the planner's cost: vs replanned
    python benchmarks/sim_throughput.py --envs 1,64 --embodiment h1 --collision-check   # the check's cost
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch

from compass.sim.bodies import sample_bodies
from compass.sim.env import NavVecEnv
from compass.sim.mix import BodyMix
from compass.sim.simcfg import ROUTE_KINDS, CameraCfg, SimCfg


def measure(
    num_envs: int,
    seconds: float,
    scene: str,
    height: int,
    width: int,
    embodiment: str,
    bodies: int = 0,
    route: str = "replanned",
    scan: bool = False,
    collision_check: bool = False,
) -> dict:
    """Step ``num_envs`` envs with a forward-driving policy for about ``seconds`` (``bodies`` > 0: a mix).

    ``plan_fraction``: the share of the time spent sensing and planning routes (``route``);
    ``scan_fraction``: the costmap scan's, with ``scan``; ``check_fraction``: the collision
    check's, with ``collision_check``.
    """
    cfg = SimCfg(
        num_envs=num_envs,
        scene=scene,
        embodiment=embodiment,
        pool_size=max(8, bodies),
        camera=CameraCfg(height, width),
        route=route,  # type: ignore[arg-type]
        scan=scan,
        collision_check=collision_check,
    )
    t_build = time.perf_counter()
    env = BodyMix(cfg, sample_bodies(bodies, seed=0)) if bodies else NavVecEnv(cfg)
    build_s = time.perf_counter() - t_build
    parts = env.envs if isinstance(env, BodyMix) else [env]
    env.reset()
    g = torch.Generator().manual_seed(0)
    actions = torch.zeros(num_envs, 3)
    for _ in range(5):  # warm up (numba compile, allocator)
        env.step(actions)
    for part in parts:
        part.timing.update(ray_s=0.0, render_s=0.0, step_s=0.0, plan_s=0.0, scan_s=0.0, check_s=0.0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or steps < 3:
        actions = torch.rand(num_envs, 3, generator=g) * torch.tensor([1.2, 0.2, 1.0]) - torch.tensor(
            [0.2, 0.1, 0.5]
        )
        env.step(actions)
        steps += 1
    elapsed = time.perf_counter() - t0
    env.close()
    return {
        "num_envs": num_envs,
        "steps_per_s": round(steps * num_envs / elapsed, 1),
        "ray_fraction": round(sum(p.timing["ray_s"] for p in parts) / elapsed, 3),
        "render_fraction": round(sum(p.timing["render_s"] for p in parts) / elapsed, 3),
        "plan_fraction": round(sum(p.timing["plan_s"] for p in parts) / elapsed, 3),
        "scan_fraction": round(sum(p.timing["scan_s"] for p in parts) / elapsed, 4),
        "check_fraction": round(sum(p.timing["check_s"] for p in parts) / elapsed, 4),
        "plan_ms_per_env_step": round(1000 * sum(p.timing["plan_s"] for p in parts) / (steps * num_envs), 3),
        "route": route,
        "build_s": round(build_s, 2),
        "bodies": bodies or 1,
        "height": height,
        "width": width,
        "scene": scene,
        "embodiment": embodiment if not bodies else f"{bodies} random bodies",
        "cpus": os.cpu_count(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", default="1,8,64,256")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--scene", default="training_mix")
    parser.add_argument("--embodiment", default="carter")
    parser.add_argument("--height", type=int, default=64)
    parser.add_argument("--width", type=int, default=96)
    parser.add_argument("--bodies", type=int, default=0, help="step this many random bodies as one batch")
    parser.add_argument(
        "--route",
        choices=ROUTE_KINDS,
        default="replanned",
        help="SimCfg.route (the planner's cost is plan_fraction)",
    )
    parser.add_argument("--scan", action="store_true", help="also observe the costmap scan (scan_fraction)")
    parser.add_argument(
        "--collision-check",
        action="store_true",
        help="check each command first (SimCfg.collision_check; check_fraction)",
    )
    args = parser.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    for n in (int(x) for x in args.envs.split(",")):
        print(
            json.dumps(
                measure(
                    n,
                    args.seconds,
                    args.scene,
                    args.height,
                    args.width,
                    args.embodiment,
                    args.bodies,
                    args.route,
                    args.scan,
                    args.collision_check,
                )
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
