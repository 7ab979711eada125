"""The ablations stage (``compass pipeline --ablations``): the paper's Tables 2 and 3.

Residual-RL variants of one robot's specialist (``presets.RL_ABLATIONS``) and distillation
variants of the physical-embedding generalist (``presets.DISTILL_ABLATIONS``), each trained
on the same budget as the default and evaluated on the main families.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from compass.config import ConfigError
from compass.eval.benchmark import result_file, write_ablation_table
from compass.eval.cells import Cell, cell_done, evaluate_cells
from compass.jobs import Job, Workers, run_jobs
from compass.pipeline.stages import Stage, distill_job, eval_path
from compass.presets import DISTILL_ABLATION_LABELS, DISTILL_ABLATIONS, RL_ABLATIONS, PipelineCfg
from compass.train.residual_rl import train_residual


def _rl_result(root: Path, variant: str, robot: str) -> Path:
    return result_file(root / "ablations" / "results", f"rl-{variant}", robot)


def _gen_result(root: Path, variant: str, robot: str) -> Path:
    return result_file(root / "ablations" / "results", f"gen-{variant}", robot)


def ablation_cells(cfg: PipelineCfg, root: Path) -> list[Cell]:
    """The evaluation cell of every ablation run (main families only)."""
    runs = root / "ablations"
    scenes = tuple(cfg.eval.scenes)
    robot = cfg.ablation_robot
    cells = [Cell(runs / f"rl_{v}", robot, _rl_result(root, v, robot), scenes) for v in cfg.rl_ablations]
    for v in cfg.distill_ablations:
        cells += [Cell(runs / f"gen_{v}", e, _gen_result(root, v, e), scenes) for e in cfg.rl_embodiments]
    return cells


def run_ablations(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    """Train the ablation variants, evaluate them and write ``ablations/table.md``."""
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
    evaluate_cells(ablation_cells(cfg, root), cfg.eval, cfg.camera, workers, "ablations eval")
    table = _write_table(cfg, root)
    print(table.read_text())


def ablations_done(cfg: PipelineCfg, root: Path) -> bool:
    """Whether every ablation cell is evaluated and the table written (or ablations are off)."""
    if not cfg.ablations:
        return True
    return (
        all(cell_done(cell.out, cell.scenes) for cell in ablation_cells(cfg, root))
        and (root / "ablations" / "table.md").is_file()
    )


def _write_table(cfg: PipelineCfg, root: Path) -> Path:
    """ablations/table.md from the default models' and the ablation runs' result files."""
    robot, robots = cfg.ablation_robot, cfg.rl_embodiments
    rl_rows = [("default (MLP critic, no curriculum, training mix)", eval_path(root, "specialist", robot))]
    rl_rows += [(v.replace("_", " "), _rl_result(root, v, robot)) for v in cfg.rl_ablations]
    distill_rows = [
        ("KL, all data (default)", {e: eval_path(root, "generalist-physical", e) for e in robots})
    ]
    distill_rows += [
        (DISTILL_ABLATION_LABELS[v], {e: _gen_result(root, v, e) for e in robots})
        for v in cfg.distill_ablations
    ]
    out = root / "ablations" / "table.md"
    return write_ablation_table(out, list(cfg.eval.scenes), cfg.eval.trials, robot, rl_rows, distill_rows)


ABLATIONS = Stage(
    "ablations", run_ablations, ablations_done, lambda r: [r / "ablations"], lambda cfg: cfg.ablations
)
"""The opt-in ablations stage (``PipelineCfg.ablations``)."""
