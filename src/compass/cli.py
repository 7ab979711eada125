"""The ``compass`` command line: simulator pictures and videos, and the pipeline entry point.

Strings become objects here and nowhere else. Configuration and value errors end as one
line ``compass: error: <message>`` on stderr with exit status 2, and no output file.
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import torch

from compass import __version__
from compass.config import ConfigError
from compass.sim.camera import CameraCfg
from compass.sim.env import NavVecEnv, SimCfg
from compass.sim.viz import (
    VIDEO_SUFFIXES,
    Policy,
    random_policy,
    record_video,
    render_view,
    save_png,
    scripted_policy,
)

PIPELINE_STAGES = ("demos", "IL", "residual RL", "distill", "benchmark")
"""The learning stages of COMPASS, in order."""


class _UsageError(Exception):
    """A command-line usage error (bad or missing argument)."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors raise instead of exiting the interpreter."""

    def error(self, message: str) -> NoReturn:
        """Raise ``_UsageError`` naming the problem and where to find help."""
        raise _UsageError(f"{message} (see '{self.prog} --help')")


def _check_suffix(path: Path, allowed: Sequence[str], what: str) -> None:
    """Fail before any work if ``path`` does not end in one of ``allowed``."""
    if path.suffix.lower() not in allowed:
        raise ValueError(f"--out: {what} must end in {' or '.join(allowed)}, got '{path.name}'")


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
    _check_suffix(out, (".png",), "the view")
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
    _check_suffix(out, VIDEO_SUFFIXES, "the video")
    if args.steps < 1 or args.fps < 1:
        raise ValueError("--steps and --fps must be >= 1")
    env = _make_env(args)
    policy: Policy = scripted_policy
    if args.policy == "random":
        policy = functools.partial(
            random_policy, generator=torch.Generator().manual_seed(args.seed)
        )
    try:
        record_video(env, policy, args.steps, out, fps=args.fps)
    finally:
        env.close()
    print(f"wrote {out} ({args.steps} frames at {args.fps} fps)")
    return 0


def cmd_pipeline(args: argparse.Namespace) -> int:
    """``compass pipeline``: say what exists; the learning stages are not implemented yet."""
    print(
        f"compass pipeline (preset: {args.preset})\n"
        "The simulator is available: batched navigation envs (compass.sim.env.NavVecEnv)\n"
        "with RGB, depth and semantic cameras, five embodiments and six scene families.\n"
        f"The learning stages ({' -> '.join(PIPELINE_STAGES)}) are not yet available.\n"
        "To look at the simulator now, try:\n"
        "  compass sim view --scene office --embodiment h1 --out view.png\n"
        "  compass sim video --scene warehouse_multi_rack --embodiment carter "
        "--policy scripted --out run.mp4"
    )
    return 0


def _add_env_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="office", help="scene family or scene file path")
    parser.add_argument("--embodiment", default="h1", help="built-in robot name or robot YAML")
    parser.add_argument("--seed", type=int, default=0, help="seed of scenes and tasks")
    parser.add_argument("--height", type=int, default=64, help="camera image height, pixels")
    parser.add_argument("--width", type=int, default=96, help="camera image width, pixels")


def build_parser() -> argparse.ArgumentParser:
    """The ``compass`` argument parser with its sub-commands."""
    parser = _Parser(prog="compass", description="COMPASS cross-embodiment navigation, CPU first")
    parser.add_argument("--version", action="version", version=f"compass {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = commands.add_parser("sim", help="look at the simulator")
    sim_commands = sim.add_subparsers(dest="sim_command", required=True, metavar="SIM_COMMAND")
    view = sim_commands.add_parser("view", help="camera images and top-down map as PNG")
    _add_env_args(view)
    view.add_argument("--out", required=True, help="output .png path")
    view.set_defaults(handler=cmd_sim_view)
    video = sim_commands.add_parser("video", help="a rollout of a simple policy as .mp4/.gif")
    _add_env_args(video)
    video.add_argument("--policy", choices=("scripted", "random"), default="scripted")
    video.add_argument("--steps", type=int, default=200, help="control steps (= frames)")
    video.add_argument("--fps", type=int, default=10, help="frames per second")
    video.add_argument("--out", required=True, help="output .mp4 or .gif path")
    video.set_defaults(handler=cmd_sim_video)

    pipeline = commands.add_parser("pipeline", help="run the COMPASS learning stages")
    pipeline.add_argument("--preset", choices=("quick", "standard", "paper"), default="quick")
    pipeline.set_defaults(handler=cmd_pipeline)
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
        return int(args.handler(args))
    except (ConfigError, ValueError) as err:
        return _fail(str(err))


if __name__ == "__main__":
    raise SystemExit(main())
