"""SR of one specialist against its PPO budget: train on, evaluate, repeat (one JSON line each).

Copies a trained specialist's run folder (``--from``, e.g. the pipeline's
``runs/standard/rl/h1``) to ``--out`` once, then for each count in ``--iterations`` resumes
PPO there up to that many iterations (``compass train rl``: the runner resumes weights,
optimizer, adaptive learning rate and RNG, so the first iterations are the pipeline's own)
and evaluates the result on the benchmark's default task (``compass eval``, four families,
``--trials`` per cell, evaluation seed 1000). Each point prints and appends to
``--out/budget.jsonl``: iterations, env steps, SR per family, mean SR ± SE, and the
per-trial CSV for ``benchmarks/paired_sr.py``. A point already in the file is skipped, so a
killed run goes on where it stopped.

Run it at one thread (``COMPASS_THREADS=1``, as the pipeline's Ray jobs run), so that the
first point reproduces the pipeline's evaluation to the trial:

    COMPASS_THREADS=1 python benchmarks/rl_budget.py --from runs/standard/rl/h1 \
        --base runs/standard/il --embodiment h1 --out runs/exp/h1_budget \
        --iterations 120,240,360,480,600

``--plot PNG FOLDER...`` draws those folders' ``budget.jsonl`` instead (mean SR ± SE against
env steps, one line per folder) and trains nothing.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib
import yaml

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from compass.eval.benchmark import cells_mean_sr_se, result_cells
from compass.eval.config import EvalCfg


def compass(*args: str) -> None:
    """Run one ``compass`` command; stop with its exit status if it fails."""
    cmd = [sys.executable, "-m", "compass.cli", *args]
    done = subprocess.run(cmd, check=False)
    if done.returncode != 0:
        sys.exit(f"rl_budget: `{' '.join(cmd)}` exited {done.returncode}")


def points(folder: Path) -> list[dict[str, Any]]:
    """A budget folder's points so far, by iterations (none if it has no ``budget.jsonl``)."""
    log = folder / "budget.jsonl"
    if not log.is_file():
        return []
    return sorted((json.loads(line) for line in log.read_text().splitlines()), key=lambda p: p["iterations"])


def plot(png: Path, folders: list[Path]) -> None:
    """Mean SR ± SE against env steps, one line per folder's ``budget.jsonl``."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for folder in folders:
        got = points(folder)
        if not got:
            sys.exit(f"rl_budget: {folder / 'budget.jsonl'}: no points (run the budget first)")
        x = [p["env_steps"] / 1e6 for p in got]
        y = [p["mean_sr"] for p in got]
        se = [p["se"] for p in got]
        ax.errorbar(x, y, yerr=se, marker="o", capsize=3, label=f"{got[0]['embodiment']} specialist")
    ax.axhline(85, color="grey", ls="--", lw=1, label="goal 85 %")
    ax.set_xlabel("PPO env steps (millions)")
    ax.set_ylabel("mean SR over 4 families (%)")
    ax.set_ylim(40, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    print(f"wrote {png}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folders", nargs="*", type=Path, help="with --plot: budget folders to draw")
    parser.add_argument("--plot", type=Path, help="draw the folders' budget.jsonl into this PNG")
    parser.add_argument("--from", dest="src", type=Path, help="a specialist's run folder")
    parser.add_argument("--base", type=Path, help="the base it was trained on")
    parser.add_argument("--embodiment")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--iterations", default="120,240,360,480,600")
    parser.add_argument("--trials", type=int, default=128, help="per family (the standard preset's)")
    parser.add_argument("--num-envs", type=int, default=32)
    args = parser.parse_args()
    if args.plot is not None:
        if not args.folders:
            parser.error("--plot: name at least one budget folder")
        plot(args.plot, args.folders)
        return
    missing = [
        f"--{k}"
        for k in ("from", "base", "embodiment", "out")
        if getattr(args, "src" if k == "from" else k) is None
    ]
    if missing:
        parser.error(f"{', '.join(missing)}: required unless --plot")
    try:
        counts = sorted({int(v) for v in args.iterations.split(",")})
    except ValueError:
        parser.error(f"--iterations: comma-separated integers, got {args.iterations!r}")
    if counts[0] < 1:
        parser.error("--iterations: counts must be >= 1")
    if not (args.src / "config.yaml").is_file():
        parser.error(f"--from {args.src}: not a specialist's run folder (no config.yaml)")
    if yaml.safe_load((args.src / "config.yaml").read_text())["residual_ppo"].get("bodies"):
        parser.error(
            f"--from {args.src}: a policy shared by several bodies; this script resumes one robot's specialist"
        )
    if not args.out.exists():
        shutil.copytree(args.src, args.out)
    cfg = yaml.safe_load((args.out / "config.yaml").read_text())["residual_ppo"]
    steps_per_iteration = cfg["num_envs"] * cfg["steps_per_env"]
    log = args.out / "budget.jsonl"
    done = {p["iterations"] for p in points(args.out)}
    scenes = list(EvalCfg().scenes)
    for n in counts:
        if n in done:
            continue
        t0 = time.perf_counter()
        compass(
            "train", "rl", "--embodiment", args.embodiment, "--base", str(args.base),
            "--out", str(args.out), "--preset", "standard", "--iterations", str(n),
        )  # fmt: skip
        t_train = time.perf_counter() - t0
        result = args.out / f"eval_it{n:04d}.json"
        compass(
            "eval", "--policy", str(args.out), "--embodiment", args.embodiment,
            "--scenes", ",".join(scenes), "--trials", str(args.trials),
            "--num-envs", str(args.num_envs), "--out", str(result),
        )  # fmt: skip
        cells = result_cells(result)
        msr = cells_mean_sr_se(cells, scenes)
        assert msr is not None, f"{result}: a family is missing"
        point = {
            "embodiment": args.embodiment,
            "iterations": n,
            "env_steps": n * steps_per_iteration,
            "sr": {s: round(100 * cells[s]["sr"], 1) for s in scenes},
            "mean_sr": round(100 * msr.sr, 1),
            "se": round(100 * msr.se, 1),
            "train_s": round(t_train, 1),
            "eval_s": round(time.perf_counter() - t0 - t_train, 1),
            "csv": str(result.with_suffix(".csv")),
        }
        print(json.dumps(point), flush=True)
        with log.open("a") as f:
            f.write(json.dumps(point) + "\n")


if __name__ == "__main__":
    main()
