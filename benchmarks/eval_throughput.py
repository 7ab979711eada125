"""Closed-loop evaluation cost: wall time per cell, as ``compass pipeline`` evaluates.

Evaluates one policy folder (base, specialist or generalist) on each robot and scene
with the preset's trial counts, batch size and camera, and prints one JSON object per
cell and a total. Run it on two checkouts to compare evaluation schemes:

    python benchmarks/eval_throughput.py --policy runs/standard/il [--embodiments h1,spot] [--num-envs 64]

``--collision-check off`` drives without the preset's collision check: with and without it on
the same cells, ``sim_s`` (simulated seconds) and ``sim_s_per_wall_s`` split what the check
costs into longer episodes and a dearer step.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

from compass import threads
from compass.eval.cells import evaluate_preset_scene
from compass.policies.closed_loop import policy_setup
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="runs/standard/il")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--embodiments", default="h1,spot")
    parser.add_argument(
        "--scenes", default=None, help="comma list (default: the preset's, held out included)"
    )
    parser.add_argument("--num-envs", type=int, default=None, help="envs per cell (default: the preset's)")
    parser.add_argument(
        "--collision-check", choices=("on", "off"), default=None, help="default: the preset's (on)"
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="CPU threads (default: all; the pipeline's jobs: 1)"
    )
    args = parser.parse_args()
    if args.threads is not None:
        threads.configure(args.threads)
    cfg = get_preset(args.preset)
    e = cfg.eval
    if args.collision_check is not None:
        e = dataclasses.replace(e, collision_check=args.collision_check == "on")
    num_envs = args.num_envs or e.num_envs
    scenes = args.scenes.split(",") if args.scenes else [*e.scenes, *e.held_out_scenes]
    name, factory, _, trained_route = policy_setup(args.policy)
    route = e.route or trained_route  # as the pipeline: each model on the route it was trained on
    camera = cfg.camera
    total, trials_total = 0.0, 0
    for embodiment in args.embodiments.split(","):
        for scene in scenes:
            trials = e.trials_for(scene)
            t0 = time.perf_counter()
            res, records = evaluate_preset_scene(
                factory, e, camera, embodiment, scene, trials, route, num_envs=num_envs, show_progress=False
            )
            wall = time.perf_counter() - t0
            total += wall
            trials_total += res.trials
            sim_s = sum(r["travel_time"] for r in records)
            cell = {"model": name, "embodiment": embodiment, "scene": scene, "trials": res.trials}
            print(json.dumps({**cell, "collision_check": e.collision_check, "wall_s": round(wall, 2),
                              "sim_s": round(sim_s, 1), "sim_s_per_wall_s": round(sim_s / wall, 1),
                              "sr": res.sr}), flush=True)  # fmt: skip
    summary = {
        "total_wall_s": round(total, 1),
        "trials": trials_total,
        "trials_per_s": round(trials_total / total, 2),
    }
    print(json.dumps({**summary, "num_envs": num_envs, "cpus": os.cpu_count()}), flush=True)


if __name__ == "__main__":
    main()
