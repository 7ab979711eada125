r"""Would a slower policy succeed more? A policy's commands scaled, on the evaluation tasks (JSON).

Drives ``--robot`` with ``policy``'s commands multiplied by ``--vx`` (forward), ``--vy``
(sideways) and ``--wz`` (yaw rate) before the robot gets them, on the preset's evaluation
tasks (its seed, envs and pool; ``--trials`` per family; the run's camera), and writes the
result JSON and per-trial CSV to ``--out``. Paired with the policy's own cell
(``benchmarks/paired_sr.py``, ``--map-route blocked`` for the tasks where the map is wrong),
it says whether driving slower, which residual PPO does not learn, would have paid: the
known answer that tells a learner's defect from a task's.

    python benchmarks/command_scale.py runs/standard/rl/h1 --robot h1 --vx 0.75 --out runs/scale/h1_vx075.json
    python benchmarks/paired_sr.py runs/standard/results/specialist_h1.csv runs/scale/h1_vx075.csv --map-route blocked
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
from collections.abc import Mapping
from pathlib import Path

import torch

from compass import threads
from compass.eval.cells import evaluate_factory
from compass.eval.evaluate import format_table
from compass.policies.closed_loop import Policy, policy_setup
from compass.policies.runs import CheckpointError
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
from compass.sim.embodiments import get_embodiment


class ScaledPolicy:
    """``policy`` with its (vx, vy, wz) commands multiplied by ``scale``."""

    def __init__(self, policy: Policy, scale: torch.Tensor):
        self.policy, self.scale = policy, scale
        if "ids" not in inspect.signature(policy.act).parameters:
            self.act = self._act_all  # type: ignore[method-assign]

    def reset(self, mask: torch.Tensor) -> None:
        """The wrapped policy's reset."""
        self.policy.reset(mask)

    def act(self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None = None) -> torch.Tensor:
        """The wrapped policy's commands, scaled."""
        return self.policy.act(obs, ids=ids) * self.scale  # type: ignore[call-arg]

    def _act_all(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.policy.act(obs) * self.scale


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("policy", help="a run folder, 'teacher' or 'follower'")
    parser.add_argument("--robot", required=True, help="the robot driven")
    parser.add_argument("--vx", type=float, default=1.0, help="factor on the forward command (1: as is)")
    parser.add_argument("--vy", type=float, default=1.0, help="factor on the sideways command")
    parser.add_argument("--wz", type=float, default=1.0, help="factor on the yaw-rate command")
    parser.add_argument("--trials", type=int, default=128, help="trials per family (the benchmark's)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--out", type=Path, required=True, help="result JSON (the CSV is written beside it)")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    factors = (args.vx, args.vy, args.wz)
    for axis, f in zip(("vx", "vy", "wz"), factors, strict=True):
        if not (math.isfinite(f) and 0.0 < f <= 2.0):
            parser.error(f"--{axis}: a factor in (0, 2], got {f}")
    if args.trials < 1:
        parser.error(f"--trials: need >= 1, got {args.trials}")
    threads.configure(args.threads)
    try:
        robot = get_embodiment(args.robot)
        name, factory, camera, route = policy_setup(args.policy)
    except (ValueError, OSError, CheckpointError) as err:
        parser.error(str(err))
    scale = torch.tensor(factors, dtype=torch.float32)
    cfg = get_preset(args.preset)
    label = f"{name} (commands x {args.vx:g}, {args.vy:g}, {args.wz:g})"
    report = evaluate_factory(
        lambda env: ScaledPolicy(factory(env), scale),
        cfg.eval,
        camera,
        robot.name,
        args.trials,
        route,
        label,
        args.out,
    )
    print(format_table(report))
    sr = sum(r["sr"] for r in report["results"]) / len(report["results"])
    print(json.dumps({"policy": args.policy, "robot": robot.name, "scale": dict(zip(("vx", "vy", "wz"), factors, strict=True)),
                      "trials_per_family": args.trials, "mean_sr": round(100 * sr, 1),
                      "csv": str(args.out.with_suffix(".csv"))}))  # fmt: skip


if __name__ == "__main__":
    main()
