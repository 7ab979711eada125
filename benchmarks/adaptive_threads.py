"""IL training speed under ``threads.adapt()``: does the adaptive pool keep the cores when they are free.

Times ``--steps`` IL steps (the standard model, random (16, 8) batches, as
``benchmarks/il_throughput.py``) under each rule, one after another in one process:

- ``fixed``: the pool fixed at all CPUs (``--threads N``: never adapted);
- ``adaptive``: ``threads.adapt()`` before each step, as ``compass train il`` and the
  pipeline's IL stage do;
- ``adaptive-old``: the same with the rule before 2026-12-17, which took the tasks ready to
  run (``procs_running - 1``, the median of five reads 1 ms apart) for other work; today's
  rule takes the CPU time other processes used since the last look
  (``threads.busy_elsewhere``).

``--busy`` runs a busy loop in another process meanwhile (the case the rule is for: it should
drop to one thread). ``--ray`` first starts a local Ray instance and runs one task per CPU, so its idle workers and
the driver's threads are there, as in ``compass pipeline --workers auto`` after the demos.
Prints one JSON object: steps/s and the mean pool size per rule. Run it on an otherwise idle
machine.

    python benchmarks/adaptive_threads.py --steps 30 --ray
"""

from __future__ import annotations

import argparse
import json
import time

from compass import threads
from il_throughput import timed_il_steps  # benchmarks/, next to this script


def _old_runnable_elsewhere(reads: int = 5) -> int:
    """The rule before 2026-12-17: every running task but the caller counts as other work."""
    counts = []
    for k in range(reads):
        with open("/proc/stat", "rb") as f:
            line = next(ln for ln in f if ln.startswith(b"procs_running"))
        counts.append(int(line.split()[1]) - 1)
        if k + 1 < reads:
            time.sleep(0.001)
    return max(0, sorted(counts)[len(counts) // 2])


def _time(rule: str, steps: int) -> dict:
    new_rule = threads.busy_elsewhere
    threads.configure(threads.available_cpus() if rule == "fixed" else None)
    if rule == "adaptive-old":
        threads.busy_elsewhere = lambda: float(_old_runnable_elsewhere())  # type: ignore[assignment]
    threads._checked_at = -float("inf")
    try:
        seconds, sizes = timed_il_steps(steps)
    finally:
        threads.busy_elsewhere = new_rule  # type: ignore[assignment]
    return {"steps_per_s": round(steps / seconds, 3), "mean_threads": round(sum(sizes) / steps, 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--rules", default="fixed,adaptive,adaptive-old")
    parser.add_argument("--ray", action="store_true", help="with a local Ray instance and idle workers")
    parser.add_argument("--busy", action="store_true", help="beside a process that keeps one core busy")
    args = parser.parse_args()
    hog = None
    if args.busy:
        import subprocess
        import sys

        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    if args.ray:
        import ray

        ray.init(num_cpus=threads.available_cpus(), include_dashboard=False, log_to_driver=False)
        ray.get([ray.remote(lambda: 1).remote() for _ in range(threads.available_cpus())])
    out: dict = {"cpus": threads.available_cpus(), "ray": args.ray, "busy": args.busy, "steps": args.steps}
    try:
        for rule in args.rules.split(","):
            out[rule] = _time(rule, args.steps)
    finally:
        if hog is not None:
            hog.kill()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
