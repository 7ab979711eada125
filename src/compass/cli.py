"""The ``compass`` command line: simulator pictures, demonstrations, training, evaluation.

Strings become objects here and nowhere else. Configuration and value errors end as one
line ``compass: error: <message>`` on stderr with exit status 2, and no output file.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import torch

from compass import __version__, threads
from compass.config import ConfigError, override
from compass.sim.env import NavVecEnv
from compass.sim.scenes import EVAL_FAMILIES
from compass.sim.simcfg import ROUTE_KINDS, CameraCfg, SimCfg
from compass.sim.viz import (
    VIDEO_SUFFIXES,
    Policy,
    random_policy,
    record_video,
    render_view,
    save_png,
    scripted_policy,
)


class _UsageError(Exception):
    """A command-line usage error (bad or missing argument)."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors raise instead of exiting the interpreter."""

    def error(self, message: str) -> NoReturn:
        """Raise ``_UsageError`` naming the problem and where to find help."""
        raise _UsageError(f"{message} (see '{self.prog} --help')")


def _share(text: str) -> float:
    """An argparse type: a number in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got '{text}'") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text}")
    return value


def _count(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum`` (the message names the flag)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got '{text}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


def _worker_count(text: str) -> int | None:
    """An argparse type for ``--workers``: ``auto`` (None: one per CPU) or an integer >= 1."""
    if text.strip().lower() == "auto":
        return None
    return _count(1)(text)


def _workers_of(args: argparse.Namespace) -> Any:
    """The ``compass.jobs.Workers`` of ``--workers`` / ``--ray-address`` / ``--job-threads``."""
    from compass.jobs import Workers

    count = args.workers if args.workers is not None else threads.available_cpus()
    return Workers(count, address=args.ray_address, threads=args.job_threads)


def _add_worker_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers",
        type=_worker_count,
        default=1,
        help="run each stage's independent jobs (specialists, evaluation cells, datasets) this many at a time "
        "as Ray tasks; 'auto': one per CPU (default 1: in this process)",
    )
    parser.add_argument(
        "--ray-address", default=None, help="an existing Ray cluster's address (default: start a local one)"
    )
    parser.add_argument(
        "--job-threads",
        type=_count(1),
        default=None,
        help="threads per job (default: this process's threads / --workers, at least 1)",
    )


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_writable(path: Path, folder: bool) -> None:
    """Raise ``argparse.ArgumentTypeError`` unless ``path`` (a file or folder) can be written.

    Creates nothing: it finds the nearest existing folder on the way and writes (and removes)
    a probe file there, which also catches read-only file systems.
    """
    if folder and path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file, expected a folder")
    if not folder and path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, expected a file path")
    base = _nearest_existing(path if folder else path.parent)
    if not base.is_dir():
        raise argparse.ArgumentTypeError(f"cannot create {path}: {base} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as err:
        raise argparse.ArgumentTypeError(f"cannot write to {base} ({err.strerror or err})") from None


def _out_file(*suffixes: str) -> Callable[[str], Path]:
    """An argparse type: a file path that can be written, ending in one of ``suffixes``."""

    def parse(text: str) -> Path:
        path = Path(text)
        if suffixes and path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"must end in {' or '.join(suffixes)}, got '{path.name}'")
        _check_writable(path, folder=False)
        return path

    return parse


def _out_dir(text: str) -> Path:
    """An argparse type: a folder that exists or can be created, and written."""
    path = Path(text)
    _check_writable(path, folder=True)
    return path


def _make_env(args: argparse.Namespace) -> NavVecEnv:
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
    out = Path(args.out)
    env = _make_env(args)
    try:
        env.reset()
        save_png(render_view(env), out)
    finally:
        env.close()
    print(f"wrote {out}")
    return 0


def cmd_sim_video(args: argparse.Namespace) -> int:
    """``compass sim video``: roll out a scripted or random policy and write .mp4 / .gif."""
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
    root = Path(args.root) / cfg.name if args.root else Path("runs") / cfg.name
    try:
        run_pipeline(cfg, root, force=args.force, workers=_workers_of(args))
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
        run_benchmark(cfg, args.runs or Path("runs") / cfg.name, args.out, workers=_workers_of(args))
    finally:
        from compass.jobs import shutdown

        shutdown()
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
    if args.force and out.exists():
        out.unlink()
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

    cfg = dataclasses.replace(
        get_preset(args.preset).rl,
        embodiment=args.embodiment,
        residual=not args.scratch,
        depth_critic=args.depth_critic,
        curriculum=args.curriculum,
        route=args.route,
    )
    if args.iterations is not None:
        cfg = dataclasses.replace(cfg, iterations=args.iterations)
    if args.scene is not None:
        cfg = dataclasses.replace(cfg, scene=args.scene)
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


def cmd_record(args: argparse.Namespace) -> int:
    """``compass record``: roll out a specialist for distillation (resumable)."""
    from compass.data.config import SpecialistRecordCfg
    from compass.data.specialists import record_specialist

    out = Path(args.out)
    cfg = SpecialistRecordCfg(
        episodes=args.episodes, scene=args.scene, num_envs=args.num_envs, seed=args.seed
    )
    record_specialist(args.policy, out, cfg)
    print(f"wrote {out}")
    return 0


def cmd_distill(args: argparse.Namespace) -> int:
    """``compass distill``: KL-distil the specialists in a folder into one generalist."""
    from compass.train.config import DistillCfg
    from compass.train.distill import train_distill

    cfg = DistillCfg(embedding=args.embedding, loss=args.loss, data=args.episodes, steps=args.steps)
    run = train_distill(args.data, args.out, cfg)
    print(f"trained generalist in {run}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """``compass eval``: closed-loop SR / WTT per scene family, JSON result file."""
    from compass.eval.evaluate import evaluate, format_table
    from compass.policies.closed_loop import policy_factory

    name, factory = policy_factory(args.policy)
    scenes = [s for s in args.scenes.split(",") if s]
    out = Path(args.out) if args.out else None
    report = evaluate(
        factory,
        name,
        args.embodiment,
        scenes,
        args.trials,
        out=out,
        num_envs=args.num_envs,
        seed=args.seed,
        route=args.route,
        map_mismatch=args.map_mismatch,
    )
    print(format_table(report))
    if out is not None:
        print(f"wrote {out}")
    return 0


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


def _add_env_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="office", help="scene family or scene file path")
    parser.add_argument("--embodiment", default="h1", help="built-in robot name or robot YAML")
    parser.add_argument("--seed", type=int, default=0, help="seed of scenes and tasks")
    parser.add_argument("--height", type=_count(8), default=64, help="camera image height, pixels")
    parser.add_argument("--width", type=_count(8), default=96, help="camera image width, pixels")


def build_parser() -> argparse.ArgumentParser:
    """The ``compass`` argument parser with its sub-commands."""
    parser = _Parser(prog="compass", description="COMPASS cross-embodiment navigation, CPU first")
    parser.add_argument("--version", action="version", version=f"compass {__version__}")
    parser.add_argument(
        "--threads",
        type=_count(1),
        default=None,
        help=f"threads for PyTorch, numba and the ray engine (default: ${threads.ENV_VAR}, else the CPUs this process may use)",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = commands.add_parser("sim", help="look at the simulator")
    sim_commands = sim.add_subparsers(dest="sim_command", required=True, metavar="SIM_COMMAND")
    view = sim_commands.add_parser("view", help="camera images and top-down map as PNG")
    _add_env_args(view)
    view.add_argument("--out", required=True, type=_out_file(".png"), help="output .png path")
    view.set_defaults(handler=cmd_sim_view)
    video = sim_commands.add_parser("video", help="a rollout of a simple policy as .mp4/.gif")
    _add_env_args(video)
    video.add_argument("--policy", choices=("scripted", "random"), default="scripted")
    video.add_argument("--steps", type=_count(1), default=200, help="control steps (= frames)")
    video.add_argument("--fps", type=_count(1), default=10, help="frames per second")
    video.add_argument(
        "--out", required=True, type=_out_file(*VIDEO_SUFFIXES), help="output .mp4 or .gif path"
    )
    video.set_defaults(handler=cmd_sim_video)
    bag = sim_commands.add_parser("bag", help="a ROS 2 bag (.mcap) of what the robot publishes")
    bag.add_argument("--scene", default="office", help="scene family or scene file path")
    bag.add_argument("--embodiment", default="h1", help="built-in robot name or robot YAML")
    bag.add_argument("--seed", type=int, default=0, help="seed of scenes and tasks")
    bag.add_argument("--model", default=None, help="an exported .onnx model drives (default: the teacher)")
    bag.add_argument("--steps", type=_count(1), default=300, help="control steps (0.1 s each)")
    bag.add_argument("--out", required=True, type=_out_file(".mcap"), help="output .mcap file")
    bag.set_defaults(handler=cmd_sim_bag)

    pipeline = commands.add_parser("pipeline", help="run the COMPASS workflow with stage checkpoints")
    pipeline.add_argument("--preset", choices=("quick", "standard", "paper"), default="standard")
    pipeline.add_argument("--root", type=_out_dir, default=None, help="output folder (default runs/<preset>)")
    pipeline.add_argument("--force", default=None, help="redo this stage (later stages keep their outputs)")
    pipeline.add_argument(
        "--ablations",
        action="store_true",
        help="also run the paper's Table 2-3 ablations (standard: 28 min on 2 cores)",
    )
    _add_worker_flags(pipeline)

    bench = commands.add_parser(
        "benchmark", help="evaluate base, specialists and generalists; Table 1 report"
    )
    bench.add_argument("--preset", choices=("quick", "standard", "paper"), default="standard")
    bench.add_argument("--runs", default=None, help="a pipeline run folder (default runs/<preset>)")
    bench.add_argument("--out", type=_out_dir, default="results", help="report folder")
    bench.add_argument("--trials", type=_count(1), default=None, help="override the preset's trials per cell")
    _add_worker_flags(bench)
    bench.set_defaults(handler=cmd_benchmark)
    pipeline.set_defaults(handler=cmd_pipeline)

    demos = commands.add_parser("demos", help="teacher demonstrations")
    demos_commands = demos.add_subparsers(dest="demos_command", required=True, metavar="DEMOS_COMMAND")
    record = demos_commands.add_parser("record", help="record teacher demonstrations to HDF5")
    record.add_argument("--episodes", type=_count(1), default=200)
    record.add_argument(
        "--out",
        required=True,
        type=_out_file(".h5", ".hdf5"),
        help="output .h5 path (an existing one is resumed)",
    )
    record.add_argument("--scene", default="training_mix")
    record.add_argument("--embodiment", default="carter")
    record.add_argument("--num-envs", type=_count(1), default=16)
    record.add_argument("--pool-size", type=_count(1), default=8)
    record.add_argument("--height", type=_count(8), default=64)
    record.add_argument("--width", type=_count(8), default=96)
    record.add_argument("--seed", type=int, default=0)
    record.add_argument("--force", action="store_true", help="start over instead of resuming")
    record.set_defaults(handler=cmd_demos_record)

    train = commands.add_parser("train", help="train a stage")
    train_commands = train.add_subparsers(dest="train_command", required=True, metavar="TRAIN_COMMAND")
    il = train_commands.add_parser("il", help="stage 1: world model + base policy from demonstrations")
    il.add_argument(
        "--data",
        required=True,
        help="demonstrations: an .h5 file, or a folder of shards (runs/<preset>/demos)",
    )
    il.add_argument("--out", required=True, type=_out_dir, help="run folder (resumed if it has checkpoints)")
    il.add_argument("--preset", choices=("quick", "standard", "paper"), default="standard")
    il.add_argument("--steps", type=_count(1), default=None, help="override the preset's step count")
    il.set_defaults(handler=cmd_train_il)

    rl = train_commands.add_parser("rl", help="stage 2: residual PPO specialist on the frozen base")
    rl.add_argument("--embodiment", required=True, help="robot to specialise for")
    rl.add_argument("--base", required=True, help="base-policy run folder (stage 1)")
    rl.add_argument("--out", required=True, type=_out_dir, help="run folder (resumed if it has checkpoints)")
    rl.add_argument("--preset", choices=("quick", "standard", "paper"), default="standard")
    rl.add_argument("--iterations", type=_count(1), default=None, help="override the preset's PPO iterations")
    rl.add_argument("--scene", default=None, help="scene subset, e.g. warehouse_multi_rack")
    rl.add_argument("--scratch", action="store_true", help="RL from scratch: no base action")
    rl.add_argument("--depth-critic", action="store_true", help="critic on the privileged depth image")
    rl.add_argument("--curriculum", action="store_true", help="goal-distance curriculum")
    rl.add_argument(
        "--nproc",
        type=_count(1),
        default=1,
        help="data-parallel ranks on this machine (torch.distributed, gloo): each steps its own num_envs envs",
    )
    rl.add_argument(
        "--route",
        choices=ROUTE_KINDS,
        default="planned",
        help="route in training: A* on the building's map (default), on the true map, or the paper's straight line",
    )
    rl.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any ResidualPPOCfg field, e.g. --set learning_rate=3e-4 --set schedule=fixed",
    )
    rl.set_defaults(handler=cmd_train_rl)

    rec = commands.add_parser("record", help="stage 3: roll out a specialist for distillation")
    rec.add_argument("--policy", required=True, help="specialist run folder")
    rec.add_argument(
        "--out", required=True, type=_out_file(".h5", ".hdf5"), help="output .h5 (an existing one is resumed)"
    )
    rec.add_argument("--episodes", type=_count(1), default=256)
    rec.add_argument("--scene", default="training_mix")
    rec.add_argument("--num-envs", type=_count(1), default=32)
    rec.add_argument("--seed", type=int, default=500)
    rec.set_defaults(handler=cmd_record)

    dis = commands.add_parser("distill", help="stage 3: distil specialists into one generalist")
    dis.add_argument("--data", required=True, help="folder of specialist .h5 datasets")
    dis.add_argument("--out", required=True, type=_out_dir, help="generalist run folder")
    dis.add_argument("--embedding", choices=("physical", "onehot"), default="physical")
    dis.add_argument("--loss", choices=("kl", "mse"), default="kl")
    dis.add_argument(
        "--episodes", choices=("all", "good"), default="all", help="all episodes or successful ones"
    )
    dis.add_argument("--steps", type=_count(1), default=4000)
    dis.set_defaults(handler=cmd_distill)

    ev = commands.add_parser("eval", help="closed-loop SR / WTT of a policy")
    ev.add_argument("--policy", required=True, help="a run folder, or 'teacher'")
    ev.add_argument("--embodiment", default="carter")
    ev.add_argument("--scenes", default=",".join(EVAL_FAMILIES))
    ev.add_argument("--trials", type=_count(1), default=128)
    ev.add_argument("--num-envs", type=_count(1), default=16)
    ev.add_argument("--seed", type=int, default=1000)
    ev.add_argument(
        "--route",
        choices=ROUTE_KINDS,
        default="planned",
        help="route the policy sees: A* on the building's map (default), on the true map (oracle), or the paper's straight line",
    )
    ev.add_argument(
        "--map-mismatch",
        type=_share,
        default=None,
        help="share of movable objects the building's map misses, in [0, 1] (0: true map; default: per family)",
    )
    ev.add_argument("--out", type=_out_file(".json"), default=None, help="write the JSON result file here")
    ev.set_defaults(handler=cmd_eval)

    ex = commands.add_parser("export", help="export a base / specialist / generalist to ONNX")
    ex.add_argument("--policy", required=True, help="a base, specialist or generalist run folder")
    ex.add_argument("--embodiment", default=None, help="robot (name or YAML); needed for a generalist")
    ex.add_argument("--out", required=True, type=_out_file(".onnx"), help="output .onnx file")
    ex.add_argument("--opset", type=int, default=17)
    ex.set_defaults(handler=cmd_export)

    replay = commands.add_parser("replay", help="feed a ROS 2 bag through Navigator; cmd_vel out")
    replay.add_argument("--bag", required=True, help="a .mcap file or a rosbag2 folder")
    replay.add_argument("--model", required=True, help="an exported .onnx model")
    replay.add_argument("--embodiment", default=None, help="robot (default: the model's)")
    replay.add_argument("--out", required=True, type=_out_file(".mcap"), help="output .mcap with /cmd_vel")
    replay.set_defaults(handler=cmd_replay)

    play = commands.add_parser("play", help="drive the simulator through the ONNX runtime (Navigator)")
    play.add_argument("--model", required=True, help="an exported .onnx model")
    play.add_argument("--embodiment", default="carter")
    play.add_argument("--scene", default="warehouse_multi_rack")
    play.add_argument(
        "--out",
        type=_out_file(*VIDEO_SUFFIXES),
        default=None,
        help="write a video (.mp4/.gif) of one robot here",
    )
    play.add_argument("--steps", type=_count(1), default=300, help="video length in control steps")
    play.add_argument("--trials", type=_count(0), default=64, help="episodes for SR / WTT (0: video only)")
    play.add_argument("--num-envs", type=_count(1), default=16)
    play.add_argument("--seed", type=int, default=1000)
    play.add_argument("--json", type=_out_file(".json"), default=None, help="write the evaluation JSON here")
    play.add_argument(
        "--goal-tolerance", type=float, default=None, help="Navigator stops within this distance (m)"
    )
    play.set_defaults(handler=cmd_play)
    return parser


def _fail(message: str) -> int:
    print(f"compass: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run the ``compass`` command line; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as err:
        return _fail(str(err))
    except SystemExit as done:  # --help and --version
        return done.code if isinstance(done.code, int) else 0
    try:
        threads.configure(args.threads)
        return int(args.handler(args))
    except (ConfigError, ValueError) as err:
        return _fail(str(err))
    except KeyboardInterrupt:
        return _fail("interrupted (rerun the same command to resume)")


if __name__ == "__main__":
    raise SystemExit(main())
