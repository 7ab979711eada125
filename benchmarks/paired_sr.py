"""Two models' SR on the same seeded tasks, trial by trial (prints one JSON object).

Reads two per-trial CSVs as ``compass eval`` and the pipeline write them (beside each result
JSON), keeps the (scene, trial) pairs both have in ``--scenes`` (default: the four main
families), and prints the SR difference B − A in points with its paired standard error
(sd of the per-trial differences / sqrt(n), ``compass.eval.benchmark.paired_difference``) and
how many trials changed outcome. Trial k of a cell is the same task for every policy when both
come from the same evaluation seed, envs and trial counts.

    python benchmarks/paired_sr.py runs/r64/standard/results/specialist_h1.csv \
        runs/exp/eval_h1_pool64_t1.csv

More CSVs, as A1 B1 A2 B2 ..., pool the pairs' trials into one difference (one comparison
made on several robots or seeds; pairs that share tasks count as independent in its SE).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from compass.eval.benchmark import MAP_ROUTE_SPLITS, pooled_difference
from compass.eval.config import EvalCfg


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("csvs", type=Path, nargs="+", metavar="A B", help="per-trial CSVs: A B [A2 B2 ...]")
    parser.add_argument("--scenes", default=",".join(EvalCfg().scenes))
    parser.add_argument(
        "--map-route",
        choices=MAP_ROUTE_SPLITS,
        default=None,
        help="only the tasks whose building's-map route the world leaves clear, or blocks",
    )
    args = parser.parse_args()
    if len(args.csvs) % 2:
        parser.error(f"give the CSVs in pairs (A B [A2 B2 ...]), got {len(args.csvs)}")
    for p in args.csvs:
        if not p.is_file():
            parser.error(f"{p}: no such per-trial CSV")
    pairs = list(zip(args.csvs[::2], args.csvs[1::2], strict=True))
    try:
        pd = pooled_difference(pairs, args.scenes.split(","), args.map_route)
    except ValueError as err:
        parser.error(str(err))
    if pd is None:
        parser.error(
            "fewer than 2 trials in common: not the same evaluation, or cells whose tasks were drawn another way"
        )
    print(
        json.dumps(
            {
                "trials": pd.trials,
                "map_route": args.map_route or "all",
                "sr_a": round(100 * pd.sr_a, 1),
                "sr_b": round(100 * pd.sr_b, 1),
                "diff_b_minus_a": round(100 * pd.diff, 1),
                "paired_se": round(100 * pd.se, 1),
                "changed_outcome": pd.changed,
            }
        )
    )


if __name__ == "__main__":
    main()
