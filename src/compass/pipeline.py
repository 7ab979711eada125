"""``compass pipeline``: the COMPASS workflow end to end with stage checkpoints.

Stages run in order; each writes its outputs under ``runs/<preset>/`` and is skipped on a
rerun when its outputs are complete. A killed stage resumes (recording continues the
dataset, training continues from its last checkpoint). ``force`` redoes one stage and
everything after it.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from compass.config import ConfigError, save_yaml
from compass.data.demos import load_demos, record_demos
from compass.eval.evaluate import evaluate, format_table
from compass.eval.policies import BasePolicy
from compass.presets import PipelineCfg
from compass.train.checkpoint import latest_checkpoint, read_meta
from compass.train.il import load_base_policy, train_il

NOT_YET = ("residual RL", "record specialists", "distill", "benchmark")
"""Stages of the paper's workflow that this version does not run yet."""


@dataclass(frozen=True)
class Stage:
    """A named pipeline stage: ``done(root)`` says whether it can be skipped."""

    name: str
    run: Callable[[PipelineCfg, Path], None]
    done: Callable[[PipelineCfg, Path], bool]
    outputs: Callable[[Path], list[Path]]


def _demos_path(root: Path) -> Path:
    return root / "demos.h5"


def _run_demos(cfg: PipelineCfg, root: Path) -> None:
    bar = tqdm(total=cfg.record.episodes, desc="demos", unit="ep")

    def progress(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    record_demos(cfg.record, _demos_path(root), progress=progress)
    bar.close()


def _demos_done(cfg: PipelineCfg, root: Path) -> bool:
    path = _demos_path(root)
    if not path.is_file():
        return False
    _, attrs = load_demos(path, ("episode",))
    return int(attrs["episodes"]) >= cfg.record.episodes


def _run_il(cfg: PipelineCfg, root: Path) -> None:
    train_il(_demos_path(root), root / "il", cfg.il)


def _il_done(cfg: PipelineCfg, root: Path) -> bool:
    ckpt = latest_checkpoint(root / "il")
    return ckpt is not None and int(read_meta(ckpt)["step"]) >= cfg.il.steps


def _eval_path(root: Path, embodiment: str) -> Path:
    return root / "results" / f"base_{embodiment}.json"


def _run_eval(cfg: PipelineCfg, root: Path) -> None:
    model = load_base_policy(root / "il")
    e = cfg.eval
    for emb in e.embodiments:
        out = _eval_path(root, emb)
        if out.is_file():
            continue
        report = evaluate(
            lambda env: BasePolicy(model, env.num_envs),
            "base",
            emb,
            list(e.scenes),
            e.trials,
            out=out,
            num_envs=e.num_envs,
            seed=e.seed,
        )
        print(format_table(report))


def _eval_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_eval_path(root, emb).is_file() for emb in cfg.eval.embodiments)


STAGES = (
    Stage("demos", _run_demos, _demos_done, lambda r: [_demos_path(r)]),
    Stage("il", _run_il, _il_done, lambda r: [r / "il"]),
    Stage("eval_base", _run_eval, _eval_done, lambda r: [r / "results"]),
)


def stage_names() -> list[str]:
    """Names accepted by ``--force``."""
    return [s.name for s in STAGES]


def run_pipeline(cfg: PipelineCfg, root: str | Path, force: str | None = None) -> Path:
    """Run every stage not yet complete; returns the summary file."""
    root = Path(root)
    names = stage_names()
    if force is not None and force not in names:
        raise ConfigError(f"--force: unknown stage '{force}' (stages: {', '.join(names)})")
    root.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, root / "pipeline.yaml")
    redo = False
    timings = {}
    for i, stage in enumerate(STAGES):
        redo = redo or stage.name == force
        if redo:
            for path in stage.outputs(root):
                if path.is_dir():
                    shutil.rmtree(path)
                elif path.exists():
                    path.unlink()
        if stage.done(cfg, root):
            print(f"[{i + 1}/{len(STAGES)}] {stage.name}: done, skipping")
            continue
        print(f"[{i + 1}/{len(STAGES)}] {stage.name}: running")
        t0 = time.perf_counter()
        stage.run(cfg, root)
        timings[stage.name] = time.perf_counter() - t0
        print(f"[{i + 1}/{len(STAGES)}] {stage.name}: finished in {timings[stage.name]:.0f} s")
    summary = write_summary(cfg, root)
    print(summary.read_text())
    print(f"Not yet available in this version: {', '.join(NOT_YET)}.")
    return summary


def write_summary(cfg: PipelineCfg, root: Path) -> Path:
    """Markdown table of the base policy's SR / WTT per embodiment and scene."""
    scenes = list(cfg.eval.scenes)
    lines = [
        f"## Base policy (stage 1), preset {cfg.name}: SR % / WTT (scaled to 640 trials)",
        "",
        "| embodiment | " + " | ".join(scenes) + " |",
        "|---|" + "---|" * len(scenes),
    ]
    for emb in cfg.eval.embodiments:
        path = _eval_path(root, emb)
        if not path.is_file():
            continue
        cells = {r["scene"]: r for r in json.loads(path.read_text())["results"]}
        row = []
        for s in scenes:
            r = cells.get(s)
            if r is None:
                row.append("–")
            else:
                wtt = "–" if r["wtt"] is None else f"{r['wtt']:.0f}"
                row.append(f"{100 * r['sr']:.1f} / {wtt}")
        lines.append(f"| {emb} | " + " | ".join(row) + " |")
    out = root / "summary.md"
    out.write_text("\n".join(lines) + "\n")
    return out
