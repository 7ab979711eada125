"""Fault injection: SIGKILL every writer at random moments, then check what it left and that it resumes.

Writers: ``demos`` (``compass demos record``), ``specialist`` (``compass record``), ``il`` and
``rl`` (their checkpoints), ``distill``, ``onnx`` (``compass export``) and ``lerobot``
(``compass dataset export``). Each is run in chains on one output: it is killed ``--chain``
times, each time at a moment drawn uniformly from (0, its uninterrupted run time), and after
each kill the harness checks that

- the output reads (a dataset with its loader, without salvage; a run folder's latest
  checkpoint loads; an exported file is absent or complete),
- nothing committed was lost or changed (a dataset's episodes before the kill are still
  there, equal), and none is duplicated (episode ids 0, 1, ..., n-1 once each);

then the chain ends with the same command run to completion (the resume), and the result is
checked complete. Prints JSON: kills per writer, unreadable outputs, failed resumes, episodes
lost or duplicated, and the seconds it took. Needs nothing but the repository; setup (a tiny
base, specialist and its dataset) is built in the work folder first.

    python benchmarks/kill_writers.py --kills 210
    python benchmarks/kill_writers.py --kills 14 --writers demos,specialist --chain 2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

WRITERS = ("demos", "specialist", "il", "rl", "distill", "onnx", "lerobot")
DEMOS_EPISODES = 8
SPECIALIST_EPISODES = 6
IL_STEPS = 40
RL_ITERATIONS = 3
DISTILL_STEPS = 50


def compass(*args: str) -> list[str]:
    """The ``compass`` command line of this interpreter (one thread: kills land in steady work)."""
    return [sys.executable, "-m", "compass.cli", "--threads", "1", *args]


def demos_cmd(out: Path, episodes: int) -> list[str]:
    """Teacher demonstrations in the office, 4 envs."""
    scene = ["--num-envs", "4", "--pool-size", "1", "--scene", "office"]
    return compass("demos", "record", "--episodes", str(episodes), *scene, "--out", str(out))


def il_cmd(data: Path, out: Path, steps: int) -> list[str]:
    """A quick-preset base policy."""
    return compass(
        "train", "il", "--data", str(data), "--out", str(out), "--preset", "quick", "--steps", str(steps)
    )


def rl_cmd(base: Path, out: Path, iterations: int) -> list[str]:
    """A quick-preset h1 specialist in the office."""
    return compass(
        "train", "rl", "--embodiment", "h1", "--base", str(base), "--out", str(out), "--preset", "quick",
        "--iterations", str(iterations), "--scene", "office",
    )  # fmt: skip


def record_cmd(policy: Path, out: Path, episodes: int) -> list[str]:
    """Specialist rollouts in the office, 3 envs."""
    return compass(
        "record", "--policy", str(policy), "--out", str(out), "--episodes", str(episodes),
        "--num-envs", "3", "--scene", "office",
    )  # fmt: skip


def run(cmd: list[str], timeout: float = 900) -> float:
    """Run ``cmd`` to completion (raising on failure); its wall seconds."""
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[3:])} failed: {done.stderr.strip().splitlines()[-1:]}")
    return time.perf_counter() - t0


def kill_after(cmd: list[str], seconds: float) -> bool:
    """Start ``cmd`` and SIGKILL it after ``seconds``; whether it finished first."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(timeout=seconds)
        return True
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return False


@dataclass
class Writer:
    """One writer: its command on ``out``, and the checks of what a kill left and of a completed run."""

    name: str
    command: Callable[[Path], list[str]]
    state: Callable[[Path], Any]
    """What a kill left, checked readable (raises if not): a dataset's committed arrays, a step."""
    complete: Callable[[Path, Any], None]
    """Checks a completed run against what was there before it (raises if wrong)."""
    fresh_seconds: float = 0.0


@dataclass
class Tally:
    """Per writer: kills, and what went wrong."""

    kills: int = 0
    finished_before_kill: int = 0
    unreadable: int = 0
    failed_resumes: int = 0
    episodes_lost: int = 0
    episodes_duplicated: int = 0
    errors: list[str] = field(default_factory=list)


class Lost(Exception):
    """Committed episodes missing or changed (``lost``) or duplicated (``duplicated``)."""

    def __init__(self, lost: int, duplicated: int, why: str):
        super().__init__(why)
        self.lost, self.duplicated = lost, duplicated


def _dataset_state(
    load: Callable[[Path], tuple[dict[str, np.ndarray], dict[str, Any]]],
) -> Callable[[Path], Any]:
    def state(out: Path) -> Any:
        if not out.exists():
            return None
        arrays, _ = load(out)
        ids = arrays["episode"]
        if len(ids) == 0:  # a dataset whose first episode was in flight
            return arrays
        bounds = np.flatnonzero(np.r_[True, np.diff(ids) != 0])
        if not np.array_equal(ids[bounds], np.arange(len(bounds))):
            raise Lost(0, len(bounds) - len(np.unique(ids)), f"{out}: episode ids are not 0..n-1 once each")
        return arrays

    return state


def _dataset_complete(state: Callable[[Path], Any], episodes: int) -> Callable[[Path, Any], None]:
    def complete(out: Path, before: Any) -> None:
        after = state(out)
        n = len(np.unique(after["episode"]))
        if n != episodes:
            raise Lost(
                max(0, episodes - n), max(0, n - episodes), f"{out}: {n} episodes, expected {episodes}"
            )
        if before is not None:
            k = len(before["action"])
            if not np.array_equal(after["action"][:k], before["action"]):
                raise Lost(len(np.unique(before["episode"])), 0, f"{out}: committed episodes changed")

    return complete


def _checkpoint_state(load: Callable[[Path], Any]) -> Callable[[Path], Any]:
    from compass.policies.runs import latest_checkpoint, read_meta

    def state(out: Path) -> Any:
        ckpt = latest_checkpoint(out) if out.exists() else None
        if ckpt is None:
            return 0
        load(out)
        return int(read_meta(ckpt)["step"])

    return state


def _checkpoint_complete(state: Callable[[Path], Any], steps: int) -> Callable[[Path, Any], None]:
    def complete(out: Path, before: Any) -> None:
        if (step := state(out)) < steps:
            raise RuntimeError(f"{out}: trained to {step}, expected {steps}")

    return complete


def _file_state(check: Callable[[Path], Any]) -> Callable[[Path], Any]:
    def state(out: Path) -> Any:
        if out.exists():
            check(out)
            return True
        return None

    return state


def writers(setup: Path) -> dict[str, Writer]:
    """The writers, on the tiny runs in ``setup``."""
    import onnx
    import pyarrow.parquet as pq

    from compass.data.demos import load_demos
    from compass.data.specialists import load_specialist_data
    from compass.policies.loading import load_base_policy, load_generalist, load_specialist

    demos_state = _dataset_state(lambda p: load_demos(p, ("action", "episode")))
    spec_state = _dataset_state(lambda p: load_specialist_data(p, ("action", "episode")))

    def lerobot_check(out: Path) -> None:
        info = json.loads((out / "meta" / "info.json").read_text())
        frames = sum(pq.read_metadata(f).num_rows for f in out.glob("data/chunk-*/file-*.parquet"))
        if frames != info["total_frames"]:
            raise RuntimeError(f"{out}: {frames} rows, info.json says {info['total_frames']}")

    def onnx_check(out: Path) -> None:
        onnx.checker.check_model(onnx.load(str(out)))

    il_state = _checkpoint_state(load_base_policy)
    rl_state = _checkpoint_state(load_specialist)
    gen_state = _checkpoint_state(load_generalist)
    onnx_state = _file_state(onnx_check)
    lerobot_state = _file_state(lerobot_check)
    return {
        "demos": Writer(
            "demos",
            lambda o: demos_cmd(o, DEMOS_EPISODES),
            demos_state,
            _dataset_complete(demos_state, DEMOS_EPISODES),
        ),
        "specialist": Writer(
            "specialist",
            lambda o: record_cmd(setup / "rl", o, SPECIALIST_EPISODES),
            spec_state,
            _dataset_complete(spec_state, SPECIALIST_EPISODES),
        ),
        "il": Writer(
            "il",
            lambda o: il_cmd(setup / "demos.h5", o, IL_STEPS),
            il_state,
            _checkpoint_complete(il_state, IL_STEPS),
        ),
        "rl": Writer(
            "rl",
            lambda o: rl_cmd(setup / "il", o, RL_ITERATIONS),
            rl_state,
            _checkpoint_complete(rl_state, RL_ITERATIONS),
        ),
        "distill": Writer(
            "distill",
            lambda o: compass(
                "distill", "--data", str(setup / "data"), "--out", str(o), "--steps", str(DISTILL_STEPS)
            ),
            gen_state,
            _checkpoint_complete(gen_state, DISTILL_STEPS),
        ),
        "onnx": Writer(
            "onnx",
            lambda o: compass("export", "--policy", str(setup / "rl"), "--out", str(o)),
            onnx_state,
            lambda o, _: onnx_check(o),
        ),
        "lerobot": Writer(
            "lerobot",
            lambda o: compass("dataset", "export", str(setup / "demos.h5"), "--out", str(o), "--force"),
            lerobot_state,
            lambda o, _: lerobot_check(o),
        ),
    }


SETUP_NEEDS = {
    "demos": 0,
    "lerobot": 1,
    "il": 1,
    "rl": 2,
    "onnx": 3,
    "specialist": 3,
    "distill": 4,
}
"""How many of ``build_setup``'s steps each writer needs (demos, base, specialist, its dataset)."""


def build_setup(setup: Path, steps: int) -> None:
    """The first ``steps`` of: demonstrations, a tiny base, its h1 specialist, the specialist's dataset.

    Each step resumes, so steps already done cost only their start-up.
    """
    setup.mkdir(parents=True, exist_ok=True)
    commands = [
        demos_cmd(setup / "demos.h5", 6),
        il_cmd(setup / "demos.h5", setup / "il", 20),
        rl_cmd(setup / "il", setup / "rl", 1),
        record_cmd(setup / "rl", setup / "data" / "h1.h5", 3),
    ]
    for cmd in commands[:steps]:
        run(cmd)


def output(folder: Path, name: str, k: int) -> Path:
    """The ``k``-th output of writer ``name`` under ``folder`` (a file where the writer writes one)."""
    suffix = {"demos": ".h5", "specialist": ".h5", "onnx": ".onnx"}.get(name, "")
    path = folder / name / f"{k:03d}{suffix}"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def chain(writer: Writer, out: Path, kills: int, rng: np.random.Generator, tally: Tally) -> None:
    """Kill ``writer`` on ``out`` up to ``kills`` times, checking after each; then resume it to the end.

    A run that finishes before its kill moment is no kill: the chain goes on to its end check.
    """
    before: Any = None
    for _ in range(kills):
        if kill_after(writer.command(out), float(rng.uniform(0.0, writer.fresh_seconds))):
            tally.finished_before_kill += 1
            break
        tally.kills += 1
        try:
            state = writer.state(out)
            if isinstance(before, dict) and isinstance(state, dict):
                k = len(before["action"])
                if not np.array_equal(state["action"][:k], before["action"]):
                    n = len(np.unique(before["episode"]))
                    raise Lost(n, 0, f"{out}: committed episodes changed by a kill")
            before = state if state is not None else before
        except Lost as err:
            tally.episodes_lost += err.lost
            tally.episodes_duplicated += err.duplicated
            tally.errors.append(str(err))
        except Exception as err:  # noqa: BLE001 - any failure to read is what is counted
            tally.unreadable += 1
            tally.errors.append(f"{writer.name}: unreadable after a kill: {type(err).__name__}: {err}"[:300])
    try:
        run(writer.command(out))
        writer.complete(out, before if isinstance(before, dict) else None)
    except Lost as err:
        tally.episodes_lost += err.lost
        tally.episodes_duplicated += err.duplicated
        tally.errors.append(str(err))
    except Exception as err:  # noqa: BLE001
        tally.failed_resumes += 1
        tally.errors.append(f"{writer.name}: resume failed: {type(err).__name__}: {err}"[:300])


def kill_writer(writer: Writer, work: Path, kills: int, chain_length: int, seed: int) -> Tally:
    """``kills`` kills of one writer, in chains of ``chain_length``, after timing one uninterrupted run."""
    rng = np.random.default_rng(seed)
    tally = Tally()
    writer.fresh_seconds = run(writer.command(output(work / "fresh", writer.name, 0)))
    k = 0
    while tally.kills < kills:
        chain(
            writer,
            output(work / "chains", writer.name, k),
            min(chain_length, kills - tally.kills),
            rng,
            tally,
        )
        k += 1
    return tally


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=210, help="kills in all, shared evenly by the writers")
    parser.add_argument("--writers", default=",".join(WRITERS), help=f"comma list of {', '.join(WRITERS)}")
    parser.add_argument("--chain", type=int, default=3, help="kills on one output before its resume")
    parser.add_argument("--jobs", type=int, default=2, help="writers killed side by side")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workdir", default=None, help="work folder (default: a temporary one)")
    args = parser.parse_args()
    names = [w for w in args.writers.split(",") if w]
    if unknown := sorted(set(names) - set(WRITERS)):
        parser.error(f"unknown writer '{unknown[0]}' (known: {', '.join(WRITERS)})")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.workdir or tmp)
        build_setup(work / "setup", max(SETUP_NEEDS[n] for n in names))
        for old in (work / "fresh", work / "chains"):
            shutil.rmtree(old, ignore_errors=True)
        table = writers(work / "setup")
        per_writer = max(1, args.kills // len(names))
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = {
                n: pool.submit(kill_writer, table[n], work, per_writer, args.chain, args.seed * 100 + i)
                for i, n in enumerate(names)
            }
            tallies = {n: f.result() for n, f in futures.items()}
    report = {
        "kills": sum(t.kills for t in tallies.values()),
        "unreadable_outputs": sum(t.unreadable for t in tallies.values()),
        "failed_resumes": sum(t.failed_resumes for t in tallies.values()),
        "episodes_lost": sum(t.episodes_lost for t in tallies.values()),
        "episodes_duplicated": sum(t.episodes_duplicated for t in tallies.values()),
        "seconds": round(time.perf_counter() - t0, 1),
        "writers": {
            n: {
                "kills": t.kills,
                "finished_before_kill": t.finished_before_kill,
                "fresh_run_s": round(table[n].fresh_seconds, 2),
                "unreadable": t.unreadable,
                "failed_resumes": t.failed_resumes,
                "episodes_lost": t.episodes_lost,
                "episodes_duplicated": t.episodes_duplicated,
                "errors": t.errors[:5],
            }
            for n, t in tallies.items()
        },
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
