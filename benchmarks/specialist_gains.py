r"""What each model gained over the base, from a run's evaluation reports (prints JSON lines).

Reads ``<run>/results/<model>_<robot>.json`` (``--straight``: ``results/straight/``) as the
pipeline writes them and prints, per (robot, model), over the four main families: mean SR ± its
standard error (``compass.eval.benchmark.mean_sr_se``, as in the zero-shot table), the share
of the base's failures removed ((SR - SR_base) / (100 - SR_base)), the mean of the per-family WTTs and its change against the
base, the collision rate and the time-out rate per family (hospital apart). These are the
figures of the README's Stage 2 and 3 tables and goal lists.

    python benchmarks/specialist_gains.py --run runs/standard [--straight]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from compass.eval.benchmark import MeanSR, cells_mean_sr_se, failures_removed, result_cells, result_file
from compass.eval.config import EvalCfg

MODELS = ("base", "specialist", "generalist-physical", "generalist-onehot")


def summary(path: Path, scenes: tuple[str, ...]) -> tuple[dict[str, Any], MeanSR] | None:
    """A result file's row over ``scenes`` and its unrounded mean SR (None if anything is missing).

    The row: mean SR (%) ± SE, mean WTT, collision and per-family time-out rates.
    """
    if not path.is_file():
        return None
    cells = result_cells(path)
    stat = cells_mean_sr_se(cells, list(scenes))
    if stat is None:
        return None
    main = [cells[s] for s in scenes]
    n = sum(c["trials"] for c in main)
    wtts = [c["wtt"] for c in main if c["wtt"] is not None]
    out = {
        "mean_sr": round(100 * stat.sr, 1),
        "se": round(100 * stat.se, 1),
        "mean_wtt": round(sum(wtts) / len(wtts)) if wtts else None,
        "collision_rate": round(sum(c["collision_rate"] * c["trials"] for c in main) / n, 3),
        "timeouts_per_family": [round(c["timeout_rate"], 3) for c in main],
    }
    held = [s for s in cells if s not in scenes]
    out |= {f"{s}_sr": round(100 * cells[s]["sr"], 1) for s in held}
    out |= {f"{s}_timeouts": round(cells[s]["timeout_rate"], 3) for s in held}
    return out, stat


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", type=Path, default=Path("runs/standard"))
    parser.add_argument("--straight", action="store_true", help="the paper's straight-route task")
    parser.add_argument("--robots", default="carter,h1,g1,spot,digit")
    args = parser.parse_args()
    results = args.run / "results" / ("straight" if args.straight else "")
    if not results.is_dir():
        parser.error(f"no evaluation reports in {results} (run `compass pipeline` first)")
    scenes = EvalCfg().scenes
    for robot in args.robots.split(","):
        base = summary(result_file(results, "base", robot), scenes)
        for model in MODELS:
            got = summary(result_file(results, model, robot), scenes)
            if got is None:
                continue
            row, stat = {"robot": robot, "model": model, **got[0]}, got[1]
            if base is not None and model != "base":
                base_row, base_stat = base
                removed = failures_removed(base_stat.sr, stat.sr)
                row["failures_removed"] = None if removed is None else round(100 * removed, 1)
                if row["mean_wtt"] and base_row["mean_wtt"]:
                    row["wtt_change"] = round(100 * (row["mean_wtt"] / base_row["mean_wtt"] - 1), 1)
            print(json.dumps(row))


if __name__ == "__main__":
    main()
