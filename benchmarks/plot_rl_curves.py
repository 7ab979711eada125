r"""Plot training success rate against environment steps for RL runs (the paper's Fig. 8).

Reads each run's TensorBoard scalars (``episode/sr``, ``env_steps``) and writes a PNG; also
prints one JSON object per run with the final smoothed SR and, for the training SR, collision
rate and action std (``SIXTHS``), the mean over the first and over the last sixth of the
iterations: does PPO still move them at the end? ``--blocks K`` adds the mean of each of those
scalars, the learning rate and the KL over each block of K iterations (``blocks``).

    python benchmarks/plot_rl_curves.py --out docs/img/rl_h1.png \
        residual=runs/standard/rl/h1 scratch=runs/standard/rl_scratch/h1
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


def read_curve(run: Path, tag: str = "episode/sr") -> tuple[np.ndarray, np.ndarray]:
    """(env steps, values) of a scalar from a run's TensorBoard folder."""
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    steps = {e.step: e.value for e in acc.Scalars("env_steps")}
    points = [(steps[e.step], e.value) for e in acc.Scalars(tag) if e.step in steps]
    points.sort()
    arr = np.array(points, dtype=float).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


SIXTHS = {"sr": "episode/sr", "collision_rate": "episode/collision_rate", "std": "policy/std"}
"""Scalars whose first- and last-sixth means the JSON line reports."""


def sixths(run: Path) -> dict[str, list[float]]:
    """[mean over the first sixth, mean over the last sixth] of each ``SIXTHS`` scalar."""
    out = {}
    for name, tag in SIXTHS.items():
        _, y = read_curve(run, tag)
        k = max(1, len(y) // 6)
        out[name] = [round(float(y[:k].mean()), 3), round(float(y[-k:].mean()), 3)] if len(y) else []
    return out


BLOCKS = SIXTHS | {
    "learning_rate": "policy/learning_rate",
    "kl": "policy/kl",
    "iteration_s": "perf/iteration_s",
}
"""Scalars whose per-block means ``--blocks`` reports."""


def blocks(run: Path, size: int) -> dict[str, list[float]]:
    """Mean of each ``BLOCKS`` scalar over iterations [0, size), [size, 2 size), ..."""
    out = {}
    for name, tag in BLOCKS.items():
        _, y = read_curve(run, tag)
        out[name] = [round(float(y[i : i + size].mean()), 5) for i in range(0, len(y), size)]
    return out


def smooth(y: np.ndarray, window: int = 10) -> np.ndarray:
    """Trailing moving average."""
    out = np.empty_like(y)
    for i in range(len(y)):
        out[i] = y[max(0, i - window + 1) : i + 1].mean()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="label=run_folder")
    parser.add_argument("--out", required=True)
    parser.add_argument("--title", default="h1: residual RL vs RL from scratch")
    parser.add_argument("--blocks", type=int, help="also print means over blocks of this many iterations")
    args = parser.parse_args()
    if args.blocks is not None and args.blocks < 1:
        parser.error(f"--blocks: need >= 1, got {args.blocks}")
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for item in args.runs:
        label, path = item.split("=", 1)
        x, y = read_curve(Path(path))
        ys = smooth(y)
        ax.plot(x / 1e3, ys, label=label, linewidth=2)
        ax.plot(x / 1e3, y, alpha=0.2, linewidth=1, color=ax.lines[-1].get_color())
        print(
            json.dumps(
                {
                    "run": label,
                    "env_steps": int(x[-1]) if len(x) else 0,
                    "final_sr_smoothed": round(float(ys[-1]), 3) if len(ys) else None,
                    "first_and_last_sixth": sixths(Path(path)),
                    **({f"blocks_of_{args.blocks}": blocks(Path(path), args.blocks)} if args.blocks else {}),
                }
            )
        )
    ax.set_xlabel("environment steps (thousands)")
    ax.set_ylabel("training success rate")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(args.title)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)


if __name__ == "__main__":
    main()
