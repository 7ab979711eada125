"""LeRobot export speed: frames/s of ``compass dataset export`` on a recorded dataset, and its size.

Exports ``SOURCE`` (a demonstration file or folder of shards, or a specialist rollout) into a
temporary folder ``--repeat`` times and prints JSON: frames, episodes, the fastest and median
seconds, frames/s, and the bytes of video, data and metadata against the source's.

    python benchmarks/lerobot_export.py runs/standard/demos
    python benchmarks/lerobot_export.py runs/standard/data/h1.h5 --repeat 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from compass.data.lerobot import export_lerobot
from compass.threads import machine_summary


def _size(path: Path, pattern: str = "**/*") -> int:
    return sum(p.stat().st_size for p in path.glob(pattern) if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="a demonstration .h5 / folder of shards, or a specialist .h5")
    parser.add_argument("--repeat", type=int, default=1, help="exports to time")
    args = parser.parse_args()
    source = Path(args.source)
    seconds = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            summary = export_lerobot(source, Path(tmp) / f"ds{k}")
            seconds.append(summary.seconds)
        out = Path(tmp) / "ds0"
        sizes = {
            "video_bytes": _size(out, "videos/**/*.mp4"),
            "data_bytes": _size(out, "data/**/*.parquet"),
            "meta_bytes": _size(out, "meta/**/*"),
            "source_bytes": _size(source) if source.is_dir() else source.stat().st_size,
        }
    best = min(seconds)
    print(
        json.dumps(
            {
                "source": str(source),
                "kind": summary.kind,
                "episodes": summary.episodes,
                "frames": summary.frames,
                "files": summary.files,
                "seconds_min": round(best, 2),
                "seconds_median": round(statistics.median(seconds), 2),
                "frames_per_s": round(summary.frames / best, 1),
                **sizes,
                "machine": machine_summary(),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
