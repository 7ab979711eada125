r"""Does a generalist drive by its embedding? The robot with another robot's embedding (JSON).

A generalist reads [p̂, e]. The world model's state p̂ already carries the body's velocity
response, so a generalist can fit its data without reading ``e`` at all. This script drives
``--robot`` with the generalist fed ``--embedding-of``'s embedding instead of its own (all of
it, or only ``--fields``), on the preset's evaluation tasks (its seed, envs and pool;
``--trials`` per family; the run's camera), and writes the result JSON and per-trial CSV to
``--out``. Pair it with the same generalist's own cell (``benchmarks/paired_sr.py``): if a
humanoid given a wheeled robot's embedding, or the reverse, keeps its SR, the generalist does
not use what the embedding says about the body.

    python benchmarks/embedding_swap.py runs/standard/zero_shot/gen/h1_n16_physical --robot h1 \
        --embedding-of carter --out runs/swap/h1_as_carter.json
    python benchmarks/paired_sr.py runs/standard/zero_shot/results/physical-n16_h1.csv runs/swap/h1_as_carter.csv
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from compass import threads
from compass.eval.cells import evaluate_factory
from compass.eval.evaluate import format_table
from compass.policies.closed_loop import GeneralistPolicy, policy_setup
from compass.policies.loading import embedding_for, load_generalist
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
from compass.sim.bodies import FEATURES
from compass.sim.embodiments import get_embodiment
from compass.sim.estimation import ESTIMATED


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("generalist", type=Path, help="a distilled generalist's run folder")
    parser.add_argument("--robot", required=True, help="the robot driven")
    parser.add_argument(
        "--embodiment-of",
        "--embedding-of",
        dest="other",
        required=True,
        help="the robot whose embedding the generalist is fed instead",
    )
    parser.add_argument(
        "--fields",
        default="all",
        help="comma list of physical features to take from the other robot (default all); "
        "'dynamic': those a body estimator reads (speed limits, lag, acceleration, delay, noise)",
    )
    parser.add_argument("--trials", type=int, default=32, help="trials per family (the zero-shot stage's)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--out", type=Path, required=True, help="result JSON (the CSV is written beside it)")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.trials < 1:
        parser.error(f"--trials: need >= 1, got {args.trials}")
    threads.configure(args.threads)
    try:
        robot, other = get_embodiment(args.robot), get_embodiment(args.other)
        gen = load_generalist(args.generalist)
    except (ValueError, OSError) as err:
        parser.error(str(err))
    swapped = embedding_for(other, gen.cfg.embedding, gen.trained)
    if args.fields != "all":
        if gen.cfg.embedding != "physical":
            parser.error("--fields: only a physical embedding has fields")
        fields = ESTIMATED if args.fields == "dynamic" else tuple(args.fields.split(","))
        unknown = [f for f in fields if f not in FEATURES]
        if unknown:
            parser.error(f"--fields: unknown feature {', '.join(unknown)} (features: {', '.join(FEATURES)})")
        own = embedding_for(robot, gen.cfg.embedding, gen.trained)
        cols = [FEATURES.index(f) for f in fields]
        own[cols] = swapped[cols]
        swapped = own
    name, factory, camera, route = policy_setup(str(args.generalist))

    def make(env):  # noqa: ANN001, ANN202 (the factory's env)
        policy = factory(env)
        assert isinstance(policy, GeneralistPolicy)
        policy.embedding = swapped
        return policy

    cfg = get_preset(args.preset)
    policy = f"{name} ({args.fields} embedding of {other.name})"
    report = evaluate_factory(make, cfg.eval, camera, robot.name, args.trials, route, policy, args.out)
    print(format_table(report))
    sr = sum(r["sr"] for r in report["results"]) / len(report["results"])
    print(
        json.dumps(
            {
                "generalist": str(args.generalist),
                "robot": robot.name,
                "embedding_of": other.name,
                "fields": args.fields,
                "trials_per_family": args.trials,
                "mean_sr": round(100 * sr, 1),
                "csv": str(args.out.with_suffix(".csv")),
            }
        )
    )


if __name__ == "__main__":
    main()
