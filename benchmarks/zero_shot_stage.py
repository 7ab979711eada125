r"""Run the zero-shot stage alone on a finished run, with stage settings the CLI does not expose.

``compass pipeline --zero-shot`` takes ``ZeroShotCfg`` from the preset. This calls the same
stage (``compass.pipeline.zero_shot.run_zero_shot``) on ``--root`` with some of its fields
replaced, so one variant can be measured against another on the same bodies' data. The stage
redoes only what is missing under ``<root>/zero_shot`` (folder names do not carry these
settings), so give each variant its own root: a copy of a finished one, its large files
hard-linked, with the outputs to redo removed (README, Stage 3, "Embedding noise"). Also
``--rl-pool-size``: the scene instances the bodies' PPO trains on, to resume bodies on the
pool they started on.

    python benchmarks/zero_shot_stage.py --root runs/zsn/standard --embedding-noise 0.05 --body-policy specialists
    python benchmarks/zero_shot_stage.py --root runs/zsb/standard --embedding-noise 0.05 --body-policy specialists \
        --iterations 60 --bodies 16 --rl-pool-size 16
    python benchmarks/zero_shot_stage.py --root runs/zss/standard --body-policy shared
    python benchmarks/zero_shot_stage.py --root runs/zse/standard --estimator-tracking-share 0
    python benchmarks/zero_shot_stage.py --root runs/zsc/standard --bodies 16 --condition every
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from compass.config import ConfigError
from compass.jobs import Workers, resolve
from compass.models.config import CONDITIONS
from compass.pipeline.zero_shot import run_zero_shot
from compass.presets import PRESETS, get_preset
from compass.threads import available_cpus


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--root", type=Path, required=True, help="a finished run's folder, e.g. runs/standard"
    )
    parser.add_argument("--preset", default="standard", choices=list(PRESETS))
    parser.add_argument("--embedding-noise", type=float, help="ZeroShotCfg.embedding_noise")
    parser.add_argument("--iterations", type=int, help="ZeroShotCfg.iterations: PPO iterations per body")
    parser.add_argument("--bodies", help="ZeroShotCfg.bodies: comma-separated body counts")
    parser.add_argument(
        "--rl-pool-size",
        type=int,
        help="the bodies' PPO scene instances: each specialist's, or the shared policy's in all (split among the bodies)",
    )
    parser.add_argument(
        "--body-policy",
        choices=["specialists", "shared"],
        help="ZeroShotCfg.body_policy: what drives the bodies",
    )
    parser.add_argument("--shared-iterations", type=int, help="ZeroShotCfg.shared_iterations")
    parser.add_argument(
        "--estimator-tracking-share",
        type=float,
        help="ZeroShotCfg.estimator.tracking_share: the body estimator's share of tracking drives",
    )
    parser.add_argument(
        "--condition",
        choices=list(CONDITIONS),
        help="DistillCfg.condition: where the embedding enters the generalists (first layer or every layer)",
    )
    parser.add_argument("--workers", type=int, default=available_cpus())
    args = parser.parse_args()
    if not (args.root / "il").is_dir():
        parser.error(f"--root {args.root}: no finished run there (no il/ folder)")
    base = get_preset(args.preset)
    zs = base.zero_shot_cfg
    try:
        if args.embedding_noise is not None:
            zs = replace(zs, embedding_noise=args.embedding_noise)
        if args.iterations is not None:
            zs = replace(zs, iterations=args.iterations)
        if args.bodies is not None:
            zs = replace(zs, bodies=tuple(int(v) for v in args.bodies.split(",")))
        if args.body_policy is not None:
            zs = replace(zs, body_policy=args.body_policy)
        if args.shared_iterations is not None:
            zs = replace(zs, shared_iterations=args.shared_iterations)
        if args.estimator_tracking_share is not None:
            zs = replace(zs, estimator=replace(zs.estimator, tracking_share=args.estimator_tracking_share))
    except (ConfigError, ValueError) as e:
        parser.error(str(e))
    rl = base.rl if args.rl_pool_size is None else replace(base.rl, pool_size=args.rl_pool_size)
    distill = base.distill if args.condition is None else replace(base.distill, condition=args.condition)
    cfg = replace(base, zero_shot=True, rl=rl, zero_shot_cfg=zs, distill=distill)
    try:
        run_zero_shot(cfg, args.root, resolve(Workers(args.workers)))
    except ConfigError as e:  # e.g. a root run with another body policy: one line, no traceback
        raise SystemExit(f"zero_shot_stage.py: error: {e}") from None


if __name__ == "__main__":
    main()
