"""Max abs action difference, ONNX Runtime (through ``Navigator``) vs the PyTorch policy, closed loop.

    python benchmarks/onnx_parity.py                # the standard run's base, h1 specialist, g1 generalist

The ONNX model drives the simulator for ``--steps`` steps; the PyTorch policy that
``compass eval`` runs sees the same observations. Prints JSON per model.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from compass.eval.play import NavigatorPolicy
from compass.export import export_onnx
from compass.policies.closed_loop import policy_factory
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg


def parity(run: str, embodiment: str, export_for: str | None, steps: int, out_dir: Path) -> dict:
    """Export ``run``, roll out ``steps`` steps on 2 envs, compare every command."""
    model = export_onnx(run, out_dir / f"{Path(run).name}.onnx", export_for)
    cfg = SimCfg(
        num_envs=2,
        embodiment=embodiment,
        scene="warehouse_multi_rack",
        pool_size=1,
        camera=CameraCfg(),
        seed=3,
        final_observation=False,
    )
    env = NavVecEnv(cfg)
    _, factory = policy_factory(run)
    reference, runtime = factory(env), NavigatorPolicy(env, model)
    obs, _ = env.reset()
    everyone = torch.ones(2, dtype=torch.bool)
    reference.reset(everyone)
    runtime.reset(everyone)
    worst = 0.0
    for _ in range(steps):
        command = runtime.act(obs)
        with torch.no_grad():
            expected = env.loco.clip(reference.act(obs))
        worst = max(worst, float((command - expected).abs().max()))
        obs, _, term, trunc, _ = env.step(command)
        done = term | trunc
        if done.any():
            reference.reset(done)
            runtime.reset(done)
    env.close()
    return {"run": run, "embodiment": embodiment, "steps": steps, "max_abs_diff": worst}


def main() -> None:
    """Parity of the three model kinds of a pipeline run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default="runs/standard")
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    cases = [("il", "h1", None), ("rl/h1", "h1", None), ("generalist_physical", "g1", "g1")]
    with tempfile.TemporaryDirectory() as tmp:
        rows = [parity(f"{args.root}/{r}", e, x, args.steps, Path(tmp)) for r, e, x in cases]
    print(json.dumps({"goal_max_abs_diff": 1e-4, "results": rows}, indent=1))


if __name__ == "__main__":
    main()
