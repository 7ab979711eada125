"""``compass pipeline``: the COMPASS workflow end to end with stage checkpoints.

Stages run in order; each writes its outputs under ``runs/<preset>/`` and is skipped on a
rerun when its outputs are complete. A killed stage resumes (recording continues the
dataset, training continues from its last checkpoint). ``force`` redoes one stage (later
stages keep their outputs; force them too if they should follow).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from tqdm import tqdm

from compass.config import ConfigError, save_yaml
from compass.data.demos import load_demos, record_demos
from compass.data.specialists import load_specialist_data, record_specialist
from compass.eval.benchmark import write_benchmark
from compass.eval.evaluate import evaluate, format_table
from compass.eval.policies import policy_factory
from compass.presets import PipelineCfg
from compass.train.checkpoint import latest_checkpoint, read_meta
from compass.train.distill import train_distill
from compass.train.il import train_il
from compass.train.residual_rl import train_residual

NOT_YET = ("benchmark videos", "the hospital column", "the paper's ablation runs")
"""Parts of the paper's workflow that this version does not run yet."""

EMBEDDINGS = ("physical", "onehot")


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


def _eval_path(root: Path, model: str, embodiment: str) -> Path:
    return root / "results" / f"{model}_{embodiment}.json"


def _evaluate_all(cfg: PipelineCfg, root: Path, model: str, embodiments: tuple[str, ...]) -> None:
    e = cfg.eval
    for emb in embodiments:
        out = _eval_path(root, model, emb)
        if out.is_file():
            continue
        spec = root / "il" if model == "base" else root / "rl" / emb
        name, factory = policy_factory(str(spec))
        report = evaluate(
            factory, name, emb, list(e.scenes), e.trials, out=out, num_envs=e.num_envs, seed=e.seed
        )
        print(format_table(report))


def _run_eval_base(cfg: PipelineCfg, root: Path) -> None:
    _evaluate_all(cfg, root, "base", cfg.eval.embodiments)


def _eval_base_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_eval_path(root, "base", emb).is_file() for emb in cfg.eval.embodiments)


def _run_rl(cfg: PipelineCfg, root: Path) -> None:
    for emb in cfg.rl_embodiments:
        train_residual(root / "il", root / "rl" / emb, replace(cfg.rl, embodiment=emb))


def _rl_done(cfg: PipelineCfg, root: Path) -> bool:
    for emb in cfg.rl_embodiments:
        ckpt = latest_checkpoint(root / "rl" / emb)
        if ckpt is None or int(read_meta(ckpt)["step"]) < cfg.rl.iterations:
            return False
    return True


def _run_eval_specialists(cfg: PipelineCfg, root: Path) -> None:
    _evaluate_all(cfg, root, "specialist", cfg.rl_embodiments)


def _eval_specialists_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_eval_path(root, "specialist", emb).is_file() for emb in cfg.rl_embodiments)


def _run_record(cfg: PipelineCfg, root: Path) -> None:
    for emb in cfg.rl_embodiments:
        record_specialist(root / "rl" / emb, root / "data" / f"{emb}.h5", cfg.record_specialists)


def _record_done(cfg: PipelineCfg, root: Path) -> bool:
    for emb in cfg.rl_embodiments:
        path = root / "data" / f"{emb}.h5"
        if (
            not path.is_file()
            or int(load_specialist_data(path)[1]["episodes"]) < cfg.record_specialists.episodes
        ):
            return False
    return True


def _run_distill(cfg: PipelineCfg, root: Path) -> None:
    for kind in EMBEDDINGS:
        if latest_checkpoint(root / f"generalist_{kind}") is None:
            train_distill(root / "data", root / f"generalist_{kind}", replace(cfg.distill, embedding=kind))


def _distill_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(latest_checkpoint(root / f"generalist_{kind}") is not None for kind in EMBEDDINGS)


def _generalist_cells(cfg: PipelineCfg) -> list[tuple[str, str]]:
    """(embedding, robot): physical on every robot, one-hot on every robot too (digit via nearest)."""
    return [(kind, emb) for kind in EMBEDDINGS for emb in cfg.eval.embodiments]


def _run_eval_generalist(cfg: PipelineCfg, root: Path) -> None:
    e = cfg.eval
    for kind, emb in _generalist_cells(cfg):
        out = _eval_path(root, f"generalist-{kind}", emb)
        if out.is_file():
            continue
        name, factory = policy_factory(str(root / f"generalist_{kind}"))
        report = evaluate(
            factory, name, emb, list(e.scenes), e.trials, out=out, num_envs=e.num_envs, seed=e.seed
        )
        print(format_table(report))


def _eval_generalist_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_eval_path(root, f"generalist-{k}", emb).is_file() for k, emb in _generalist_cells(cfg))


STAGES = (
    Stage("demos", _run_demos, _demos_done, lambda r: [_demos_path(r)]),
    Stage("il", _run_il, _il_done, lambda r: [r / "il"]),
    Stage("eval_base", _run_eval_base, _eval_base_done, lambda r: list((r / "results").glob("base_*.json"))),
    Stage("rl", _run_rl, _rl_done, lambda r: [r / "rl"]),
    Stage(
        "eval_specialists",
        _run_eval_specialists,
        _eval_specialists_done,
        lambda r: list((r / "results").glob("specialist_*.json")),
    ),
    Stage("record", _run_record, _record_done, lambda r: [r / "data"]),
    Stage("distill", _run_distill, _distill_done, lambda r: [r / f"generalist_{k}" for k in EMBEDDINGS]),
    Stage(
        "eval_generalist",
        _run_eval_generalist,
        _eval_generalist_done,
        lambda r: list((r / "results").glob("generalist-*.json")),
    ),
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
    timings = {}
    for i, stage in enumerate(STAGES):
        if stage.name == force:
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
    table = write_benchmark(
        root / "results", root / "benchmark", list(cfg.eval.scenes), list(cfg.eval.embodiments)
    )
    print(
        f"Benchmark (paper's Table 1 layout): {table}; plots: {table.parent / 'sr.png'}, {table.parent / 'wtt.png'}"
    )
    print(f"Not yet available in this version: {', '.join(NOT_YET)}.")
    return summary


def write_summary(cfg: PipelineCfg, root: Path) -> Path:
    """Markdown table: SR / WTT per embodiment, model and scene, plus the mean SR."""
    scenes = list(cfg.eval.scenes)
    lines = [
        f"## Preset {cfg.name}: SR % / WTT (scaled to 640 trials), {cfg.eval.trials} trials per cell",
        "",
        "| embodiment | model | " + " | ".join(scenes) + " | mean SR |",
        "|---|---|" + "---|" * (len(scenes) + 1),
    ]
    for emb in cfg.eval.embodiments:
        for model in ("base", "specialist", "generalist-physical", "generalist-onehot"):
            path = _eval_path(root, model, emb)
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
            mean_sr = 100 * sum(r["sr"] for r in cells.values()) / max(1, len(cells))
            lines.append(f"| {emb} | {model} | " + " | ".join(row) + f" | {mean_sr:.1f} |")
    out = root / "summary.md"
    out.write_text("\n".join(lines) + "\n")
    return out
