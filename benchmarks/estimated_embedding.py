"""A physical-e generalist on a robot, with its embedding declared or estimated (prints JSON).

Trains the body estimator (``compass.models.body_estimator``, its defaults but
``--tracking-share``) and evaluates the generalist on the true robot, on the preset's
evaluation cells (envs, seed, pool, trials per family), with the dynamic fields of its
embedding estimated in one of two ways:

- from calibration drives of the robot (the default): one estimate before the evaluation;
- ``--online``: the estimator's running reading of the generalist's own commands and the
  executed velocity in each episode (``GeneralistPolicy``), as ``Navigator`` and the zero-shot
  stage use it.

It writes that cell's per-trial CSV and prints the estimate (``--online``: the mean reading
over the envs) and the SR beside the declared embedding's cell, paired trial by trial (the
result JSON is written beside the CSV). The declared cell is the run's own
(``results/generalist-physical_<robot>.csv``) or ``--declared``; without either, one is
evaluated beside ``--out`` (``<out>_declared.csv``).

    python benchmarks/estimated_embedding.py --run runs/standard --robot digit --out est_digit.csv
    python benchmarks/estimated_embedding.py --run runs/standard --robot h1 --online \
        --tracking-share 0 --out est_h1.csv   # an estimator of calibration drives only
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

from compass import threads
from compass.eval.benchmark import paired_difference
from compass.eval.cells import evaluate_preset_scene
from compass.eval.evaluate import write_report
from compass.models.body_estimator import estimate, to_units
from compass.policies.closed_loop import GeneralistPolicy, KeptPolicies, Policy
from compass.policies.loading import load
from compass.presets import PRESETS
from compass.sim.camera import CameraCfg
from compass.sim.embodiments import Embodiment, get_embodiment
from compass.sim.env import NavVecEnv
from compass.sim.estimation import ESTIMATED, mean_reading
from compass.train.body_estimator import dataset, train_estimator
from compass.train.config import EstimatorCfg


def with_dynamics(body: Embodiment, est: dict[str, float]) -> Embodiment:
    """``body`` with its dynamic fields replaced by the estimate (what its embedding reads)."""
    limits = dataclasses.replace(
        body.limits, vx_max=est["vx_max"], vy_max=est["vy_max"], wz_max=est["wz_max"]
    )
    loc = dataclasses.replace(
        body.locomotion,
        lag_tau=est["lag_tau"],
        accel_limit=est["accel_limit"],
        command_delay_steps=round(est["command_delay_steps"]),
        tracking_noise=est["tracking_noise"],
    )
    return dataclasses.replace(body, limits=limits, locomotion=loc)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", type=Path, required=True, help="a pipeline run folder")
    parser.add_argument("--robot", default="digit")
    parser.add_argument("--preset", default="standard")
    parser.add_argument("--out", type=Path, required=True, help="per-trial CSV (.csv) of the estimated cell")
    parser.add_argument(
        "--declared",
        type=Path,
        default=None,
        help="the declared cell's CSV (default: the run's, or evaluated)",
    )
    parser.add_argument("--online", action="store_true", help="the running estimate in each episode")
    parser.add_argument(
        "--tracking-share",
        type=float,
        default=EstimatorCfg.tracking_share,
        help="EstimatorCfg.tracking_share",
    )
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    threads.configure(args.threads)  # PyTorch and numba together (compass.threads)
    cfg = PRESETS[args.preset].eval
    body = get_embodiment(args.robot)
    est_cfg = EstimatorCfg(tracking_share=args.tracking_share)
    model = train_estimator(est_cfg)
    loaded = load(args.run / "generalist_physical")
    assert loaded.generalist is not None
    gen = loaded.generalist
    if args.online:
        kept = KeptPolicies(
            lambda env: GeneralistPolicy(gen, loaded.base, body, env.num_envs, model, ESTIMATED)
        )
        make = kept.make
    else:
        est = to_units(estimate(model, dataset([body], est_cfg.drives, seed=2000)[0]))
        seen = with_dynamics(body, est)
        make = lambda env: GeneralistPolicy(gen, loaded.base, seen, env.num_envs)  # noqa: E731
    camera = CameraCfg(loaded.base.cfg.image_height, loaded.base.cfg.image_width)

    def cells(factory: Callable[[NavVecEnv], Policy], out: Path) -> list[dict]:
        """The preset's cells of ``args.robot`` under ``factory``: per-trial CSV ``out``, JSON beside it."""
        records, results = [], []
        for scene in cfg.scenes:
            result, rows = evaluate_preset_scene(
                factory, cfg, camera, args.robot, scene, cfg.trials_for(scene), loaded.route
            )
            records += rows
            results.append(dataclasses.asdict(result))
        out.parent.mkdir(parents=True, exist_ok=True)
        report = {"policy": loaded.name, "embodiment": args.robot, "results": results}
        write_report(report, records, out.with_suffix(".json"))  # and the CSV beside it
        return records

    records = cells(make, args.out)
    if args.online:
        _, est = mean_reading(kept.estimates())
    declared = args.declared or args.run / "results" / f"generalist-physical_{args.robot}.csv"
    if not declared.is_file():  # a run without its generalist evaluation: the declared cell here
        declared = args.out.with_name(f"{args.out.stem}_declared.csv")
        cells(lambda env: GeneralistPolicy(gen, loaded.base, body, env.num_envs), declared)
    sr = 100.0 * sum(bool(r["success"]) for r in records) / len(records)
    diff = paired_difference(declared, args.out, list(cfg.scenes))
    print(
        json.dumps(
            {
                "robot": args.robot,
                "online": args.online,
                "tracking_share": args.tracking_share,
                "estimated": {k: round(v, 3) for k, v in est.items()},
                "sr_estimated": round(sr, 1),
                "declared": str(declared),
                "paired_vs_declared": dataclasses.asdict(diff) if diff is not None else None,
            }
        )
    )


if __name__ == "__main__":
    main()
