"""Two models' SR on the same seeded tasks, trial by trial (prints one JSON object).

Reads two per-trial CSVs as ``compass eval`` and the pipeline write them (beside each result
JSON), keeps the (scene, trial) pairs both have in ``--scenes`` (default: the four main
families), and prints the SR difference B − A in points with its paired standard error
(sd of the per-trial differences / sqrt(n)) and how many trials changed outcome. Both must
come from the same evaluation seed and trial counts, or the tasks do not match.

    python benchmarks/paired_sr.py runs/r64/standard/results/specialist_h1.csv \
        runs/exp/eval_h1_pool64_t1.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

from compass.eval.config import EvalCfg


def outcomes(path: Path, scenes: set[str]) -> dict[tuple[str, str], bool]:
    """(scene, trial) -> success, for the trials of ``scenes``."""
    with path.open(newline="") as f:
        return {
            (r["scene"], r["trial"]): r["success"] == "True"
            for r in csv.DictReader(f)
            if r["scene"] in scenes
        }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--scenes", default=",".join(EvalCfg().scenes))
    args = parser.parse_args()
    for p in (args.a, args.b):
        if not p.is_file():
            parser.error(f"{p}: no such per-trial CSV")
    scenes = set(args.scenes.split(","))
    a, b = outcomes(args.a, scenes), outcomes(args.b, scenes)
    keys = sorted(set(a) & set(b))
    if len(keys) < 2:
        parser.error(f"only {len(keys)} trials in common: not the same evaluation")
    d = [int(b[k]) - int(a[k]) for k in keys]
    n = len(d)
    mean = sum(d) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in d) / (n - 1))
    print(
        json.dumps(
            {
                "trials": n,
                "sr_a": round(100 * sum(a[k] for k in keys) / n, 1),
                "sr_b": round(100 * sum(b[k] for k in keys) / n, 1),
                "diff_b_minus_a": round(100 * mean, 1),
                "paired_se": round(100 * sd / math.sqrt(n), 1),
                "changed_outcome": sum(v != 0 for v in d),
            }
        )
    )


if __name__ == "__main__":
    main()
