"""``run_pipeline`` and ``run_benchmark``: the stages in order, skipping the finished ones."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from compass import threads
from compass.config import ConfigError, changed_fields, load_yaml, save_yaml, to_dict
from compass.data.episodes import remove_dataset
from compass.eval.benchmark import write_benchmark, write_summary
from compass.files import atomic_output, merge_json, write_atomic
from compass.jobs import Workers, resolve
from compass.pipeline.ablations import ABLATIONS
from compass.pipeline.stages import MAIN_STAGES, video_path
from compass.pipeline.zero_shot import ZERO_SHOT
from compass.presets import PipelineCfg

STAGES = (*MAIN_STAGES, ABLATIONS, ZERO_SHOT)
"""The pipeline's stages in the order they run."""


def stage_names() -> list[str]:
    """Names accepted by ``--force``."""
    return [s.name for s in STAGES]


def run_pipeline(
    cfg: PipelineCfg, root: str | Path, force: str | None = None, workers: Workers | None = None
) -> Path:
    """Run every stage not yet complete; returns the summary file.

    ``<root>/last_run.json`` says what this call did to each stage so far (``off``: an opt-in
    stage the preset leaves off; ``skipped``: done before; ``running``, then ``ran``, or
    ``failed`` / ``interrupted`` when it raised), rewritten as each stage starts and ends;
    ``running`` after the call ended means the process was killed outright.
    ``workers`` runs each stage's independent jobs (specialists, evaluation cells, datasets,
    generalists, videos) side by side on Ray (``compass.jobs``); None runs them in-process.
    """
    root = Path(root)
    workers = resolve(workers or Workers())
    names = stage_names()
    if force is not None and force not in names:
        raise ConfigError(f"--force: unknown stage '{force}' (stages: {', '.join(names)})")
    root.mkdir(parents=True, exist_ok=True)
    _warn_changed_config(cfg, root / "pipeline.yaml")
    save_yaml(cfg, root / "pipeline.yaml")
    info = _run_info(cfg, root / "run_info.json")
    write_atomic(root / "run_info.json", json.dumps(info, indent=2) + "\n")
    timings = {}
    states: dict[str, str] = {}

    def note(stage: str | None = None, state: str = "") -> None:
        """Record ``stage``'s ``state`` (none: just start the file) and rewrite last_run.json."""
        if stage is not None:
            states[stage] = state
        write_atomic(root / "last_run.json", json.dumps({"force": force, "stages": states}, indent=2) + "\n")

    note()  # a fresh file: nothing of a previous call is left in it
    for i, stage in enumerate(STAGES):
        if stage.name == force:
            for path in stage.outputs(root):
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    remove_dataset(path)
        if not stage.enabled(cfg):
            print(f"[{i + 1}/{len(STAGES)}] {stage.name}: off (opt-in: --{stage.name.replace('_', '-')})")
            note(stage.name, "off")
            continue
        if stage.done(cfg, root):
            print(f"[{i + 1}/{len(STAGES)}] {stage.name}: done, skipping")
            note(stage.name, "skipped")
            continue
        print(f"[{i + 1}/{len(STAGES)}] {stage.name}: running")
        note(stage.name, "running")
        t0 = time.perf_counter()
        try:
            stage.run(cfg, root, workers)
        except BaseException as err:
            note(stage.name, "failed" if isinstance(err, Exception) else "interrupted")
            raise
        timings[stage.name] = time.perf_counter() - t0
        note(stage.name, "ran")
        info["stage_commits"][stage.name] = info["commit"]
        write_atomic(root / "run_info.json", json.dumps(info, indent=2) + "\n")
        print(f"[{i + 1}/{len(STAGES)}] {stage.name}: finished in {timings[stage.name]:.0f} s")
        merge_json(root / "timings.json", {stage.name: round(timings[stage.name], 1)})  # the last run of each
    if timings:
        total = sum(timings.values())
        print(
            f"pipeline: ran {', '.join(timings)} in {total / 60:.1f} min (per stage: {root / 'timings.json'})"
        )
    summary = write_summary(root / "results", root / "summary.md", cfg.name, cfg.eval)
    print(summary.read_text())
    table = write_benchmark(
        root / "results",
        root / "benchmark",
        cfg.eval.all_scenes,
        list(cfg.eval.embodiments),
        list(cfg.eval.scenes),
    )
    print(
        f"Benchmark (paper's Table 1 layout): {table}; plots: {table.parent / 'sr.png'}, {table.parent / 'wtt.png'}"
    )
    videos = [str(video_path(root, m, e)) for m, e in cfg.videos if video_path(root, m, e).is_file()]
    if videos:
        print(f"Videos: {', '.join(videos)}")
    return summary


def source_commit(folder: Path) -> str:
    """The short commit of the checkout holding ``folder``; ``unknown`` outside git.

    With ``+dirty`` when its tracked files differ from it: the code that ran is not that commit's.
    """
    import subprocess

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=folder, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{commit}+dirty" if dirty else commit or "unknown"


def _run_info(cfg: PipelineCfg, previous: Path) -> dict[str, Any]:
    """Preset, commit and machine of this call, and each stage's last commit (``stage_commits``).

    ``stage_commits`` is kept from ``previous``; ``compass report`` prints them with the results.
    """
    stages = json.loads(previous.read_text()).get("stage_commits", {}) if previous.is_file() else {}
    return {
        "preset": cfg.name,
        "commit": source_commit(Path(__file__).resolve().parent),
        "machine": threads.machine_summary(),
        "stage_commits": stages,
    }


def _warn_changed_config(cfg: PipelineCfg, path: Path) -> None:
    """Say which config fields differ from the last call's ``pipeline.yaml``.

    A stage that is already done is skipped, so its outputs keep the old values until
    ``--force`` redoes it.
    """
    if not path.is_file():
        return
    changes = changed_fields(load_yaml(path), to_dict(cfg))
    if changes:
        shown = "; ".join(changes[:6]) + (f"; and {len(changes) - 6} more" if len(changes) > 6 else "")
        print(
            f"{path}: the config differs from the last call's ({shown}); stages already done keep "
            "their outputs (--force STAGE redoes one)"
        )


def _copy(src: Path, dst: Path) -> None:
    """``shutil.copy2`` through ``atomic_output``: the copy appears complete or not at all."""
    with atomic_output(dst) as tmp:
        shutil.copy2(src, tmp)


BENCHMARK_STAGES = ("eval_base", "eval_specialists", "eval_generalist", "videos")


def run_benchmark(
    cfg: PipelineCfg, root: str | Path, out: str | Path, workers: Workers | None = None
) -> Path:
    """``compass benchmark``: evaluate the trained models of a pipeline run and write the report.

    Cells already evaluated (same preset) are reused; the report (table.md, results.json,
    per-trial CSVs, plots, videos) is written to ``out``.
    """
    root, out = Path(root), Path(out)
    for name in ("il", "rl", "generalist_physical", "generalist_onehot"):
        if not (root / name).exists():
            raise ConfigError(f"{root}: no '{name}' run; train the models first with `compass pipeline`")
    for stage in STAGES:
        if stage.name in BENCHMARK_STAGES and not stage.done(cfg, root):
            print(f"benchmark: {stage.name}")
            stage.run(cfg, root, resolve(workers or Workers()))
    table = write_benchmark(
        root / "results", out, cfg.eval.all_scenes, list(cfg.eval.embodiments), list(cfg.eval.scenes)
    )
    for csv_file in (root / "results").glob("*.csv"):
        _copy(csv_file, out / csv_file.name)
    for csv_file in (root / "results" / "straight").glob("*.csv"):
        _copy(csv_file, out / "straight" / csv_file.name)
    videos = out / "videos"
    for model, emb in cfg.videos:
        _copy(video_path(root, model, emb), videos / f"{model}_{emb}.mp4")
    print(table.read_text())
    print(f"wrote {table}, {out / 'results.json'}, plots and per-trial CSVs in {out}, videos in {videos}")
    return table
