r"""Does residual PPO learn where the answer is known? The controlled learner test (JSON).

The ``bend`` scene is a 1.4 m wide L-shaped corridor in which every 3.5-5 m task rounds one
90-degree corner, with the inner corner beside the robot as it turns: the office's failure in
one place. The answer is known: the blind route follower, which only tracks the route,
solves it. The base, trained on Carter's demonstrations, drives a laggy H1 into the corner.
This script trains a residual specialist there from the base (the preset's PPO settings,
``--iterations`` of them; resumed if ``--out`` has checkpoints) and evaluates the base, the
follower and the specialist on the same ``--trials`` seeded tasks (the evaluation seed, not
the training one). The goal: the specialist reaches ``--goal`` SR.

    python benchmarks/learner_check.py --base runs/standard/il --embodiment h1 --out runs/learner_check

``--scene detour`` is the other controlled case: a 2.8 m wide corridor with one box in its
middle that the building's map misses, so the replanned route goes round it once the camera
has seen it, and the robot passes it with the box beside it and out of view (the map-blocked
office tasks' failure in one place; ``compass.sim.scenes.families.detour``).

``--tiny-base DIR`` first trains a small base of its own into DIR (teacher demonstrations on
Carter in the ``bend`` scene, a small world model). The reduced form the test suite runs:

    python benchmarks/learner_check.py --tiny-base runs/small0 --out runs/small0/rl --iterations 30 \
        --trials 32 --no-follower --threads 1 --h1-circle [--tiny-base-seed 1]

``--num-envs 32`` gives the half batch the test first ran at; ``--set`` changes the residual's
PPO (``--set steps_per_env=64``, ``--set schedule=fixed``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from compass import threads
from compass.config import ConfigError, override
from compass.data.config import RecordCfg
from compass.data.demos import record_demos
from compass.eval.config import EvalCfg
from compass.eval.evaluate import evaluate_scene
from compass.models.config import WorldModelCfg
from compass.policies.closed_loop import policy_setup
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
from compass.sim.scenes.families import BEND_GOAL_DISTANCE, DETOUR_GOAL_DISTANCE
from compass.train.config import ILCfg, ResidualPPOCfg
from compass.train.il import train_il
from compass.train.residual_rl import train_residual

SCENE = "bend"
"""The reduced form's scene (the test suite's)."""
SCENES = {"bend": (BEND_GOAL_DISTANCE, 1), "detour": (DETOUR_GOAL_DISTANCE, 16)}
"""Each controlled scene's start-goal distances and scene instances (the bend has one geometry)."""
EVAL_ENVS = 32
"""Envs of each evaluation batch (the pipeline's): trial k is the same task for every policy."""
SMALL_MODEL = WorldModelCfg(
    image_height=32,
    image_width=48,
    channels=(8, 16, 16, 32),
    embed_dim=64,
    speed_dim=16,
    deter_dim=64,
    stoch_dim=16,
    action_embed_dim=16,
    route_hidden=32,
    policy_dim=64,
    attn_heads=2,
    decoder_channels=8,
)
"""The ``--tiny-base`` world model (32 x 48 images)."""


def train_small_base(out: Path, episodes: int, il_steps: int, seed: int = 0) -> Path:
    """A small base of Carter's teacher demonstrations in the ``bend`` scene (``--tiny-base``)."""
    demos = out / "demos.h5"
    if not demos.exists():
        record = RecordCfg(
            episodes=episodes,
            scene=SCENE,
            num_envs=16,
            pool_size=1,
            camera_height=SMALL_MODEL.image_height,
            camera_width=SMALL_MODEL.image_width,
            seed=seed,
        )
        record_demos(record, demos)
    il = ILCfg(model=SMALL_MODEL, steps=il_steps, eval_every=il_steps, checkpoint_every=il_steps, seed=seed)
    return train_il(demos, out / "il", il, show_progress=False)


def circle_h1(folder: Path) -> Path:
    """H1's YAML with the circle footprint (r 0.30) the reduced test was measured on (``--h1-circle``).

    H1 now has a box footprint; the YAML is written into ``folder``.
    On the box (0.22 x 0.57 m) the same seed gave base 34.4 % SR / 43.8 % collisions and, after
    30 iterations, 59.4 / 40.6 %: SR up, collisions not (docs/experiments.md).
    """
    shipped = resources.files("compass.sim").joinpath("robots", "h1.yaml").read_text()
    body = [line for line in shipped.splitlines() if not line.startswith(("name:", "footprint:"))]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "h1_circle.yaml"
    path.write_text("\n".join(["name: h1_circle", "footprint: {shape: circle, radius: 0.30}", *body]) + "\n")
    return path


def ppo_cfg(
    preset: str, embodiment: str, iterations: int, num_envs: int | None = None, scene: str = SCENE
) -> ResidualPPOCfg:
    """The preset's residual PPO, on the controlled ``scene``'s tasks."""
    rl = get_preset(preset).rl
    goal_distance, pool = SCENES[scene]
    return replace(
        rl,
        embodiment=embodiment,
        scene=scene,
        pool_size=pool,
        goal_distance=goal_distance,
        blocked_share=None,  # tasks as they come: the bend has nothing the map misses, the detour's box blocks every one
        iterations=iterations,
        checkpoint_every=max(1, min(rl.checkpoint_every, iterations)),
        num_envs=num_envs or rl.num_envs,
    )


def evaluate(policy: str, embodiment: str, trials: int, num_envs: int, scene: str = SCENE) -> dict[str, Any]:
    """SR, collision rate and failure causes of ``policy`` on the controlled scene's evaluation tasks."""
    _, factory, camera, route = policy_setup(policy)
    goal_distance, pool = SCENES[scene]
    result, records = evaluate_scene(
        factory,
        embodiment,
        scene,
        trials,
        num_envs=num_envs,
        seed=EvalCfg().seed,
        camera=camera,
        pool_size=pool,
        show_progress=False,
        route=route,
        goal_distance=goal_distance,
    )
    failed = [r for r in records if not r["success"]]
    return {
        "sr": round(result.sr, 4),
        "collision_rate": round(result.collision_rate, 4),
        "fall_rate": round(result.fall_rate, 4),
        "timeout_rate": round(result.timeout_rate, 4),
        "causes": dict(Counter(r["cause"] for r in failed)),
        "hit_view": dict(Counter(r["hit_view"] for r in failed if r["hit_view"])),
    }


def run(
    base: str | Path,
    embodiment: str,
    out: Path,
    iterations: int,
    trials: int,
    preset: str = DEFAULT_PRESET,
    num_envs: int | None = None,
    eval_envs: int = EVAL_ENVS,
    follower: bool = True,
    scene: str = SCENE,
    sets: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Train the residual on ``scene`` from ``base`` and evaluate base, follower and specialist.

    ``sets``: ``KEY=VALUE`` overrides of the residual's ``ResidualPPOCfg`` (``--set``).
    """
    cfg = override(ppo_cfg(preset, embodiment, iterations, num_envs, scene), sets)
    curve: list[float] = []
    t = time.perf_counter()
    train_residual(
        base,
        out,
        cfg,
        show_progress=False,
        on_iteration=lambda i, s: curve.append(s.get("episode/sr", float("nan"))),
    )
    ppo_s = time.perf_counter() - t
    rows = {"base": evaluate(str(base), embodiment, trials, eval_envs, scene)}
    if follower:
        rows["follower"] = evaluate("follower", embodiment, trials, eval_envs, scene)
    rows["specialist"] = evaluate(str(out), embodiment, trials, eval_envs, scene)
    return {
        "scene": scene,
        "embodiment": embodiment,
        "base": str(base),
        "trials": trials,
        "ppo": {
            "iterations": iterations,
            "env_steps": iterations * cfg.num_envs * cfg.steps_per_env,
            "seconds_this_call": round(ppo_s, 1),
            "training_sr_per_iteration": [round(v, 3) for v in curve],
        },
        **rows,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--base", default="runs/standard/il", help="base-policy run folder")
    parser.add_argument(
        "--tiny-base", default=None, help="train a small base of its own into this folder first"
    )
    parser.add_argument("--tiny-base-seed", type=int, default=0, help="the small base's demos and IL seed")
    parser.add_argument("--il-steps", type=int, default=1000, help="the small base's IL steps")
    parser.add_argument("--num-envs", type=int, default=None, help="PPO envs (default: the preset's)")
    parser.add_argument("--no-follower", action="store_true", help="skip the follower's evaluation")
    parser.add_argument("--embodiment", default="h1")
    parser.add_argument(
        "--h1-circle",
        action="store_true",
        help="drive H1 with the circle footprint (r 0.30) the reduced test uses (overrides --embodiment)",
    )
    parser.add_argument(
        "--scene",
        choices=tuple(SCENES),
        default=SCENE,
        help="the controlled scene (the small base's is the bend)",
    )
    parser.add_argument("--out", default="runs/learner_check", help="the specialist's run folder")
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--trials", type=int, default=128)
    parser.add_argument("--goal", type=float, default=0.9, help="the specialist's SR goal")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument(
        "--compare", action="append", default=[], help="also evaluate this policy run folder (repeatable)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a ResidualPPOCfg field, e.g. --set steps_per_env=64 --set schedule=fixed",
    )
    args = parser.parse_args()
    if args.iterations < 1 or args.trials < 1:
        parser.error("need --iterations >= 1 and --trials >= 1")
    try:
        override(ppo_cfg(args.preset, args.embodiment, args.iterations, args.num_envs, args.scene), args.set)
    except (ConfigError, ValueError) as e:
        parser.error(str(e))
    threads.configure(args.threads)
    if args.h1_circle:
        args.embodiment = str(circle_h1(Path(args.out).parent / "robots"))
    base: str | Path = args.base
    if args.tiny_base:
        base = train_small_base(
            Path(args.tiny_base), episodes=96, il_steps=args.il_steps, seed=args.tiny_base_seed
        )
    report = run(
        base,
        args.embodiment,
        Path(args.out),
        args.iterations,
        args.trials,
        args.preset,
        num_envs=args.num_envs,
        follower=not args.no_follower,
        scene=args.scene,
        sets=tuple(args.set),
    )
    for policy in args.compare:
        report[policy] = evaluate(policy, args.embodiment, args.trials, EVAL_ENVS, args.scene)
    report["goal_sr"] = args.goal
    report["goal_met"] = report["specialist"]["sr"] >= args.goal
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
