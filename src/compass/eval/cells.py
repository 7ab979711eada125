"""Evaluation cells: one result file per (model, robot), filled one scene at a time.

A ``Cell`` names a policy folder, a robot, the result file and its scenes. ``evaluate_cells``
runs one job per scene the file does not have yet (in-process or on Ray workers,
``compass.jobs``) and merges each finished scene into the cell's JSON report and per-trial
CSV at once, so a killed run resumes at the next missing scene.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from compass.eval.config import EvalCfg
from compass.eval.evaluate import SceneResult, evaluate_scene, format_table, write_report
from compass.jobs import Job, Workers, run_jobs
from compass.policies.closed_loop import KeptPolicies, Policy, policy_setup
from compass.sim.estimation import ESTIMATED, mean_reading
from compass.sim.simcfg import CameraCfg

if TYPE_CHECKING:
    from compass.sim.env import NavVecEnv


@dataclass(frozen=True)
class Cell:
    """One result file to fill: ``policy_dir`` on ``embodiment`` over ``scenes``.

    ``route`` (None: ``EvalCfg.route``, or the policy's own route kind) and ``trials`` (None: ``EvalCfg.trials_for`` each
    scene) set the task and budget.
    """

    policy_dir: Path
    embodiment: str
    out: Path
    scenes: tuple[str, ...]
    route: str | None = None
    trials: int | None = None
    estimator: Path | None = None
    """A body estimator folder: a physical-e generalist drives on its estimate of every
    dynamic field (``ESTIMATED``) instead of the declared ones (``GeneralistPolicy``), and each
    scene's result gets the mean estimate (``estimated``, in units) and how many envs gave one."""


def scenes_in(out: Path) -> set[str]:
    """The scenes a result file already has (none when it does not exist)."""
    if not out.is_file():
        return set()
    return {r["scene"] for r in json.loads(out.read_text()).get("results", [])}


def cell_done(out: Path, scenes: list[str] | tuple[str, ...]) -> bool:
    """Whether the result file ``out`` has every one of ``scenes``."""
    return set(scenes) <= scenes_in(out)


def evaluate_preset_scene(
    factory: Callable[[NavVecEnv], Policy],
    cfg: EvalCfg,
    camera: CameraCfg,
    embodiment: str,
    scene: str,
    trials: int,
    route: str,
    num_envs: int | None = None,
    show_progress: bool = True,
) -> tuple[SceneResult, list[dict[str, Any]]]:
    """``evaluate_scene`` with the evaluation config's envs, seed, pool and episode length."""
    return evaluate_scene(
        factory,
        embodiment,
        scene,
        trials,
        num_envs=num_envs or cfg.num_envs,
        seed=cfg.seed,
        camera=camera,
        pool_size=cfg.pool_size,
        episode_length=cfg.episode_length,
        route=route,
        show_progress=show_progress,
        collision_check=cfg.collision_check,
        recovery=cfg.recovery,
    )


def evaluate_factory(
    factory: Callable[[NavVecEnv], Policy],
    cfg: EvalCfg,
    camera: CameraCfg,
    embodiment: str,
    trials: int,
    route: str,
    policy: str,
    out: Path,
) -> dict[str, Any]:
    """One policy factory on every ``cfg.scenes`` family in-process; writes ``out`` and its CSV.

    The evaluation cells' tasks (``evaluate_preset_scene``), so the per-trial CSV pairs with a
    cell's of the same trials (``benchmarks/paired_sr.py``). Returns the report.
    """
    results, records = [], []
    for scene in cfg.scenes:
        result, rows = evaluate_preset_scene(
            factory, cfg, camera, embodiment, scene, trials, route, show_progress=False
        )
        results.append(asdict(result))
        records += rows
    report = {"policy": policy, "embodiment": embodiment, "results": results}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_report(report, records, out)
    return report


def eval_scene_job(
    cfg: EvalCfg,
    camera: CameraCfg,
    policy_dir: Path,
    embodiment: str,
    scene: str,
    route: str | None,
    trials: int,
    estimator: Path | None = None,
) -> dict[str, Any]:
    """One evaluation job: ``policy_dir`` on ``embodiment`` in ``scene``; its result and trials.

    ``route`` None: the policy's own route kind (the one it was trained on). ``estimator``: see
    ``Cell.estimator``.
    """
    if estimator is None:
        name, factory, _, own = policy_setup(str(policy_dir))
    else:
        name, made, own = _estimating_setup(policy_dir, estimator)
        factory = made.make
    result, records = evaluate_preset_scene(factory, cfg, camera, embodiment, scene, trials, route or own)
    part = asdict(result)
    if estimator is not None:
        part["estimated_envs"], part["estimated"] = mean_reading(made.estimates())
    return {"policy": name, "embodiment": embodiment, "result": part, "records": records}


def _estimating_setup(policy_dir: Path, estimator: Path) -> tuple[str, KeptPolicies, str]:
    from compass.models.body_estimator import load_estimator

    name, factory, _, own = policy_setup(str(policy_dir), load_estimator(estimator), ESTIMATED)
    return name, KeptPolicies(factory), own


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
    report = {"policy": part["policy"], "embodiment": part["embodiment"], "results": results}
    write_report(report, records, out)
    complete = set(cell.scenes) <= {r["scene"] for r in results}
    if complete:
        print(format_table(report))
    return complete


def evaluate_cells(
    cells: list[Cell],
    cfg: EvalCfg,
    camera: CameraCfg,
    workers: Workers | None = None,
    stage: str = "eval",
) -> None:
    """Evaluate every (cell, scene) its result file does not have yet, one job per scene."""
    jobs, cell_of = [], {}
    for cell in cells:
        have = scenes_in(cell.out)
        for scene in cell.scenes:
            if scene in have:
                continue
            route = cell.route or cfg.route
            trials = cell.trials or cfg.trials_for(scene)
            args = (cfg, camera, cell.policy_dir, cell.embodiment, scene, route, trials, cell.estimator)
            jobs.append(Job(f"{cell.out.stem} {scene}", eval_scene_job, args))
            cell_of[id(jobs[-1])] = cell
    run_jobs(jobs, workers, on_result=lambda job, part: _merge_scene(cell_of[id(job)], part), stage=stage)
