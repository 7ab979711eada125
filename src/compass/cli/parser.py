"""The ``compass`` argument parser: sub-commands, flags and the argparse types that check them.

Building it imports no torch, numba or matplotlib, so ``compass --help`` and a usage error
answer at once; each command's handler (``commands``) imports what it needs.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from compass import __version__, threads
from compass.cli import commands as handlers
from compass.files import VIDEO_SUFFIXES
from compass.models.config import CONDITIONS
from compass.presets import DEFAULT_PRESET, PRESETS
from compass.sim.bodies import KINDS
from compass.sim.scenes import EVAL_FAMILIES
from compass.sim.simcfg import ROUTE_KINDS


class UsageError(Exception):
    """A command-line usage error (bad or missing argument)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors raise instead of exiting the interpreter."""

    def error(self, message: str) -> NoReturn:
        """Raise ``UsageError`` naming the problem and where to find help."""
        raise UsageError(f"{message} (see '{self.prog} --help')")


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


def _comma_list(text: str) -> tuple[str, ...]:
    """An argparse type: a comma list of names (blanks dropped)."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _choices(known: tuple[str, ...]) -> Callable[[str], tuple[str, ...]]:
    """An argparse type: a comma list of names from ``known``."""

    def parse(text: str) -> tuple[str, ...]:
        names = _comma_list(text)
        bad = [n for n in names if n not in known]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected a comma list of {', '.join(known)}, got '{text}'")
        return names

    return parse


def _out_dir(text: str) -> Path:
    """An argparse type: a folder that exists or can be created, and written."""
    path = Path(text)
    _check_writable(path, folder=True)
    return path


def _add_env_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="office", help="scene family or scene file path")
    parser.add_argument("--embodiment", default="h1", help="built-in robot name or robot YAML")
    parser.add_argument("--seed", type=int, default=0, help="seed of scenes and tasks")
    parser.add_argument("--height", type=_count(8), default=64, help="camera image height, pixels")
    parser.add_argument("--width", type=_count(8), default=96, help="camera image width, pixels")


def _add_set(parser: argparse.ArgumentParser, cfg: str, example: str) -> None:
    """``--set KEY=VALUE`` (repeatable): override a field of the command's ``cfg``."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override any {cfg} field, e.g. {example}",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``compass`` argument parser with its sub-commands."""
    parser = Parser(prog="compass", description="COMPASS cross-embodiment navigation, CPU first")
    parser.add_argument("--version", action="version", version=f"compass {__version__}")
    parser.add_argument(
        "--threads",
        type=_count(1),
        default=None,
        help=f"threads for PyTorch, numba and the ray engine (default: ${threads.ENV_VAR}, else the CPUs this process may use)",
    )
    parser.add_argument(
        "--allow-outside-ranges",
        action="store_true",
        help="load a robot YAML beyond its kind's documented ranges (compass.sim.bodies.BODY_RANGES) with a warning instead of refusing it",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = commands.add_parser("sim", help="look at the simulator")
    sim_commands = sim.add_subparsers(dest="sim_command", required=True, metavar="SIM_COMMAND")
    view = sim_commands.add_parser("view", help="camera images and top-down map as PNG")
    _add_env_args(view)
    view.add_argument("--out", required=True, type=_out_file(".png"), help="output .png path")
    view.set_defaults(handler=handlers.cmd_sim_view)
    video = sim_commands.add_parser("video", help="a rollout of a simple policy as .mp4/.gif")
    _add_env_args(video)
    video.add_argument("--policy", choices=("scripted", "random"), default="scripted")
    video.add_argument("--steps", type=_count(1), default=200, help="control steps (= frames)")
    video.add_argument("--fps", type=_count(1), default=10, help="frames per second")
    video.add_argument(
        "--out", required=True, type=_out_file(*VIDEO_SUFFIXES), help="output .mp4 or .gif path"
    )
    video.set_defaults(handler=handlers.cmd_sim_video)
    bag = sim_commands.add_parser("bag", help="a ROS 2 bag (.mcap) of what the robot publishes")
    bag.add_argument("--scene", default="office", help="scene family or scene file path")
    bag.add_argument("--embodiment", default="h1", help="built-in robot name or robot YAML")
    bag.add_argument("--seed", type=int, default=0, help="seed of scenes and tasks")
    bag.add_argument("--model", default=None, help="an exported .onnx model drives (default: the teacher)")
    bag.add_argument("--steps", type=_count(1), default=300, help="control steps (0.1 s each)")
    bag.add_argument("--out", required=True, type=_out_file(".mcap"), help="output .mcap file")
    bag.set_defaults(handler=handlers.cmd_sim_bag)
    bodies = sim_commands.add_parser("bodies", help="random robot bodies as robot YAML files")
    bodies.add_argument("--n", type=_count(1), default=8, help="how many bodies (kinds in turn)")
    bodies.add_argument("--seed", type=int, default=0, help="seed of the draw")
    bodies.add_argument(
        "--kinds",
        type=_choices(KINDS),
        default=KINDS,
        help=f"comma list of kinds (default: {','.join(KINDS)})",
    )
    bodies.add_argument(
        "--exclude",
        type=_comma_list,
        default=(),
        help="comma list of robots (names or YAML) no body may come near",
    )
    bodies.add_argument(
        "--min-distance", type=float, default=0.3, help="smallest feature distance to an --exclude robot"
    )
    bodies.add_argument("--out", required=True, type=_out_dir, help="folder for the <name>.yaml files")
    bodies.set_defaults(handler=handlers.cmd_sim_bodies)

    pipeline = commands.add_parser("pipeline", help="run the COMPASS workflow with stage checkpoints")
    pipeline.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    pipeline.add_argument(
        "--root", type=_out_dir, default=None, help="parent of the run folder ROOT/<preset> (default runs)"
    )
    pipeline.add_argument("--force", default=None, help="redo this stage (later stages keep their outputs)")
    pipeline.add_argument(
        "--ablations",
        action="store_true",
        help="also run the paper's Table 2-3 ablations (standard: 28 min on 2 cores)",
    )
    pipeline.add_argument(
        "--zero-shot",
        action="store_true",
        help="also train random bodies and evaluate leave-one-out generalists on robots they never saw",
    )
    pipeline.add_argument(
        "--body-policy",
        choices=("specialists", "shared"),
        default=None,
        help="with --zero-shot: drive the random bodies with one specialist each (the preset's) "
        "or one residual policy shared by them all",
    )
    _add_worker_flags(pipeline)

    bench = commands.add_parser(
        "benchmark", help="evaluate base, specialists and generalists; Table 1 report"
    )
    bench.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    bench.add_argument("--runs", default=None, help="a pipeline run folder (default runs/<preset>)")
    bench.add_argument("--out", type=_out_dir, default="results", help="report folder")
    bench.add_argument("--trials", type=_count(1), default=None, help="override the preset's trials per cell")
    _add_worker_flags(bench)
    bench.set_defaults(handler=handlers.cmd_benchmark)
    pipeline.set_defaults(handler=handlers.cmd_pipeline)

    report = commands.add_parser(
        "report", help="write a finished run's results table into docs/results.md and the README"
    )
    report.add_argument("run", help="a pipeline run folder, e.g. runs/standard")
    report.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    report.add_argument("--out", default="docs/results.md", help="the results page (between its markers)")
    report.add_argument(
        "--readme",
        default=None,
        help="also this file's block between the markers (the default task's table only)",
    )
    report.set_defaults(handler=handlers.cmd_report)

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
    record.set_defaults(handler=handlers.cmd_demos_record)

    dataset = commands.add_parser("dataset", help="recorded episodes in other formats")
    dataset_commands = dataset.add_subparsers(
        dest="dataset_command", required=True, metavar="DATASET_COMMAND"
    )
    dex = dataset_commands.add_parser("export", help="recorded episodes as a LeRobot v3.0 dataset")
    dex.add_argument(
        "source",
        metavar="IN",
        help="demonstrations (.h5 or a folder of shards) or a specialist rollout (.h5)",
    )
    dex.add_argument("--format", choices=("lerobot",), default="lerobot", help="the output format")
    dex.add_argument("--out", required=True, type=_out_dir, help="the dataset folder (must not exist)")
    dex.add_argument(
        "--force", action="store_true", help="replace an existing --out once the new one is complete"
    )
    dex.set_defaults(handler=handlers.cmd_dataset_export)
    dim = dataset_commands.add_parser("import", help="an exported specialist rollout back to HDF5")
    dim.add_argument("source", metavar="DIR", help="a LeRobot dataset written by 'compass dataset export'")
    dim.add_argument("--format", choices=("lerobot",), default="lerobot", help="the input format")
    dim.add_argument(
        "--out", required=True, type=_out_file(".h5", ".hdf5"), help="the specialist dataset (.h5) to write"
    )
    dim.add_argument("--force", action="store_true", help="replace an existing --out")
    dim.set_defaults(handler=handlers.cmd_dataset_import)

    train = commands.add_parser("train", help="train a stage")
    train_commands = train.add_subparsers(dest="train_command", required=True, metavar="TRAIN_COMMAND")
    il = train_commands.add_parser("il", help="stage 1: world model + base policy from demonstrations")
    il.add_argument(
        "--data",
        required=True,
        help="demonstrations: an .h5 file, or a folder of shards (runs/<preset>/demos)",
    )
    il.add_argument("--out", required=True, type=_out_dir, help="run folder (resumed if it has checkpoints)")
    il.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    il.add_argument("--steps", type=_count(1), default=None, help="override the preset's step count")
    il.set_defaults(handler=handlers.cmd_train_il)

    rl = train_commands.add_parser("rl", help="stage 2: residual PPO specialist on the frozen base")
    rl.add_argument(
        "--embodiment",
        required=True,
        help="robot to specialise for; a comma list of robots (names or YAML): one residual policy shared "
        "by them all, fed each one's physical embedding",
    )
    rl.add_argument("--base", required=True, help="base-policy run folder (stage 1)")
    rl.add_argument("--out", required=True, type=_out_dir, help="run folder (resumed if it has checkpoints)")
    rl.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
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
        default="replanned",
        help="route in training: replanned on the building's map plus what the robot senses (default), "
        "planned once on that map, on the true map, or the paper's straight line",
    )
    _add_set(rl, "ResidualPPOCfg", "--set learning_rate=3e-4 --set schedule=fixed")
    rl.set_defaults(handler=handlers.cmd_train_rl)

    est = train_commands.add_parser(
        "estimator",
        help="a body estimator: a robot's lag, limits and noise from 3 s of commanded and executed velocity",
    )
    est.add_argument("--out", required=True, type=_out_dir, help="folder for estimator.pt and estimator.onnx")
    _add_set(est, "EstimatorCfg", "--set bodies=768 --set steps=6000")
    est.set_defaults(handler=handlers.cmd_train_estimator)

    rec = commands.add_parser("record", help="stage 3: roll out a specialist for distillation")
    rec.add_argument("--policy", required=True, help="specialist run folder")
    rec.add_argument(
        "--embodiment",
        default=None,
        help="the robot to record (needed for a policy shared by several bodies)",
    )
    rec.add_argument(
        "--out", required=True, type=_out_file(".h5", ".hdf5"), help="output .h5 (an existing one is resumed)"
    )
    rec.add_argument("--episodes", type=_count(1), default=256)
    rec.add_argument("--scene", default="training_mix")
    rec.add_argument("--num-envs", type=_count(1), default=32)
    rec.add_argument("--seed", type=int, default=500)
    rec.set_defaults(handler=handlers.cmd_record)

    dis = commands.add_parser("distill", help="stage 3: distil specialists into one generalist")
    dis.add_argument("--data", required=True, help="folder of specialist .h5 datasets")
    dis.add_argument("--out", required=True, type=_out_dir, help="generalist run folder")
    dis.add_argument("--embedding", choices=("physical", "onehot"), default="physical")
    dis.add_argument("--loss", choices=("kl", "mse"), default="kl")
    dis.add_argument(
        "--episodes", choices=("all", "good"), default="all", help="all episodes or successful ones"
    )
    dis.add_argument("--steps", type=_count(1), default=4000)
    dis.add_argument(
        "--exclude",
        type=_comma_list,
        default=(),
        help="comma list of robots whose datasets are left out (leave-one-out)",
    )
    dis.add_argument(
        "--embedding-noise",
        type=_share,
        default=0.0,
        help="std of noise on each physical-embedding feature in training, in [0, 1] (default 0: none)",
    )
    dis.add_argument(
        "--seed", type=_count(0), default=0, help="seed of the batches, noise and initial weights"
    )
    dis.add_argument(
        "--condition",
        choices=CONDITIONS,
        default="input",
        help="where e enters the network: beside p_hat at the first layer (input, the paper's) or at every layer",
    )
    dis.set_defaults(handler=handlers.cmd_distill)

    ev = commands.add_parser("eval", help="closed-loop SR / WTT of a policy")
    ev.add_argument(
        "--policy", required=True, help="a run folder, 'teacher' or 'follower' (the blind route follower)"
    )
    ev.add_argument("--embodiment", default="carter")
    ev.add_argument("--scenes", default=",".join(EVAL_FAMILIES))
    ev.add_argument("--trials", type=_count(1), default=128)
    ev.add_argument("--num-envs", type=_count(1), default=16)
    ev.add_argument("--seed", type=int, default=1000)
    ev.add_argument(
        "--route",
        choices=ROUTE_KINDS,
        default=None,
        help="route the policy sees (default: the one it was trained on): replanned on the building's map plus "
        "what the robot senses, planned once on that map, on the true map (oracle), or the paper's straight line",
    )
    ev.add_argument(
        "--map-mismatch",
        type=_share,
        default=None,
        help="share of movable objects the building's map misses, in [0, 1] (0: true map; default: per family)",
    )
    ev.add_argument(
        "--collision-check",
        choices=("on", "off"),
        default="on",
        help="drive the robot behind the simulator's collision check, as the benchmark's default task does "
        "(Nav2's collision detection on what the route is planned on; default: on)",
    )
    ev.add_argument(
        "--recovery",
        choices=("on", "off"),
        default="off",
        help="behind the check, also Nav2's progress checker and recovery: a robot that has not moved "
        "0.5 m in 5 s backs up for 1 s (default: off, not the benchmark's task)",
    )
    ev.add_argument(
        "--estimator",
        default=None,
        help="a body estimator folder (`compass train estimator`): a physical-e generalist reads its "
        "estimate of the fields the robot file leaves out",
    )
    ev.add_argument(
        "--estimate",
        default=None,
        help="with --estimator: comma list of fields to estimate, or all (default: those the robot file leaves out)",
    )
    ev.add_argument("--out", type=_out_file(".json"), default=None, help="write the JSON result file here")
    ev.set_defaults(handler=handlers.cmd_eval)

    ex = commands.add_parser("export", help="export a base / specialist / generalist to ONNX")
    ex.add_argument("--policy", required=True, help="a base, specialist or generalist run folder")
    ex.add_argument("--embodiment", default=None, help="robot (name or YAML); needed for a generalist")
    ex.add_argument("--out", required=True, type=_out_file(".onnx"), help="output .onnx file")
    ex.add_argument("--opset", type=int, default=17)
    ex.set_defaults(handler=handlers.cmd_export)

    replay = commands.add_parser("replay", help="feed a ROS 2 bag through Navigator; cmd_vel out")
    replay.add_argument("--bag", required=True, help="a .mcap file or a rosbag2 folder")
    replay.add_argument("--model", required=True, help="an exported .onnx model")
    replay.add_argument("--embodiment", default=None, help="robot (default: the model's)")
    replay.add_argument("--out", required=True, type=_out_file(".mcap"), help="output .mcap with /cmd_vel")
    replay.set_defaults(handler=handlers.cmd_replay)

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
    play.set_defaults(handler=handlers.cmd_play)
    return parser
