"""Per-step policy latency at batch 1 on one CPU thread: PyTorch eager vs ONNX Runtime.

For the base and the generalist, each backend runs in its own process (so peak memory is
that backend's alone; the ONNX Runtime process never imports torch) and times one full
control step: the world-model update, fusion and command head, plus for the generalist the
MLP on [p_hat, e]. ``onnxruntime-navigator`` is the whole ``Navigator.step`` (input
validation, route building, clipping); ``onnxruntime`` is the bare ``session.run``.

    python benchmarks/inference_latency.py                     # trained models of runs/standard
    python benchmarks/inference_latency.py --untrained         # same sizes, random weights

Prints JSON: P50 / P95 per-step latency (ms) and peak RSS (MiB) per model and backend.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _percentiles(times: list[float]) -> dict[str, float]:
    ms = np.asarray(times) * 1e3
    return {"p50_ms": float(np.percentile(ms, 50)), "p95_ms": float(np.percentile(ms, 95)), "steps": len(ms)}


def _peak_rss_mib() -> float:
    """Peak RSS of the current process (VmHWM; ru_maxrss would include the parent's from before exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _inputs(info: dict, rng: np.random.Generator) -> dict[str, np.ndarray]:
    hh, ww = info["image"]
    feeds = {
        "rgb": rng.integers(0, 256, (1, hh, ww, 3), dtype=np.uint8),
        "speed": np.array([[0.5, 0.0, 0.1]], np.float32),
        "route": np.zeros((1, 10, 4), np.float32),
        "route_mask": np.zeros((1, 10), bool),
        "goal_heading": np.array([[1.0, 0.0]], np.float32),
        "prev_action": np.zeros((1, 3), np.float32),
        "h": np.zeros((1, info["deter_dim"]), np.float32),
        "z": np.zeros((1, info["stoch_dim"]), np.float32),
    }
    feeds["route"][0, :4] = [[0, 0, 1, 0], [1, 0, 2, 0], [2, 0, 3, 0], [3, 0, 3.5, 0]]
    feeds["route_mask"][0, :4] = True
    if "embedding" in info:
        feeds["embedding"] = np.asarray([info["embedding"]], np.float32)
    return feeds


def worker(backend: str, model: str, steps: int, warmup: int) -> dict:
    """Time ``steps`` closed-loop steps (state fed back) after ``warmup``; runs in a fresh process."""
    rng = np.random.default_rng(0)
    times: list[float] = []
    if backend == "pytorch":
        import torch

        torch.set_num_threads(1)
        from compass.policies.runs import resolve_checkpoint
        from compass.policies.steps import build_step

        kind = resolve_checkpoint(model)[1].get("kind")  # a generalist is built for one robot
        step, info = build_step(model, "g1" if kind == "generalist" else None)
        feeds = {k: torch.from_numpy(v) for k, v in _inputs(info, rng).items()}
        names = list(feeds)  # the torch step takes every input (the base ignores goal_heading)
        with torch.inference_mode():
            for i in range(warmup + steps):
                t0 = time.perf_counter()
                action, h, z = step(*[feeds[n] for n in names])
                dt = time.perf_counter() - t0
                feeds.update(prev_action=action, h=h, z=z)
                if i >= warmup:
                    times.append(dt)
    else:
        assert "torch" not in sys.modules
        from compass.runtime import Navigator

        nav = Navigator(model, threads=1)
        info = dict(nav.info.extra)
        feeds = _inputs(info, rng)
        if backend == "onnxruntime":
            names = [i.name for i in nav.session.get_inputs()]
            for i in range(warmup + steps):
                t0 = time.perf_counter()
                action, h, z = nav.session.run(None, {n: feeds[n] for n in names})
                dt = time.perf_counter() - t0
                feeds.update(prev_action=action, h=h, z=z)
                if i >= warmup:
                    times.append(dt)
        else:
            nav.set_goal((3.5, 0.0, 0.0))
            rgb = feeds["rgb"][0]
            for i in range(warmup + steps):
                t0 = time.perf_counter()
                cmd = nav.step(rgb, (0.5, 0.0, 0.1), (0.0, 0.0, 0.0), 0.1 * i)
                dt = time.perf_counter() - t0
                assert cmd.ok, cmd.reason
                if i >= warmup:
                    times.append(dt)
        assert "torch" not in sys.modules, "the ONNX runtime path imported torch"
    return {**_percentiles(times), "peak_rss_mib": _peak_rss_mib()}


def _export(args: argparse.Namespace, out_dir: Path) -> dict[str, tuple[str, str]]:
    """{model name: (pytorch source, onnx path)}; untrained models are saved as run folders."""
    from compass.export import export_onnx

    runs = {"base": args.base, "generalist": args.generalist}
    if args.untrained:
        runs = _untrained_runs(out_dir)
    for run in runs.values():
        if not Path(run).exists():
            raise SystemExit(f"{run}: not found (train it with `make pipeline`, or pass --untrained)")
    return {
        name: (
            str(run),
            str(export_onnx(run, out_dir / f"{name}.onnx", "g1" if name == "generalist" else None)),
        )
        for name, run in runs.items()
    }


def _untrained_runs(out_dir: Path) -> dict[str, str]:
    """Standard-size base and generalist with random weights, saved like trained runs."""
    import torch

    from compass.config import to_dict
    from compass.models.config import GeneralistCfg
    from compass.models.generalist import Generalist
    from compass.models.world_model import BaseNavigator
    from compass.policies.runs import save_checkpoint
    from compass.sim.bodies import FEATURE_NORM
    from compass.train.config import DistillCfg, ILCfg

    torch.manual_seed(0)
    il = ILCfg()
    base = BaseNavigator(il.model)
    base_dir = out_dir / "base_run"
    save_checkpoint(base_dir, 0, base, None, {"kind": "base", "config": to_dict(il)})
    dcfg = DistillCfg()
    input_dim = il.model.policy_dim + 2
    gen = Generalist(GeneralistCfg(input_dim=input_dim, embedding=dcfg.embedding, hidden=dcfg.hidden))
    gen_dir = out_dir / "gen_run"
    trained = ["carter", "h1", "g1", "spot"]
    meta = {
        "kind": "generalist",
        "config": to_dict(dcfg),
        "trained": trained,
        "input_dim": input_dim,
        "physical_norm": FEATURE_NORM,
    }
    save_checkpoint(gen_dir, 0, gen, None, {**meta, "base": str(base_dir.resolve())})
    return {"base": str(base_dir), "generalist": str(gen_dir)}


def main() -> None:
    """Export, then time every (model, backend) pair in its own process."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="runs/standard/il")
    parser.add_argument("--generalist", default="runs/standard/generalist_physical")
    parser.add_argument("--untrained", action="store_true", help="random weights, standard sizes")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--warmup", type=int, default=50)
    parser.add_argument("--worker", nargs=2, metavar=("BACKEND", "MODEL"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker[0], args.worker[1], args.steps, args.warmup)))
        return
    results: dict = {"threads": 1, "batch": 1, "steps": args.steps, "models": {}}
    with tempfile.TemporaryDirectory() as tmp:
        models = _export(args, Path(tmp))
        for name, (source, onnx_path) in models.items():
            row = {}
            for backend, model in (
                ("pytorch", source),
                ("onnxruntime", onnx_path),
                ("onnxruntime-navigator", onnx_path),
            ):
                cmd = [sys.executable, __file__, "--worker", backend, model]
                cmd += ["--steps", str(args.steps), "--warmup", str(args.warmup)]
                env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
                done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
                if done.returncode != 0:
                    raise SystemExit(f"{name}/{backend} failed:\n{done.stderr[-2000:]}")
                row[backend] = json.loads(done.stdout.strip().splitlines()[-1])
            results["models"][name] = row
    results["goal_onnxruntime_p50_ms"] = 5.0
    results["goal_met"] = all(r["onnxruntime-navigator"]["p50_ms"] <= 5.0 for r in results["models"].values())
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
