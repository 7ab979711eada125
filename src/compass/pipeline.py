"""``compass pipeline``: the COMPASS workflow end to end with stage checkpoints.

Stages run in order; each writes its outputs under ``runs/<preset>/`` and is skipped on a
rerun when its outputs are complete. A killed stage resumes (recording continues the
dataset, training continues from its last checkpoint). ``force`` redoes one stage (later
stages keep their outputs; force them too if they should follow).
"""

from __future__ import annotations

import csv
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from compass.config import ConfigError, save_yaml
from compass.data.demos import RecordCfg, load_demos, record_demos
from compass.data.specialists import load_specialist_data, record_specialist
from compass.eval.benchmark import write_benchmark
from compass.eval.evaluate import format_table, write_trials_csv
from compass.jobs import Job, Workers, resolve, run_jobs
from compass.policies.closed_loop import policy_factory
from compass.policies.runs import latest_checkpoint, read_meta
from compass.presets import PipelineCfg
from compass.progress import progress_bar
from compass.sim.camera import CameraCfg
from compass.train.distill import DistillCfg, train_distill
from compass.train.il import train_il
from compass.train.residual_rl import train_residual

EMBEDDINGS = ("physical", "onehot")


@dataclass(frozen=True)
class Stage:
    """A named pipeline stage: ``done(root)`` says whether it can be skipped."""

    name: str
    run: Callable[[PipelineCfg, Path, Workers], None]
    done: Callable[[PipelineCfg, Path], bool]
    outputs: Callable[[Path], list[Path]]


def _demos_path(cfg: PipelineCfg, root: Path) -> Path:
    """demos.h5, or the folder of its shards (``RecordCfg.shards`` > 1)."""
    return root / "demos.h5" if cfg.record.shards == 1 else root / "demos"


def _shard_files(cfg: PipelineCfg, root: Path) -> list[tuple[RecordCfg, Path]]:
    if cfg.record.shards == 1:
        return [(cfg.record, root / "demos.h5")]
    n = cfg.record.shards
    return [(cfg.record.shard(k), root / "demos" / f"shard_{k:03d}_of_{n:03d}.h5") for k in range(n)]


def demos_job(cfg: RecordCfg, out: Path, label: str) -> None:
    """One demonstration file (resumes a partly written one), with its progress bar."""
    bar = progress_bar(total=cfg.episodes, desc=label, unit="ep")

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    record_demos(cfg, out, progress=progress)
    bar.close()


def _run_demos(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    files = _shard_files(cfg, root)
    jobs = [
        Job(f"demos {out.stem}", demos_job, (shard, out, "demos" if len(files) == 1 else f"demos {k}"))
        for k, (shard, out) in enumerate(files)
        if not _file_done(out, shard.episodes)
    ]
    run_jobs(jobs, workers, stage="demos")


def _file_done(path: Path, episodes: int) -> bool:
    if not path.is_file():
        return False
    _, attrs = load_demos(path, ("episode",))
    return int(attrs["episodes"]) >= episodes


def _demos_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_file_done(out, shard.episodes) for shard, out in _shard_files(cfg, root))


def _run_il(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    train_il(_demos_path(cfg, root), root / "il", cfg.il)


def _il_done(cfg: PipelineCfg, root: Path) -> bool:
    ckpt = latest_checkpoint(root / "il")
    return ckpt is not None and int(read_meta(ckpt)["step"]) >= cfg.il.steps


def _eval_path(root: Path, model: str, embodiment: str) -> Path:
    return root / "results" / f"{model}_{embodiment}.json"


def _straight_path(root: Path, model: str, embodiment: str) -> Path:
    """Result file of the paper's straight-route task (the comparison with its Table 1)."""
    return root / "results" / "straight" / f"{model}_{embodiment}.json"


def _straight_trials(cfg: PipelineCfg) -> int:
    e = cfg.eval
    return e.trials if e.straight_trials is None else e.straight_trials


def _eval_scenes(cfg: PipelineCfg) -> list[str]:
    return [*cfg.eval.scenes, *cfg.eval.held_out_scenes]


def cell_done(cfg: PipelineCfg, out: Path, scenes: list[str] | None = None) -> bool:
    """Whether the result file ``out`` has every scene (default: evaluation + held-out)."""
    if not out.is_file():
        return False
    have = {r["scene"] for r in json.loads(out.read_text()).get("results", [])}
    return set(scenes or _eval_scenes(cfg)) <= have


@dataclass(frozen=True)
class Cell:
    """One result file to fill: ``policy_dir`` on ``embodiment`` over ``scenes``.

    ``route`` (None: the preset's task, ``EvalCfg.route``) and ``trials`` (None:
    ``EvalCfg.trials_for`` each scene) set the task and budget.
    """

    policy_dir: Path
    embodiment: str
    out: Path
    scenes: tuple[str, ...]
    route: str | None = None
    trials: int | None = None


def eval_scene_job(
    cfg: PipelineCfg, policy_dir: Path, embodiment: str, scene: str, route: str, trials: int
) -> dict[str, Any]:
    """One evaluation job: ``policy_dir`` on ``embodiment`` in ``scene``; its result and trials."""
    from dataclasses import asdict

    from compass.eval.evaluate import evaluate_scene

    e = cfg.eval
    name, factory = policy_factory(str(policy_dir))
    result, records = evaluate_scene(
        factory,
        embodiment,
        scene,
        trials,
        num_envs=e.num_envs,
        seed=e.seed,
        camera=CameraCfg(cfg.il.model.image_height, cfg.il.model.image_width),
        pool_size=e.pool_size,
        episode_length=e.episode_length,
        route=route,
    )
    return {"policy": name, "embodiment": embodiment, "result": asdict(result), "records": records}


def _merge_scene(cell: Cell, part: dict[str, Any]) -> bool:
    """Add one scene's result and trials to the cell's files; whether the cell is now complete."""
    out = cell.out
    old = json.loads(out.read_text()) if out.is_file() else {"results": []}
    order = {s: i for i, s in enumerate(cell.scenes)}
    scene = part["result"]["scene"]
    results = [r for r in old["results"] if r["scene"] != scene] + [part["result"]]
    results.sort(key=lambda r: order.get(r["scene"], len(order)))
    csv_path = out.with_suffix(".csv")
    records: list[dict[str, Any]] = []
    if old["results"] and csv_path.is_file():
        with csv_path.open(newline="") as f:
            records = [r for r in csv.DictReader(f) if r["scene"] != scene]
    records += part["records"]
    records.sort(key=lambda r: order.get(r["scene"], len(order)))  # stable: trials keep their order
    out.parent.mkdir(parents=True, exist_ok=True)
    report = {"policy": part["policy"], "embodiment": part["embodiment"], "results": results}
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=1))
    tmp.replace(out)
    write_trials_csv(records, csv_path)
    complete = set(cell.scenes) <= {r["scene"] for r in results}
    if complete:
        print(format_table(report))
    return complete


def evaluate_cells(
    cfg: PipelineCfg, cells: list[Cell], workers: Workers | None = None, stage: str = "eval"
) -> None:
    """Evaluate every (cell, scene) its result file does not have yet, one job per scene.

    Each finished scene is merged into its cell's JSON and per-trial CSV at once, so a
    killed run resumes at the next missing scene.
    """
    e = cfg.eval
    jobs, cell_of = [], {}
    for cell in cells:
        have = set()
        if cell.out.is_file():
            have = {r["scene"] for r in json.loads(cell.out.read_text()).get("results", [])}
        for scene in cell.scenes:
            if scene in have:
                continue
            route = cell.route or e.route
            trials = cell.trials or e.trials_for(scene)
            args = (cfg, cell.policy_dir, cell.embodiment, scene, route, trials)
            jobs.append(Job(f"{cell.out.stem} {scene}", eval_scene_job, args))
            cell_of[id(jobs[-1])] = cell
    run_jobs(jobs, workers, on_result=lambda job, part: _merge_scene(cell_of[id(job)], part), stage=stage)


def evaluate_cell(
    cfg: PipelineCfg,
    policy_dir: Path,
    embodiment: str,
    out: Path,
    scenes: list[str] | None = None,
    route: str | None = None,
    trials: int | None = None,
) -> None:
    """Evaluate one (model, robot) row on the scenes its result file does not have yet."""
    cell = Cell(Path(policy_dir), embodiment, Path(out), tuple(scenes or _eval_scenes(cfg)), route, trials)
    evaluate_cells(cfg, [cell])


def _rows(cfg: PipelineCfg, root: Path, model: str) -> list[tuple[str, Path]]:
    """(robot, policy folder) of every benchmark row of ``model``."""
    if model == "base":
        return [(emb, root / "il") for emb in cfg.eval.embodiments]
    if model == "specialist":
        return [(emb, root / "rl" / emb) for emb in cfg.rl_embodiments]
    kind = model.removeprefix("generalist-")
    return [(emb, root / f"generalist_{kind}") for emb in cfg.eval.embodiments]


def _cells(cfg: PipelineCfg, root: Path, model: str) -> list[Cell]:
    """The default task on every family, then the paper's straight-route task on the main ones."""
    cells = []
    for emb, policy_dir in _rows(cfg, root, model):
        cells.append(Cell(policy_dir, emb, _eval_path(root, model, emb), tuple(_eval_scenes(cfg))))
        if _straight_trials(cfg) > 0:
            out = _straight_path(root, model, emb)
            cells.append(
                Cell(policy_dir, emb, out, tuple(cfg.eval.scenes), "straight", _straight_trials(cfg))
            )
    return cells


def _evaluate_all(cfg: PipelineCfg, root: Path, models: list[str], workers: Workers, stage: str) -> None:
    cells = [c for m in models for c in _cells(cfg, root, m)]
    evaluate_cells(cfg, cells, workers, stage)


def _all_done(cfg: PipelineCfg, root: Path, model: str) -> bool:
    scenes = list(cfg.eval.scenes)
    return all(
        cell_done(cfg, _eval_path(root, model, emb))
        and (_straight_trials(cfg) == 0 or cell_done(cfg, _straight_path(root, model, emb), scenes))
        for emb, _ in _rows(cfg, root, model)
    )


def _run_eval_base(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    _evaluate_all(cfg, root, ["base"], workers, "eval_base")


def _eval_base_done(cfg: PipelineCfg, root: Path) -> bool:
    return _all_done(cfg, root, "base")


def _run_rl(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    jobs = [
        Job(f"rl {emb}", train_residual, (root / "il", root / "rl" / emb, replace(cfg.rl, embodiment=emb)))
        for emb in cfg.rl_embodiments
    ]
    run_jobs(jobs, workers, stage="rl")


def _rl_done(cfg: PipelineCfg, root: Path) -> bool:
    for emb in cfg.rl_embodiments:
        ckpt = latest_checkpoint(root / "rl" / emb)
        if ckpt is None or int(read_meta(ckpt)["step"]) < cfg.rl.iterations:
            return False
    return True


def _run_eval_specialists(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    _evaluate_all(cfg, root, ["specialist"], workers, "eval_specialists")


def _eval_specialists_done(cfg: PipelineCfg, root: Path) -> bool:
    return _all_done(cfg, root, "specialist")


def _run_record(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    jobs = [
        Job(
            f"record {emb}",
            record_specialist,
            (root / "rl" / emb, root / "data" / f"{emb}.h5", cfg.record_specialists),
        )
        for emb in cfg.rl_embodiments
    ]
    run_jobs(jobs, workers, stage="record")


def _record_done(cfg: PipelineCfg, root: Path) -> bool:
    for emb in cfg.rl_embodiments:
        path = root / "data" / f"{emb}.h5"
        if (
            not path.is_file()
            or int(load_specialist_data(path)[1]["episodes"]) < cfg.record_specialists.episodes
        ):
            return False
    return True


def distill_job(data_dir: Path, out_dir: Path, cfg: DistillCfg) -> None:
    """One generalist, unless its folder already holds a checkpoint."""
    if latest_checkpoint(out_dir) is None:
        train_distill(data_dir, out_dir, cfg)


def _run_distill(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    jobs = [
        Job(
            f"distill {kind}",
            distill_job,
            (root / "data", root / f"generalist_{kind}", replace(cfg.distill, embedding=kind)),
        )
        for kind in EMBEDDINGS
    ]
    run_jobs(jobs, workers, stage="distill")


def _distill_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(latest_checkpoint(root / f"generalist_{kind}") is not None for kind in EMBEDDINGS)


def _run_eval_generalist(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    _evaluate_all(cfg, root, [f"generalist-{kind}" for kind in EMBEDDINGS], workers, "eval_generalist")


def _eval_generalist_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_all_done(cfg, root, f"generalist-{kind}") for kind in EMBEDDINGS)


def _video_path(root: Path, model: str, embodiment: str) -> Path:
    return root / "benchmark" / "videos" / f"{model}_{embodiment}.mp4"


def video_job(cfg: PipelineCfg, policy_dir: Path, embodiment: str, out: Path) -> None:
    """One benchmark video: camera view + top-down map of ``policy_dir`` driving ``embodiment``."""
    from compass.eval.evaluate import closed_loop
    from compass.sim.env import NavVecEnv
    from compass.sim.simcfg import SimCfg
    from compass.sim.viz import record_video

    _, factory = policy_factory(str(policy_dir))
    camera = CameraCfg(cfg.il.model.image_height, cfg.il.model.image_width)
    sim = SimCfg(num_envs=1, embodiment=embodiment, scene=cfg.video_scene, seed=cfg.eval.seed, camera=camera)
    env = NavVecEnv(sim)
    try:
        record_video(env, closed_loop(factory(env)), cfg.video_steps, out)
    finally:
        env.close()
    print(f"wrote {out}")


def _run_videos(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    jobs = [
        Job(f"video {model} {emb}", video_job, (cfg, dict(_rows(cfg, root, model))[emb], emb, out))
        for model, emb in cfg.videos
        if not (out := _video_path(root, model, emb)).is_file()
    ]
    run_jobs(jobs, workers, stage="videos")


def _videos_done(cfg: PipelineCfg, root: Path) -> bool:
    return all(_video_path(root, m, e).is_file() for m, e in cfg.videos)


RL_ABLATIONS: dict[str, dict[str, Any]] = {
    "curriculum": {"curriculum": True},
    "depth_critic": {"depth_critic": True},
    "warehouse_only": {"scene": "warehouse_mix"},
}
"""The paper's Table 2 switches, each against the default specialist (same budget)."""
DISTILL_ABLATIONS: dict[str, dict[str, Any]] = {"mse": {"loss": "mse"}, "good": {"data": "good"}}
"""The paper's Table 3 switches, each against the default KL / all-data generalist."""


def _ablation_jobs(cfg: PipelineCfg, root: Path) -> list[tuple[str, Path, str, Path]]:
    """(kind, run folder, robot, result file) of every ablation evaluation."""
    a = root / "ablations"
    jobs = [
        ("rl", a / f"rl_{v}", cfg.ablation_robot, a / "results" / f"rl-{v}_{cfg.ablation_robot}.json")
        for v in cfg.rl_ablations
    ]
    for v in cfg.distill_ablations:
        jobs += [
            ("distill", a / f"gen_{v}", emb, a / "results" / f"gen-{v}_{emb}.json")
            for emb in cfg.rl_embodiments
        ]
    return jobs


def _run_ablations(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    if not cfg.ablations:
        return
    unknown = sorted(set(cfg.rl_ablations) - set(RL_ABLATIONS))
    if unknown:
        raise ConfigError(f"rl_ablations: unknown '{unknown[0]}' (known: {', '.join(RL_ABLATIONS)})")
    unknown = sorted(set(cfg.distill_ablations) - set(DISTILL_ABLATIONS))
    if unknown:
        raise ConfigError(
            f"distill_ablations: unknown '{unknown[0]}' (known: {', '.join(DISTILL_ABLATIONS)})"
        )
    a = root / "ablations"
    jobs = [
        Job(
            f"rl {v}",
            train_residual,
            (root / "il", a / f"rl_{v}", replace(cfg.rl, embodiment=cfg.ablation_robot, **RL_ABLATIONS[v])),
        )
        for v in cfg.rl_ablations
    ]
    jobs += [
        Job(
            f"distill {v}",
            distill_job,
            (
                root / "data",
                a / f"gen_{v}",
                replace(cfg.distill, embedding="physical", **DISTILL_ABLATIONS[v]),
            ),
        )
        for v in cfg.distill_ablations
    ]
    run_jobs(jobs, workers, stage="ablations")
    cells = [Cell(run, emb, out, tuple(cfg.eval.scenes)) for _, run, emb, out in _ablation_jobs(cfg, root)]
    evaluate_cells(cfg, cells, workers, "ablations eval")
    table = write_ablation_table(cfg, root)
    print(table.read_text())


def _ablations_done(cfg: PipelineCfg, root: Path) -> bool:
    if not cfg.ablations:
        return True
    return (
        all(cell_done(cfg, out, list(cfg.eval.scenes)) for *_, out in _ablation_jobs(cfg, root))
        and (root / "ablations" / "table.md").is_file()
    )


def _mean_sr(path: Path, scenes: list[str]) -> tuple[list[float | None], float | None]:
    if not path.is_file():
        return [None] * len(scenes), None
    cells = {r["scene"]: r["sr"] for r in json.loads(path.read_text())["results"]}
    row = [cells.get(s) for s in scenes]
    have = [v for v in row if v is not None]
    return row, (sum(have) / len(have) if have else None)


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def write_ablation_table(cfg: PipelineCfg, root: Path) -> Path:
    """ablations/table.md: the Table 2 (residual RL) and Table 3 (distillation) analogues."""
    scenes = list(cfg.eval.scenes)
    robot = cfg.ablation_robot
    a = root / "ablations"
    lines = [
        f"### Residual RL ablations on {robot} (SR %, {cfg.eval.trials} trials per cell, same PPO budget)",
        "",
        "| variant | " + " | ".join(scenes) + " | mean SR |",
        "|---|" + "---|" * (len(scenes) + 1),
    ]
    rows = [("default (MLP critic, no curriculum, training mix)", _eval_path(root, "specialist", robot))]
    rows += [(v.replace("_", " "), a / "results" / f"rl-{v}_{robot}.json") for v in cfg.rl_ablations]
    for label, path in rows:
        row, mean = _mean_sr(path, scenes)
        lines.append(f"| {label} | " + " | ".join(_pct(v) for v in row) + f" | {_pct(mean)} |")
    robots = list(cfg.rl_embodiments)
    lines += [
        "",
        "### Distillation ablations, physical embedding (mean SR % over the four families)",
        "",
        "| variant | " + " | ".join(robots) + " | mean |",
        "|---|" + "---|" * (len(robots) + 1),
    ]
    variants = [("KL, all data (default)", lambda e: _eval_path(root, "generalist-physical", e))]
    variants += [
        ("MSE on the mean, all data", lambda e: a / "results" / f"gen-mse_{e}.json"),
        ("KL, successful episodes only", lambda e: a / "results" / f"gen-good_{e}.json"),
    ]
    for label, where in variants:
        means = [_mean_sr(where(e), scenes)[1] for e in robots]
        have = [m for m in means if m is not None]
        overall = sum(have) / len(have) if have else None
        lines.append(f"| {label} | " + " | ".join(_pct(m) for m in means) + f" | {_pct(overall)} |")
    out = a / "table.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


STAGES = (
    Stage("demos", _run_demos, _demos_done, lambda r: [r / "demos.h5", r / "demos"]),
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
    Stage("videos", _run_videos, _videos_done, lambda r: [r / "benchmark" / "videos"]),
    Stage("ablations", _run_ablations, _ablations_done, lambda r: [r / "ablations"]),
)


def stage_names() -> list[str]:
    """Names accepted by ``--force``."""
    return [s.name for s in STAGES]


def _record_timings(root: Path, new: dict[str, float]) -> None:
    """Merge stage wall times (seconds) into ``root/timings.json``: the last run of each stage."""
    path = root / "timings.json"
    old = json.loads(path.read_text()) if path.is_file() else {}
    path.write_text(json.dumps({**old, **{k: round(v, 1) for k, v in new.items()}}, indent=2) + "\n")


def run_pipeline(
    cfg: PipelineCfg, root: str | Path, force: str | None = None, workers: Workers | None = None
) -> Path:
    """Run every stage not yet complete; returns the summary file.

    ``workers`` runs each stage's independent jobs (specialists, evaluation cells, datasets,
    generalists, videos) side by side on Ray (``compass.jobs``); None runs them in-process.
    """
    root = Path(root)
    workers = resolve(workers or Workers())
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
        stage.run(cfg, root, workers)
        timings[stage.name] = time.perf_counter() - t0
        print(f"[{i + 1}/{len(STAGES)}] {stage.name}: finished in {timings[stage.name]:.0f} s")
        _record_timings(root, {stage.name: timings[stage.name]})
    if timings:
        total = sum(timings.values())
        print(
            f"pipeline: ran {', '.join(timings)} in {total / 60:.1f} min (per stage: {root / 'timings.json'})"
        )
    summary = write_summary(cfg, root)
    print(summary.read_text())
    table = write_benchmark(
        root / "results",
        root / "benchmark",
        _eval_scenes(cfg),
        list(cfg.eval.embodiments),
        list(cfg.eval.scenes),
    )
    print(
        f"Benchmark (paper's Table 1 layout): {table}; plots: {table.parent / 'sr.png'}, {table.parent / 'wtt.png'}"
    )
    videos = [str(_video_path(root, m, e)) for m, e in cfg.videos if _video_path(root, m, e).is_file()]
    if videos:
        print(f"Videos: {', '.join(videos)}")
    return summary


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
        root / "results", out, _eval_scenes(cfg), list(cfg.eval.embodiments), list(cfg.eval.scenes)
    )
    for csv_file in (root / "results").glob("*.csv"):
        shutil.copy2(csv_file, out / csv_file.name)
    for csv_file in (root / "results" / "straight").glob("*.csv"):
        (out / "straight").mkdir(parents=True, exist_ok=True)
        shutil.copy2(csv_file, out / "straight" / csv_file.name)
    videos = out / "videos"
    videos.mkdir(parents=True, exist_ok=True)
    for model, emb in cfg.videos:
        shutil.copy2(_video_path(root, model, emb), videos / f"{model}_{emb}.mp4")
    print(table.read_text())
    print(f"wrote {table}, {out / 'results.json'}, plots and per-trial CSVs in {out}, videos in {videos}")
    return table


def write_summary(cfg: PipelineCfg, root: Path) -> Path:
    """Markdown table: SR / WTT per embodiment, model and scene; mean SR over the four families."""
    scenes = list(cfg.eval.scenes)
    held = list(cfg.eval.held_out_scenes)
    lines = [
        f"## Preset {cfg.name}: SR % / WTT (scaled to 640 trials), {cfg.eval.trials} trials per cell"
        + (f" ({cfg.eval.held_out_trials} per held-out cell)" if held and cfg.eval.held_out_trials else ""),
        "",
        "| embodiment | model | "
        + " | ".join([*scenes, *(f"{s} (held out)" for s in held)])
        + f" | mean SR ({len(scenes)} families) |",
        "|---|---|" + "---|" * (len(scenes) + len(held) + 1),
    ]
    lines[0] += " — default task: routes planned on the building's map"
    lines += _summary_rows(cfg, root, _eval_path, scenes, held)
    if _straight_trials(cfg) > 0:
        lines += [
            "",
            f"## The paper's straight-route task: SR % / WTT, {_straight_trials(cfg)} trials per cell",
            "",
            "| embodiment | model | " + " | ".join(scenes) + f" | mean SR ({len(scenes)} families) |",
            "|---|---|" + "---|" * (len(scenes) + 1),
        ]
        lines += _summary_rows(cfg, root, _straight_path, scenes, [])
    out = root / "summary.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def _summary_rows(
    cfg: PipelineCfg, root: Path, where: Callable[[Path, str, str], Path], scenes: list[str], held: list[str]
) -> list[str]:
    lines = []
    for emb in cfg.eval.embodiments:
        for model in ("base", "specialist", "generalist-physical", "generalist-onehot"):
            path = where(root, model, emb)
            if not path.is_file():
                continue
            cells = {r["scene"]: r for r in json.loads(path.read_text())["results"]}
            row = []
            for s in [*scenes, *held]:
                r = cells.get(s)
                if r is None:
                    row.append("–")
                else:
                    wtt = "–" if r["wtt"] is None else f"{r['wtt']:.0f}"
                    row.append(f"{100 * r['sr']:.1f} / {wtt}")
            main = [cells[s]["sr"] for s in scenes if s in cells]
            mean_sr = f"{100 * sum(main) / len(main):.1f}" if main else "–"
            lines.append(f"| {emb} | {model} | " + " | ".join(row) + f" | {mean_sr} |")
    return lines
