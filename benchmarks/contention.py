"""A busy CPU: demos, IL training and evaluation throughput alone and beside other load.

Each workload runs in a fresh process doing a fixed amount of work (the pipeline's code,
the standard model and camera) and reports its rate after a warm-up:

- ``demos``: the teacher records demonstrations (episodes/s);
- ``il``: IL training steps on random batches of the standard size (steps/s);
- ``eval``: the base policy in closed loop, 16 envs (env-steps/s).

Conditions: ``alone``; ``one_cpu`` (pinned to one CPU with 1 thread: the basis of the
prediction); beside one and two busy loops (``busy1``, ``busy2``); beside a second process
running the same workload (``twin``). The fair-share prediction gives each CPU-bound process
an equal share of the C CPUs: C/(k+1) for k others, so on 2 CPUs beside one busy loop or
a twin the workload has one CPU, beside two busy loops 2/3 of one. Goal: measured slowdown
within 1.3x of that prediction. Prints one JSON object per (workload, condition) and a
summary.

    python benchmarks/contention.py [--workloads demos,il,eval] [--scale 1.0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from compass import SPIN_COUNT  # sets compass's OpenMP spin count, which the workers inherit

UNITS = {"demos": "episodes/s", "il": "steps/s", "eval": "env-steps/s"}


# ----------------------------------------------------------------------------- workers
def _demos(scale: float) -> float:
    from compass.data.config import RecordCfg
    from compass.data.demos import record_demos

    episodes = max(4, int(24 * scale))
    stamps: list[tuple[float, int]] = []
    cfg = RecordCfg(episodes=episodes, num_envs=8, pool_size=2, scene="training_mix")
    with tempfile.TemporaryDirectory() as tmp:
        record_demos(
            cfg, Path(tmp) / "d.h5", progress=lambda done, _: stamps.append((time.perf_counter(), done))
        )
    (t0, n0), (t1, n1) = stamps[0], stamps[-1]  # from the first finished episode: set-up excluded
    return (n1 - n0) / (t1 - t0)


def _il(scale: float) -> float:
    from il_throughput import timed_il_steps  # benchmarks/, next to this script

    steps = max(4, int(30 * scale))
    seconds, _ = timed_il_steps(steps)  # threads.adapt() each step, as compass.train.il does
    return steps / seconds


def _eval(scale: float) -> float:
    import torch

    from compass import threads
    from compass.models.config import WorldModelCfg
    from compass.models.world_model import BaseNavigator
    from compass.policies.closed_loop import BasePolicy
    from compass.sim.env import NavVecEnv
    from compass.sim.simcfg import CameraCfg, SimCfg

    mc = WorldModelCfg()
    torch.manual_seed(0)
    env = NavVecEnv(
        SimCfg(num_envs=16, embodiment="h1", scene="training_mix", pool_size=4,
               camera=CameraCfg(mc.image_height, mc.image_width), final_observation=False)
    )  # fmt: skip
    policy = BasePolicy(BaseNavigator(mc), env.num_envs)
    obs, _ = env.reset()
    steps = max(8, int(120 * scale))
    for i in range(steps + 5):
        if i == 5:
            t0 = time.perf_counter()
        threads.adapt()  # as compass.eval.evaluate's loop does each step
        action = policy.step(obs).action
        obs, _, term, trunc, _ = env.step(action)
        policy.reset(term | trunc)
    env.close()
    return steps * env.num_envs / (time.perf_counter() - t0)


WORKERS = {"demos": _demos, "il": _il, "eval": _eval}


def _worker(name: str, scale: float) -> None:
    from compass import threads

    threads.configure()
    print(json.dumps({"rate": WORKERS[name](scale), "threads": threads.pool_threads()}), flush=True)


# ----------------------------------------------------------------------------- driver
def _spawn(
    name: str, scale: float, env: dict[str, str] | None = None, pin: str | None = None
) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--worker", name, "--scale", str(scale)]
    if pin is not None:
        cmd = ["taskset", "-c", pin, *cmd]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})


def _rate(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"worker failed with status {proc.returncode}")
    return float(json.loads(out.strip().splitlines()[-1])["rate"])


def _busy_loops(k: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(k)]


def _measure(name: str, condition: str, scale: float) -> float:
    if condition == "one_cpu":
        return _rate(_spawn(name, scale, {"COMPASS_THREADS": "1"}, pin="0"))
    hogs = _busy_loops({"busy1": 1, "busy2": 2}.get(condition, 0))
    try:
        if condition == "twin":
            first, second = _spawn(name, scale), _spawn(name, scale)
            rate = _rate(first)
            _rate(second)
            return rate
        return _rate(_spawn(name, scale))
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workloads", default="demos,il,eval")
    parser.add_argument("--conditions", default="alone,one_cpu,busy1,busy2,twin")
    parser.add_argument("--scale", type=float, default=1.0, help="work per measurement (1.0: 10-40 s alone)")
    parser.add_argument(
        "--omp-wait-policy",
        default=None,
        help="OMP_WAIT_POLICY of the workers, PASSIVE or ACTIVE (PASSIVE: how compass ran before; "
        "default: unset, so compass's spin count applies)",
    )
    parser.add_argument(
        "--spin-count",
        default=None,
        help="GOMP_SPINCOUNT of the workers: how long an OpenMP thread spins before it sleeps "
        f"(default: compass's own, {SPIN_COUNT}; libgomp's own default is 300000)",
    )
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.omp_wait_policy is not None:  # inherited by every worker
        os.environ["OMP_WAIT_POLICY"] = args.omp_wait_policy
        os.environ.pop("GOMP_SPINCOUNT", None)  # the policy's own spin count, not compass's
    if args.spin_count is not None:
        os.environ["GOMP_SPINCOUNT"] = args.spin_count
    if args.worker:
        _worker(args.worker, args.scale)
        return
    from compass.threads import available_cpus

    cpus = available_cpus()
    conditions = args.conditions.split(",")
    summary = []
    for name in args.workloads.split(","):
        rates = {c: _measure(name, c, args.scale) for c in conditions}
        for c, r in rates.items():
            print(
                json.dumps({"workload": name, "condition": c, "rate": round(r, 3), "unit": UNITS[name]}),
                flush=True,
            )
        if "alone" not in rates or "one_cpu" not in rates:
            continue
        for c, others in (("busy1", 1), ("busy2", 2), ("twin", 1)):
            if c not in rates:
                continue
            share = cpus / (others + 1)  # CPUs the workload's fair share gives it
            if share > 1.0:
                continue  # the one-CPU rate cannot predict a share of several CPUs
            predicted = max(1.0, rates["alone"] / (rates["one_cpu"] * share))
            measured = rates["alone"] / rates[c]
            summary.append({"workload": name, "condition": c, "slowdown": round(measured, 2),
                            "fair_share_prediction": round(predicted, 2),
                            "ratio": round(measured / predicted, 2), "goal_ratio": 1.3})  # fmt: skip
    for row in summary:
        print(json.dumps(row), flush=True)
    print(json.dumps({"cpus": cpus, "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
                      "gomp_spincount": os.environ.get("GOMP_SPINCOUNT")}), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
