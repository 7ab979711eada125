"""The base policy's control step at the simulator's batch size, with and without the allocator tuning.

``compass`` lets glibc's malloc keep freed blocks of up to 64 MiB (``compass/__init__.py``);
with glibc's defaults each new activation of the image encoder is mapped fresh and pays a
page fault per 4 KiB. This times ``BaseNavigator.step`` (standard sizes, random weights, a
fixed random batch) in two fresh processes, one with ``COMPASS_MALLOC=default``, and prints
one JSON object: median ms per step and per image-encoder call in each, their ratios, and
whether both processes computed the same bytes (they must: only the allocator differs).

    python benchmarks/base_forward.py [--batch 64] [--steps 40] [--threads 2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time


def worker(batch: int, steps: int, threads: int) -> dict:
    """Median seconds of ``step`` and of the encoder alone, and a digest of the last outputs."""
    import torch

    from compass.models.world_model import BaseNavigator
    from compass.train.config import ILCfg

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    base = BaseNavigator(ILCfg().model).eval()
    cfg = base.cfg
    g = torch.Generator().manual_seed(1)
    rgb = torch.randint(0, 256, (batch, cfg.image_height, cfg.image_width, 3), dtype=torch.uint8, generator=g)
    speed, prev = torch.randn(batch, 3, generator=g), torch.randn(batch, 3, generator=g)
    route, mask = torch.randn(batch, 8, 4, generator=g), torch.ones(batch, 8, dtype=torch.bool)

    def timed(fn) -> tuple[float, object]:
        laps, out = [], None
        for _ in range(steps):
            t0 = time.perf_counter()
            out = fn()
            laps.append(time.perf_counter() - t0)
        return statistics.median(laps[steps // 5 :]), out  # the first fifth is warm-up

    with torch.inference_mode():
        state = base.initial_state(batch)
        step_s, out = timed(lambda: base.step(state, rgb, speed, route, mask, prev))
        enc_s, emb = timed(lambda: base.image_encoder(rgb))
    digest = hashlib.sha256(out.action.numpy().tobytes() + emb.numpy().tobytes()).hexdigest()  # type: ignore[union-attr]
    return {"step_ms": round(1e3 * step_s, 2), "encoder_ms": round(1e3 * enc_s, 2), "digest": digest}


def main() -> None:
    """Run the worker with and without the tuning; print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batch", type=int, default=64, help="envs per step (the standard RL and eval batch)"
    )
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.batch, args.steps, args.threads)))
        return
    rows = {}
    for mode in ("default", "tuned"):
        env = {k: v for k, v in os.environ.items() if k != "COMPASS_MALLOC"}
        if mode == "default":
            env["COMPASS_MALLOC"] = "default"
        cmd = [sys.executable, __file__, "--worker", "--batch", str(args.batch), "--steps", str(args.steps)]
        done = subprocess.run(
            [*cmd, "--threads", str(args.threads)], capture_output=True, text=True, env=env, check=True
        )
        rows[mode] = json.loads(done.stdout.strip().splitlines()[-1])
    d, t = rows["default"], rows["tuned"]
    print(json.dumps({
        "batch": args.batch, "threads": args.threads, "cpus": os.cpu_count(),
        "glibc_default": {k: d[k] for k in ("step_ms", "encoder_ms")},
        "tuned": {k: t[k] for k in ("step_ms", "encoder_ms")},
        "step_speedup": round(d["step_ms"] / t["step_ms"], 2),
        "encoder_speedup": round(d["encoder_ms"] / t["encoder_ms"], 2),
        "same_outputs": d["digest"] == t["digest"],
    }, indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
