"""How well what drove each random body did, from its recorded dataset (the zero-shot stage's).

Each ``<root>/zero_shot/data/<body>.h5`` holds the episodes the body's driver (its own
specialist, or the residual policy shared by all bodies) recorded for distillation. For
each body and each root: episodes, success rate, fall rate and mean episode length (steps),
and per root the mean over bodies, with the paired difference of the last root against the
first (same bodies, same recorded tasks: the recording seeds do not depend on the driver).
Prints one JSON object; ``--plot PNG`` also draws each body's success rate, one bar per root:

    python benchmarks/body_data.py specialists=runs/zsn/standard shared=runs/zss/standard \
        --plot docs/img/body_data.png
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from compass.data.specialists import load_specialist_data


def body_stats(path: Path) -> dict[str, float]:
    """Episodes, success and fall rates and mean length of one recorded dataset."""
    arrays, _ = load_specialist_data(path, ("episode", "success", "fall"))
    episode = arrays["episode"]
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    lengths = np.diff(np.r_[starts, len(episode)])
    return {
        "episodes": len(starts),
        "sr": round(float(arrays["success"][starts].mean()), 4),
        "fall_rate": round(float(arrays["fall"][starts].mean()), 4),
        "mean_length": round(float(lengths.mean()), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", nargs="+", help="NAME=ROOT, a run folder with zero_shot/data/")
    parser.add_argument("--plot", type=Path, default=None, help="also draw the success rates here (.png)")
    args = parser.parse_args()
    roots = dict(spec.split("=", 1) for spec in args.roots)
    per_root = {}
    for name, root in roots.items():
        files = sorted((Path(root) / "zero_shot" / "data").glob("*.h5"))
        if not files:
            parser.error(f"{name}={root}: no zero_shot/data/*.h5 there")
        per_root[name] = {p.stem: body_stats(p) for p in files}
    out: dict = {"bodies": per_root}
    out["mean"] = {
        name: {
            k: round(statistics.fmean(b[k] for b in bodies.values()), 4)
            for k in ("sr", "fall_rate", "mean_length")
        }
        for name, bodies in per_root.items()
    }
    names = list(per_root)
    if len(names) > 1:
        first, last = per_root[names[0]], per_root[names[-1]]
        common = sorted(set(first) & set(last))
        diffs = [last[b]["sr"] - first[b]["sr"] for b in common]
        out["paired_sr"] = {
            "of": f"{names[-1]} - {names[0]}",
            "bodies": len(common),
            "mean": round(statistics.fmean(diffs), 4),
            "se": round(statistics.stdev(diffs) / len(diffs) ** 0.5, 4) if len(diffs) > 1 else None,
            "better": sum(d > 0 for d in diffs),
            "worse": sum(d < 0 for d in diffs),
        }
    if args.plot is not None:
        _plot(args.plot, per_root)
    print(json.dumps(out, indent=1))


def _plot(path: Path, per_root: dict[str, dict[str, dict[str, float]]]) -> None:
    """One group of bars per body (the first root's bodies), one bar per root, and each root's mean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compass.files import save_figure

    bodies = list(next(iter(per_root.values())))
    width = 0.8 / len(per_root)
    fig, ax = plt.subplots(figsize=(9.0, 3.6))
    for i, (name, stats) in enumerate(per_root.items()):
        xs = [j + (i - (len(per_root) - 1) / 2) * width for j in range(len(bodies))]
        srs = [stats[b]["sr"] if b in stats else float("nan") for b in bodies]
        bars = ax.bar(
            xs, srs, width, label=f"{name} (mean {statistics.fmean(s['sr'] for s in stats.values()):.3f})"
        )
        ax.axhline(
            statistics.fmean(s["sr"] for s in stats.values()), color=bars.patches[0].get_facecolor(), lw=0.8
        )
    ax.set_xticks(range(len(bodies)), bodies, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("success rate of the recorded episodes")
    ax.set_ylim(0, 1)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


if __name__ == "__main__":
    main()
