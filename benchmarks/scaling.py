"""Scaling on one machine: evaluation on 1 vs N Ray workers, residual PPO on 1 vs K ranks.

``eval``: one policy's evaluation cells (robots x scenes at the preset's trials, batch and
camera) through ``compass.eval.cells.evaluate_cells``, exactly as ``compass pipeline`` runs them:
in-process with all threads (``serial``), in-process with one thread (``serial_1t``), and
as jobs on N Ray workers with one thread each (``workers``; the Ray start is timed apart).
Prints trials/s and the speed-up over ``serial``; the written results are compared too
(``same_results``: the parallel files equal the one-thread serial files, byte for byte).

``rl``: a few residual-PPO iterations of one specialist at the preset's envs: one rank with
all threads, one rank with K x the envs, and K ranks (``compass train rl --nproc K``) with
the preset's envs each and CPUs/K threads. Env-steps/s of the whole loop (rollout +
update) from the median iteration after the first (``perf/iteration_s`` in TensorBoard).

    python benchmarks/scaling.py --policy runs/standard/il [--what eval,rl] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path

from compass import jobs, threads
from compass.eval.cells import Cell, evaluate_cells
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset


def _files(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.glob("*")) if p.suffix in (".json", ".csv")}


def bench_eval(args: argparse.Namespace) -> None:
    cfg = get_preset(args.preset)
    cfg = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, trials=args.trials))
    robots, scenes = args.embodiments.split(","), tuple(args.scenes.split(","))
    all_threads = threads.pool_threads()
    rows, written = {}, {}
    conditions = [
        ("serial", jobs.Workers(1), all_threads),
        ("serial_1t", jobs.Workers(1), 1),
        ("workers", jobs.Workers(args.workers, threads=1), all_threads),
    ]
    for name, workers, n in conditions:
        threads.configure(n)
        extra = {}
        if workers.parallel:
            t0 = time.perf_counter()
            jobs.start(workers)
            extra["ray_start_s"] = round(time.perf_counter() - t0, 1)
        with tempfile.TemporaryDirectory() as tmp:
            cells = [Cell(Path(args.policy), emb, Path(tmp) / f"cell_{emb}.json", scenes) for emb in robots]
            t0 = time.perf_counter()
            evaluate_cells(cells, cfg.eval, cfg.camera, workers, stage=name)
            wall = time.perf_counter() - t0
            written[name] = _files(Path(tmp))
        trials = len(robots) * len(scenes) * args.trials
        rows[name] = {"condition": name, "workers": workers.count, "threads_per_job": workers.job_threads() if workers.parallel else n,
                      "trials": trials, "wall_s": round(wall, 1), "trials_per_s": round(trials / wall, 3), **extra}  # fmt: skip
    jobs.shutdown()
    threads.configure(all_threads)
    for row in rows.values():
        row["speedup_vs_serial"] = round(row["trials_per_s"] / rows["serial"]["trials_per_s"], 2)
        print(json.dumps({"what": "eval", **row}), flush=True)
    print(
        json.dumps({"what": "eval", "same_results": written["workers"] == written["serial_1t"]}), flush=True
    )


def _iteration_s(run: Path) -> float:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    values = [e.value for e in acc.Scalars("perf/iteration_s")]
    return statistics.median(values[1:] or values)


def bench_rl(args: argparse.Namespace) -> None:
    from compass.train.distributed import launch
    from compass.train.residual_rl import train_residual

    cfg = get_preset(args.preset).rl
    cfg = dataclasses.replace(
        cfg, embodiment=args.embodiment, iterations=args.iterations, checkpoint_every=10**6
    )
    k = args.ranks
    conditions = [
        ("1 rank", 1, cfg),
        (f"1 rank, {k}x envs", 1, dataclasses.replace(cfg, num_envs=k * cfg.num_envs)),
        (f"{k} ranks", k, cfg),
    ]
    base = None
    for name, ranks, run_cfg in conditions:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "rl"
            if ranks == 1:
                train_residual(args.policy, out, run_cfg, show_progress=False)
            else:
                launch(args.policy, out, run_cfg, ranks)
            it_s = _iteration_s(out)
        steps = run_cfg.steps_per_env * run_cfg.num_envs * ranks
        row = {"condition": name, "ranks": ranks, "envs_total": run_cfg.num_envs * ranks,
               "iteration_s": round(it_s, 2), "env_steps_per_s": round(steps / it_s, 1)}  # fmt: skip
        base = base or row["env_steps_per_s"]
        row["speedup_vs_1_rank"] = round(row["env_steps_per_s"] / base, 2)
        print(json.dumps({"what": "rl", **row}), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="runs/standard/il", help="a base run folder (stage 1)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--what", default="eval,rl")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--embodiments", default="carter,h1")
    parser.add_argument("--scenes", default="warehouse_multi_rack,office")
    parser.add_argument("--trials", type=int, default=64)
    parser.add_argument("--embodiment", default="h1", help="robot of the RL runs")
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--ranks", type=int, default=2)
    args = parser.parse_args()
    print(json.dumps({"cpus": threads.available_cpus(), "threads": threads.pool_threads()}), flush=True)
    what = args.what.split(",")
    if "eval" in what:
        bench_eval(args)
    if "rl" in what:
        bench_rl(args)


if __name__ == "__main__":
    main()
