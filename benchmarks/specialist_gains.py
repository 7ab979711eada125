r"""What each model gained over the base, from a run's evaluation reports (prints JSON lines).

Reads ``<run>/results/<model>_<robot>.json`` (``--straight``: ``results/straight/``) as the
pipeline writes them and prints, per (robot, model), over the four main families: mean SR ± its
standard error (binomial, pooled trials), the share of the base's failures removed
((SR - SR_base) / (100 - SR_base)), the mean of the per-family WTTs and its change against the
base, the collision rate and the time-out rate per family (hospital apart). These are the
figures of the README's Stage 2 and 3 tables and goal lists.

    python benchmarks/specialist_gains.py --run runs/standard [--straight]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from compass.eval.benchmark import result_file
from compass.eval.config import EvalCfg

MODELS = ("base", "specialist", "generalist-physical", "generalist-onehot")


def _cells(path: Path) -> dict[str, dict[str, Any]] | None:
    if not path.is_file():
        return None
    return {r["scene"]: r for r in json.loads(path.read_text())["results"]}


def pooled_sr(cells: dict[str, dict[str, Any]], scenes: tuple[str, ...]) -> tuple[float, int]:
    """SR (0-1) over the pooled trials of ``scenes`` and their number."""
    n = sum(cells[s]["trials"] for s in scenes)
    return sum(cells[s]["sr"] * cells[s]["trials"] for s in scenes) / n, n


def summary(cells: dict[str, dict[str, Any]], scenes: tuple[str, ...]) -> dict[str, Any]:
    """Mean SR (%) ± SE, mean WTT, collision and per-family time-out rates over ``scenes``."""
    main = [cells[s] for s in scenes]
    p, n = pooled_sr(cells, scenes)
    wtts = [c["wtt"] for c in main if c["wtt"] is not None]
    out = {
        "mean_sr": round(100 * p, 1),
        "se": round(100 * math.sqrt(p * (1 - p) / n), 1),
        "mean_wtt": round(sum(wtts) / len(wtts)) if wtts else None,
        "collision_rate": round(sum(c["collision_rate"] * c["trials"] for c in main) / n, 3),
        "timeouts_per_family": [round(c["timeout_rate"], 3) for c in main],
    }
    held = [s for s in cells if s not in scenes]
    out |= {f"{s}_sr": round(100 * cells[s]["sr"], 1) for s in held}
    out |= {f"{s}_timeouts": round(cells[s]["timeout_rate"], 3) for s in held}
    return out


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
        base_cells = _cells(result_file(results, "base", robot))
        base = summary(base_cells, scenes) if base_cells else None
        base_sr = pooled_sr(base_cells, scenes)[0] if base_cells else None
        for model in MODELS:
            cells = _cells(result_file(results, model, robot))
            if cells is None:
                continue
            row = {"robot": robot, "model": model, **summary(cells, scenes)}
            if base is not None and base_sr is not None and model != "base":
                sr = pooled_sr(cells, scenes)[0]
                row["failures_removed"] = round(100 * (sr - base_sr) / (1 - base_sr), 1)
                if row["mean_wtt"] and base["mean_wtt"]:
                    row["wtt_change"] = round(100 * (row["mean_wtt"] / base["mean_wtt"] - 1), 1)
            print(json.dumps(row))


if __name__ == "__main__":
    main()
