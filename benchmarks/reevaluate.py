"""Re-evaluate cells of a finished run with this checkout's code; compare with the stored results.

Shows that two code versions evaluate trained models alike: each cell (robot, family, model
folder) is evaluated again exactly as the pipeline's evaluation job does (preset's trials,
envs, seed and camera; one thread, as each pipeline job on a worker), and its result is
compared with the run's ``results/<model>_<robot>.json`` entry field by field (full float
precision) and its trials with the CSV rows. Prints one JSON line per cell. Bit equality
holds on one CPU model and thread count, not across machines.

    python benchmarks/reevaluate.py --run runs/standard carter:warehouse_single_rack:il spot:office:rl/spot
    PYTHONPATH=<worktree of another commit>/src python benchmarks/reevaluate.py ...   # that code
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

from compass import threads
from compass.eval.cells import eval_scene_job
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset


def _rows(path: Path, scene: str) -> list[dict[str, str]]:
    with path.open() as f:
        return [r for r in csv.DictReader(f) if r["scene"] == scene]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "cells", nargs="+", help="ROBOT:FAMILY:MODEL_FOLDER (relative to --run), e.g. h1:office:rl/h1"
    )
    parser.add_argument("--run", type=Path, default=Path("runs") / DEFAULT_PRESET)
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    args = parser.parse_args()
    threads.configure(1)
    cfg = get_preset(args.preset)
    for spec in args.cells:
        robot, scene, folder = spec.split(":")
        t0 = time.perf_counter()
        part = eval_scene_job(
            cfg.eval, cfg.camera, args.run / folder, robot, scene, cfg.eval.route, cfg.eval.trials_for(scene)
        )
        stored_path = args.run / "results" / f"{part['policy']}_{robot}.json"
        stored = next(r for r in json.loads(stored_path.read_text())["results"] if r["scene"] == scene)
        new = json.loads(json.dumps(part["result"]))
        rows = _rows(stored_path.with_suffix(".csv"), scene)
        same_trials = len(rows) == len(part["records"]) and all(
            row["success"] == str(rec["success"]) and row["travel_time"] == str(rec["travel_time"])
            for row, rec in zip(rows, part["records"], strict=False)
        )
        print(
            json.dumps(
                {
                    "cell": spec,
                    "stored": str(stored_path),
                    "trials": new["trials"],
                    "sr": new["sr"],
                    "identical": new == stored and same_trials,
                    "fields_differing": sorted(
                        k for k in new.keys() | stored.keys() if new.get(k) != stored.get(k)
                    ),
                    "trials_identical": same_trials,
                    "seconds": round(time.perf_counter() - t0, 1),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
