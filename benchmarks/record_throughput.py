"""Recording throughput: teacher demonstrations recorded to a fresh dataset, and the writer's share.

Records ``--episodes`` episodes (``compass.data.demos.record_demos``) into a temporary folder
and prints JSON: frames/s of the whole recording, and the seconds spent committing episodes
(``EpisodeWriter.append`` and ``close``) per episode and as a share of the total. Run it on
two checkouts in turn (``PYTHONPATH=<checkout>/src``, A B A B ...) to pair a writer change.

    python benchmarks/record_throughput.py --episodes 48
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from compass.data import episodes as episodes_module
from compass.data.config import RecordCfg
from compass.data.demos import load_demos, record_demos
from compass.threads import machine_summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=48)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--scene", default="training_mix")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    writer = episodes_module.EpisodeWriter
    spent = [0.0]

    def timed(name: str):
        method = getattr(writer, name)

        def wrapper(self, *a, **k):
            t = time.perf_counter()
            try:
                return method(self, *a, **k)
            finally:
                spent[0] += time.perf_counter() - t

        return wrapper

    writer.append = timed("append")  # type: ignore[method-assign]
    writer.close = timed("close")  # type: ignore[method-assign]
    cfg = RecordCfg(
        episodes=args.episodes, num_envs=args.num_envs, pool_size=8, scene=args.scene, seed=args.seed
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demos.h5"
        t0 = time.perf_counter()
        record_demos(cfg, out)
        total = time.perf_counter() - t0
        _, attrs = load_demos(out, ("episode",))
        size = sum(p.stat().st_size for p in Path(tmp).rglob("*") if p.is_file())
    frames = int(attrs["frames"])
    print(
        json.dumps(
            {
                "episodes": int(attrs["episodes"]),
                "frames": frames,
                "seconds": round(total, 2),
                "frames_per_s": round(frames / total, 1),
                "write_s_per_episode": round(spent[0] / args.episodes, 4),
                "write_share": round(spent[0] / total, 4),
                "bytes": size,
                "machine": machine_summary(),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
