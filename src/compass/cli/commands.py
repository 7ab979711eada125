"""The ``compass`` commands: one handler per sub-command, ``args`` in, exit status out.

Each handler imports the stages it runs when it runs, so that building the parser (and
``--help``) stays light.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

from compass import threads
from compass.config import ConfigError, override
from compass.sim.simcfg import CameraCfg, SimCfg

if TYPE_CHECKING:
    from compass.policies.closed_loop import KeptPolicies
    from compass.sim.env import NavVecEnv


def workers_of(args: argparse.Namespace) -> Any:
    """The ``compass.jobs.Workers`` of ``--workers`` / ``--ray-address`` / ``--job-threads``."""
    from compass.jobs import Workers

    count = args.workers if args.workers is not None else threads.available_cpus()
    return Workers(count, address=args.ray_address, threads=args.job_threads)


def _make_env(args: argparse.Namespace) -> NavVecEnv:
    from compass.sim.env import NavVecEnv

    cfg = SimCfg(
        num_envs=1,
        pool_size=1,
        scene=args.scene,
        embodiment=args.embodiment,
        seed=args.seed,
        camera=CameraCfg(height=args.height, width=args.width),
    )
    return NavVecEnv(cfg)


def cmd_sim_view(args: argparse.Namespace) -> int:
    """``compass sim view``: write the diagnostic view of a freshly reset env as PNG."""
    from compass.sim.viz import render_view, save_png

    out = Path(args.out)
    env = _make_env(args)
    try:
        env.reset()
        save_png(render_view(env), out)
    finally:
        env.close()
    print(f"wrote {out}")
    return 0


def cmd_sim_bodies(args: argparse.Namespace) -> int:
    """``compass sim bodies``: draw random robot bodies and write each as robot YAML."""
    from compass.sim.bodies import physical_features, sample_bodies, save_body
    from compass.sim.embodiments import get_embodiment

    exclude = [get_embodiment(e) for e in args.exclude]
    bodies = sample_bodies(args.n, args.seed, args.kinds, exclude=exclude, min_distance=args.min_distance)
    for body in bodies:
        path = save_body(body, args.out)
        feats = physical_features(body)
        print(
            f"{path}: {body.kind}, {body.height:.2f} m, {body.footprint.shape}, "
            f"vx <= {body.limits.vx_max:.2f} m/s, lag {body.locomotion.lag_tau:.2f} s "
            f"(features {min(feats):.2f}..{max(feats):.2f})"
        )
    return 0


def cmd_sim_video(args: argparse.Namespace) -> int:
    """``compass sim video``: roll out a scripted or random policy and write .mp4 / .gif."""
    import torch

    from compass.sim.viz import Policy, random_policy, record_video, scripted_policy

    out = Path(args.out)
    env = _make_env(args)
    policy: Policy = scripted_policy
    if args.policy == "random":
        policy = functools.partial(random_policy, generator=torch.Generator().manual_seed(args.seed))
    try:
        record_video(env, policy, args.steps, out, fps=args.fps)
    finally:
        env.close()
    print(f"wrote {out} ({args.steps} frames at {args.fps} fps)")
    return 0


def cmd_sim_bag(args: argparse.Namespace) -> int:
    """``compass sim bag``: what a robot would publish (camera, odometry, goal, route, cmd_vel) as .mcap."""
    from compass.data.rosbag import TOPICS, record_sim_bag

    if args.model is not None and not Path(args.model).is_file():
        raise ValueError(f"--model: {args.model}: no such model file (export one with `compass export`)")
    summary = record_sim_bag(args.out, args.embodiment, args.scene, args.steps, args.model, args.seed)
    driver = f"{Path(args.model).name} through Navigator" if args.model else "the teacher"
    print(
        f"wrote {summary.path}: {summary.steps} steps, {summary.episodes} goals, driven by {driver} "
        f"(topics: {', '.join(v for k, v in TOPICS.items() if k != 'status')})"
    )
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """``compass replay``: feed a bag through Navigator as the ROS 2 node would; cmd_vel to .mcap."""
    from compass.data.rosbag import replay_bag

    if not Path(args.model).is_file():
        raise ValueError(f"--model: {args.model}: no such model file (export one with `compass export`)")
    summary = replay_bag(args.bag, args.model, args.out, args.embodiment)
    stops = ", ".join(f"{k} {v}" for k, v in sorted(summary.stops.items())) or "none"
    print(f"wrote {summary.path}: {summary.steps} commands for {summary.episodes} goals; stops: {stops}")
    return 0


def cmd_pipeline(args: argparse.Namespace) -> int:
    """``compass pipeline``: run the stages of the workflow that exist, with checkpoints."""
    from compass.pipeline import run_pipeline
    from compass.presets import get_preset

    cfg = get_preset(args.preset)
    if args.ablations:
        cfg = dataclasses.replace(cfg, ablations=True)
    if args.zero_shot:
        cfg = dataclasses.replace(cfg, zero_shot=True)
    if args.body_policy is not None:
        if not args.zero_shot:
            raise ConfigError("--body-policy applies to the zero-shot stage: add --zero-shot")
        zs = dataclasses.replace(cfg.zero_shot_cfg, body_policy=args.body_policy)
        cfg = dataclasses.replace(cfg, zero_shot_cfg=zs)
    root = Path(args.root) / cfg.name if args.root else Path("runs") / cfg.name
    try:
        run_pipeline(cfg, root, force=args.force, workers=workers_of(args))
    finally:
        from compass.jobs import shutdown

        shutdown()
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    """``compass benchmark``: evaluate every trained model of a pipeline run; Table 1 report."""
    from compass.pipeline import run_benchmark
    from compass.presets import get_preset

    cfg = get_preset(args.preset)
    if args.trials is not None:
        cfg = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, trials=args.trials))
    try:
        run_benchmark(cfg, args.runs or Path("runs") / cfg.name, args.out, workers=workers_of(args))
    finally:
        from compass.jobs import shutdown

        shutdown()
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``compass report``: a run's results table, written between the markers of the docs page (and README)."""
    from compass.eval.report import write_report
    from compass.presets import get_preset

    cfg = get_preset(args.preset)
    robots = list(dict.fromkeys([*cfg.rl_embodiments, *cfg.eval.embodiments]))
    short = (Path(args.readme),) if args.readme else ()
    print(write_report(Path(args.run), cfg.eval, robots, [Path(args.out)], short))
    print(f"wrote {', '.join(map(str, [args.out, *short]))}")
    return 0


def cmd_demos_record(args: argparse.Namespace) -> int:
    """``compass demos record``: teacher demonstrations to HDF5 (resumable)."""
    from compass.data.config import RecordCfg
    from compass.data.demos import record_demos
    from compass.progress import progress_bar

    out = Path(args.out)
    cfg = RecordCfg(
        episodes=args.episodes,
        scene=args.scene,
        embodiment=args.embodiment,
        num_envs=args.num_envs,
        pool_size=args.pool_size,
        camera_height=args.height,
        camera_width=args.width,
        seed=args.seed,
    )
    if args.force:
        from compass.data.episodes import remove_dataset

        remove_dataset(out)
    bars: list[Any] = []  # drawn at the first progress report, after the file was checked

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(progress_bar(total=total, desc="demos", unit="ep"))
        bars[0].update(done - bars[0].n)

    record_demos(cfg, out, progress=progress)
    for bar in bars:
        bar.close()
    print(f"wrote {out}")
    return 0


def cmd_dataset_export(args: argparse.Namespace) -> int:
    """``compass dataset export``: demonstrations as a LeRobot v3.0 dataset (atomic)."""
    from compass.data.lerobot import export_lerobot
    from compass.progress import progress_bar

    bars: list[Any] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(progress_bar(total=total, desc="export", unit="ep"))
        bars[0].update(done - bars[0].n)

    summary = export_lerobot(args.source, args.out, force=args.force, progress=progress)
    for bar in bars:
        bar.close()
    print(
        f"wrote {summary.out}: LeRobot v3.0 ({summary.kind}), {summary.episodes} episodes, "
        f"{summary.frames} frames in {summary.files} file(s), {summary.seconds:.1f} s"
    )
    return 0


def cmd_dataset_import(args: argparse.Namespace) -> int:
    """``compass dataset import``: an exported specialist rollout back to its HDF5 schema."""
    from compass.data.lerobot import import_lerobot

    print(f"wrote {import_lerobot(args.source, args.out, force=args.force)}")
    return 0


def cmd_train_il(args: argparse.Namespace) -> int:
    """``compass train il``: train (or resume) the base policy on demonstrations."""
    from compass.presets import get_preset

    cfg = get_preset(args.preset).il
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, steps=args.steps)
    from compass.train.il import train_il

    run = train_il(args.data, args.out, cfg)
    print(f"trained base policy in {run} (TensorBoard: tensorboard --logdir {run / 'tb'})")
    return 0


def cmd_train_rl(args: argparse.Namespace) -> int:
    """``compass train rl``: residual PPO specialist (or RL from scratch) for one embodiment."""
    from compass.presets import get_preset
    from compass.train.residual_rl import train_residual

    robots = tuple(r for r in args.embodiment.split(",") if r)
    cfg = dataclasses.replace(
        get_preset(args.preset).rl,
        embodiment=robots[0] if len(robots) == 1 else args.embodiment,
        residual=not args.scratch,
        depth_critic=args.depth_critic,
        curriculum=args.curriculum,
        route=args.route,
    )
    if args.iterations is not None:
        cfg = dataclasses.replace(cfg, iterations=args.iterations)
    if args.scene is not None:
        cfg = dataclasses.replace(cfg, scene=args.scene)
    if len(robots) > 1:
        cfg = cfg.shared_by(robots)
    cfg = override(cfg, args.set)
    from compass.train import distributed

    torchrun = distributed.from_environment()
    if args.nproc > 1 and torchrun is None:
        from compass.policies.runs import resolve_checkpoint

        resolve_checkpoint(
            args.base, "base", "train it with `compass train il`"
        )  # one line, not K tracebacks
        run = distributed.launch(args.base, args.out, cfg, args.nproc)
    else:
        run = train_residual(args.base, args.out, cfg, rank=torchrun)
        if torchrun is not None and not torchrun.main:
            return 0
    print(f"trained {'RL-from-scratch' if args.scratch else 'residual'} policy in {run}")
    return 0


def cmd_train_estimator(args: argparse.Namespace) -> int:
    """``compass train estimator``: the body estimator on random bodies, saved with its ONNX."""
    from compass.train.config import EstimatorCfg

    cfg = override(EstimatorCfg(), args.set)
    from compass.train.body_estimator import save_estimator, train_estimator

    out = save_estimator(train_estimator(cfg), cfg, args.out)
    print(f"trained a body estimator on {cfg.bodies} random bodies in {out} (estimator.pt, estimator.onnx)")
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    """``compass record``: roll out a specialist for distillation (resumable)."""
    from compass.data.config import SpecialistRecordCfg
    from compass.data.specialists import record_specialist

    out = Path(args.out)
    cfg = SpecialistRecordCfg(
        episodes=args.episodes, scene=args.scene, num_envs=args.num_envs, seed=args.seed
    )
    record_specialist(args.policy, out, cfg, embodiment=args.embodiment)
    print(f"wrote {out}")
    return 0


def cmd_distill(args: argparse.Namespace) -> int:
    """``compass distill``: KL-distil the specialists in a folder into one generalist."""
    from compass.train.config import DistillCfg
    from compass.train.distill import train_distill

    cfg = DistillCfg(
        embedding=args.embedding,
        loss=args.loss,
        data=args.episodes,
        steps=args.steps,
        exclude=args.exclude,
        embedding_noise=args.embedding_noise,
        seed=args.seed,
        condition=args.condition,
    )
    run = train_distill(args.data, args.out, cfg)
    print(f"trained generalist in {run}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """``compass eval``: closed-loop SR / WTT per scene family, JSON result file."""
    from compass.eval.evaluate import evaluate, format_table
    from compass.policies.closed_loop import KeptPolicies, policy_setup

    estimator, fields = _estimator_args(args)
    name, factory, camera, trained_route = policy_setup(args.policy, estimator, fields)
    scenes = [s for s in args.scenes.split(",") if s]
    out = Path(args.out) if args.out else None
    kept = KeptPolicies(factory) if estimator is not None else None  # the policies, for their estimates
    report = evaluate(
        kept.make if kept is not None else factory,
        name,
        args.embodiment,
        scenes,
        args.trials,
        out=out,
        num_envs=args.num_envs,
        seed=args.seed,
        route=args.route or trained_route,
        map_mismatch=args.map_mismatch,
        camera=camera,  # the one its models were trained with
        collision_check=args.collision_check == "on",
        recovery=args.recovery == "on",
    )
    print(format_table(report))
    if kept is not None:
        _report_estimate(kept, out)
    if out is not None:
        print(f"wrote {out}")
    return 0


def _estimator_args(args: argparse.Namespace) -> tuple:
    """``--estimator`` loaded and the fields ``--estimate`` names (default: those the robot's file leaves out)."""
    if args.estimator is None:
        if args.estimate is not None:
            raise ValueError("--estimate needs --estimator (a folder from `compass train estimator`)")
        return None, ()
    from compass.models.body_estimator import load_estimator
    from compass.sim.estimation import ESTIMATED, check_fields, unstated

    if args.estimate is None:
        fields = unstated(args.embodiment)
        if not fields:
            raise ValueError(
                f"{args.embodiment} states every field the estimator gives; name those to estimate "
                f"with --estimate (comma list of {','.join(ESTIMATED)}, or all)"
            )
    else:
        fields = (
            ESTIMATED if args.estimate == "all" else check_fields([f for f in args.estimate.split(",") if f])
        )
    return load_estimator(args.estimator), fields


def _report_estimate(kept: KeptPolicies, out: Path | None) -> None:
    """Print (and add to the result JSON) the mean estimate over the evaluation's envs, in units."""
    import json

    from compass.sim.estimation import mean_reading

    n, est = mean_reading(kept.estimates())
    if not n:
        print("estimated: no env drove the 3 s a reading needs")
        return
    est = {f: round(v, 3) for f, v in est.items()}
    print(f"estimated ({n} envs): " + ", ".join(f"{k} {v:g}" for k, v in est.items()))
    if out is not None:
        data = json.loads(out.read_text())
        data["estimated"] = est
        out.write_text(json.dumps(data, indent=1) + "\n")


def cmd_export(args: argparse.Namespace) -> int:
    """``compass export``: a base, specialist or generalist run folder to ONNX."""
    from compass.export import export_onnx

    out = export_onnx(args.policy, args.out, args.embodiment, opset=args.opset)
    from compass.runtime import Navigator

    info = Navigator(out, args.embodiment).info
    print(
        f"wrote {out}: {info.kind} for {info.embodiment}, image {info.image[0]}x{info.image[1]}, opset {args.opset}"
    )
    slot = info.extra.get("onehot_slot")
    if slot is not None:
        print(
            f"note: {info.embodiment} was not among the generalist's robots ({', '.join(info.extra['trained'])}); "
            f"it uses {slot}'s one-hot slot (the nearest by physical embedding)"
        )
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    """``compass play``: drive the simulator only through ``compass.runtime.Navigator``."""
    from compass.eval.evaluate import evaluate, format_table
    from compass.eval.play import NavigatorPolicy, model_camera
    from compass.sim.env import NavVecEnv
    from compass.sim.viz import record_video

    video = Path(args.out) if args.out else None
    if args.trials == 0 and video is None:
        raise ValueError("--trials 0 runs no evaluation: give --out for a video, or --trials >= 1")
    model = Path(args.model)
    if not model.is_file():
        raise ValueError(f"{model}: no such model file (export one with `compass export`)")
    camera = CameraCfg(*model_camera(model))
    kwargs = {"goal_tolerance": args.goal_tolerance}

    def factory(env: NavVecEnv) -> NavigatorPolicy:
        return NavigatorPolicy(env, model, **kwargs)

    if args.trials > 0:
        report = evaluate(
            factory,
            f"onnx:{model.name}",
            args.embodiment,
            [args.scene],
            args.trials,
            out=Path(args.json) if args.json else None,
            num_envs=args.num_envs,
            seed=args.seed,
            camera=camera,
        )
        print(format_table(report))
    if video is not None:
        cfg = SimCfg(num_envs=1, embodiment=args.embodiment, scene=args.scene, camera=camera, seed=args.seed)
        env = NavVecEnv(cfg)
        try:
            record_video(env, factory(env), args.steps, video)
        finally:
            env.close()
        print(f"wrote {video} ({args.steps} frames)")
    return 0
