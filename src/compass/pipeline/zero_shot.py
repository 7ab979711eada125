"""The zero-shot stage (``compass pipeline --zero-shot``): generalists on robots they never saw.

Random bodies (``compass.sim.bodies``, none within ``ZeroShotCfg.min_distance`` of a shipped
robot) are driven by one residual policy trained across them all on the frozen base
(``ZeroShotCfg.body_policy`` ``shared``, the default: ``rl/shared``, also evaluated itself on
each left-out robot) or by a residual specialist each (``specialists``: ``rl/<body>``), and
each gets a recorded dataset. Then, for
each robot of ``PipelineCfg.rl_embodiments`` and for digit, and for each body count ``n`` of
``ZeroShotCfg.bodies``, a generalist of each embedding is distilled from the shipped
specialists' datasets without that robot's plus the first ``n`` bodies' datasets, and
evaluated on the robot it never saw; on the largest count, once per distillation seed of
``ZeroShotCfg.seeds``. ``zero_shot/table.md`` sets each beside the robot's
base and own specialist (the main stages' result files); ``zero_shot/curve.png`` plots
zero-shot SR against ``n``. Outputs under ``<root>/zero_shot``: ``bodies/*.yaml``,
``rl/shared`` (or ``rl/<body>``), ``data/<body>.h5``, ``gen/<robot>_n<n>_<embedding>[_s<seed>]``,
``results/``, ``body_policy.txt``. With ``ZeroShotCfg.estimated`` the largest count's physical-e
generalists are also evaluated on the body estimator's running estimate of every dynamic
field (``estimator/``, results ``physical-n<n>-est[-s<seed>]``), paired with the declared
embedding's cells in the table.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from compass.config import ConfigError, changed_fields
from compass.data.specialists import record_specialist
from compass.eval.benchmark import result_file
from compass.eval.cells import Cell, cell_done, evaluate_cells
from compass.eval.zero_shot import ZeroShotRow, write_zero_shot_report
from compass.files import merge_json
from compass.jobs import Job, Workers, run_jobs
from compass.models.body_estimator import CHECKPOINT
from compass.pipeline.stages import EMBEDDINGS, Stage, distill_job, eval_path, recorded, trained_to
from compass.policies.runs import latest_checkpoint
from compass.presets import PipelineCfg, ZeroShotCfg
from compass.sim.bodies import sample_bodies, save_body
from compass.sim.embodiments import Embodiment, builtin_embodiments, get_embodiment
from compass.sim.simcfg import SHARED_EMBODIMENT
from compass.train.body_estimator import save_estimator, train_estimator
from compass.train.config import DistillCfg, ResidualPPOCfg
from compass.train.residual_rl import check_resumable, train_residual

SHIPPED = tuple(builtin_embodiments())
"""The shipped robots: no random body is drawn near any of them."""
UNTRAINED = "digit"
"""The shipped robot no specialist is trained for; its zero-shot generalists leave nothing out."""


def _dir(root: Path) -> Path:
    return root / "zero_shot"


def random_bodies(zs: ZeroShotCfg) -> list[Embodiment]:
    """The stage's random bodies: ``max(zs.bodies)`` of them, none near a shipped robot."""
    return sample_bodies(
        max(zs.bodies),
        seed=zs.seed,
        kinds=zs.kinds,
        exclude=[get_embodiment(n) for n in SHIPPED],
        min_distance=zs.min_distance,
    )


def body_files(cfg: PipelineCfg, root: Path) -> list[Path]:
    """The random bodies' YAML files, written on first use (absolute paths: runs record them)."""
    folder = (_dir(root) / "bodies").resolve()
    paths = []
    for body in random_bodies(cfg.zero_shot_cfg):
        path = folder / f"{body.name}.yaml"
        if not path.is_file():
            folder.mkdir(parents=True, exist_ok=True)
            save_body(body, folder)
        paths.append(path)
    return paths


def left_out_robots(cfg: PipelineCfg) -> list[str]:
    """The robots a generalist is evaluated on without having seen them (digit once)."""
    return [*cfg.rl_embodiments, *([UNTRAINED] if UNTRAINED not in cfg.rl_embodiments else [])]


@dataclass(frozen=True)
class LeftOut:
    """One leave-one-out generalist: ``kind`` embedding, first ``n`` bodies, without ``robot``."""

    robot: str
    n: int
    kind: str
    seed: int = 0
    """Its distillation seed (``DistillCfg.seed``); names carry it unless it is 0."""

    def _suffix(self) -> str:
        return f"_s{self.seed}" if self.seed else ""

    def folder(self, root: Path) -> Path:
        """Its run folder."""
        return _dir(root) / "gen" / f"{self.robot}_n{self.n}_{self.kind}{self._suffix()}"

    def result(self, root: Path, estimated: bool = False) -> Path:
        """Its result file (on ``robot``); ``estimated``: on the body estimator's embedding."""
        model = f"{self.kind}-n{self.n}{'-est' if estimated else ''}{self._suffix().replace('_', '-')}"
        return result_file(_dir(root) / "results", model, self.robot)


def generalists(cfg: PipelineCfg) -> list[LeftOut]:
    """Every left-out generalist the stage trains: those whose robot's exclusion leaves data.

    Each count's generalists get the first seed of ``ZeroShotCfg.seeds``; the largest
    count's, every seed.
    """
    robots, zs = cfg.rl_embodiments, cfg.zero_shot_cfg
    top = max(zs.bodies)
    return [
        LeftOut(robot, n, kind, seed)
        for robot in left_out_robots(cfg)
        for n in zs.bodies
        if n > 0 or any(e != robot for e in robots)
        for kind in EMBEDDINGS
        for seed in (zs.seeds if n == top else zs.seeds[:1])
    ]


def on_estimate(cfg: PipelineCfg) -> list[LeftOut]:
    """The generalists also evaluated on the estimated embedding (``ZeroShotCfg.estimated``).

    The physical-e ones of the largest count, every seed.
    """
    if not cfg.zero_shot_cfg.estimated:
        return []
    top = max(cfg.zero_shot_cfg.bodies)
    return [g for g in generalists(cfg) if g.kind == "physical" and g.n == top]


def estimator_folder(root: Path) -> Path:
    """The body estimator of the stage's estimated-embedding cells (``ZeroShotCfg.estimator``)."""
    return _dir(root) / "estimator"


def _estimator(cfg: PipelineCfg, root: Path) -> bool:
    """Train the stage's body estimator once (whether it did), or refuse one of another config.

    A newly trained estimator first removes the estimated-embedding cells already there: they
    were read by an estimator since deleted.
    """
    if not on_estimate(cfg):
        return False
    folder, want = estimator_folder(root), dataclasses.asdict(cfg.zero_shot_cfg.estimator)
    ckpt = folder / CHECKPOINT
    if ckpt.is_file():
        had = torch.load(ckpt, weights_only=True).get("cfg")
        if isinstance(had, dict):  # estimators trained before tracking drives had none
            had = {"tracking_share": 0.0, **had}
        if had != want:
            raise ConfigError(
                f"{folder}: trained with another estimator config ({', '.join(changed_fields(had, want))}); "
                "delete it to train it again, or give this config its own --root"
            )
        return False
    for g in on_estimate(cfg):  # cells a deleted estimator left would mix two estimators in one table
        out = g.result(root, estimated=True)
        out.unlink(missing_ok=True)
        out.with_suffix(".csv").unlink(missing_ok=True)
    save_estimator(train_estimator(cfg.zero_shot_cfg.estimator), cfg.zero_shot_cfg.estimator, folder)
    return True


def distill_cfg(cfg: PipelineCfg, g: LeftOut) -> DistillCfg:
    """The distillation config of one left-out generalist: its embedding, seed and exclusion."""
    return replace(
        cfg.distill,
        embedding=g.kind,
        seed=g.seed,
        exclude=(g.robot,) if g.robot in cfg.rl_embodiments else (),
        embedding_noise=cfg.zero_shot_cfg.embedding_noise if g.kind == "physical" else 0.0,
    )


def _scenes(cfg: PipelineCfg) -> tuple[str, ...]:
    return cfg.zero_shot_cfg.scenes or tuple(cfg.eval.scenes)


def shared_folder(root: Path) -> Path:
    """The run folder of the residual policy shared by the bodies (``body_policy`` ``shared``)."""
    return _dir(root) / "rl" / SHARED_EMBODIMENT


def shared_result(root: Path, robot: str) -> Path:
    """The result file of the residual policy shared by the bodies, driving ``robot``."""
    return result_file(_dir(root) / "results", SHARED_EMBODIMENT, robot)


def _has_shared(cfg: PipelineCfg) -> bool:
    """Whether the stage trains a policy shared by its bodies (there are bodies, and that policy)."""
    return cfg.zero_shot_cfg.body_policy == "shared" and max(cfg.zero_shot_cfg.bodies) > 0


def _cells(cfg: PipelineCfg, root: Path) -> list[Cell]:
    scenes, trials = _scenes(cfg), cfg.zero_shot_cfg.trials
    cells = [Cell(g.folder(root), g.robot, g.result(root), scenes, trials=trials) for g in generalists(cfg)]
    cells += [
        Cell(
            g.folder(root),
            g.robot,
            g.result(root, True),
            scenes,
            trials=trials,
            estimator=estimator_folder(root),
        )
        for g in on_estimate(cfg)
    ]
    if _has_shared(cfg):
        shared = shared_folder(root)
        cells += [
            Cell(shared, r, shared_result(root, r), scenes, trials=trials) for r in left_out_robots(cfg)
        ]
    return cells


class _Clock:
    """Wall time of each part of the stage, printed and merged into ``zero_shot/timings.json``."""

    def __init__(self, path: Path):
        self.path, self.t0 = path, time.perf_counter()

    def lap(self, part: str, count: int, what: str) -> None:
        now = time.perf_counter()
        seconds, self.t0 = now - self.t0, now
        if count == 0:
            return
        print(f"zero_shot: {part}: {count} {what} in {seconds:.0f} s ({seconds / count:.1f} s each)")
        merge_json(self.path, {part: {"jobs": count, "seconds": round(seconds, 1)}})


def shared_rl_cfg(cfg: PipelineCfg, bodies: list[Path]) -> ResidualPPOCfg:
    """The config of the residual policy shared by ``bodies`` (``ZeroShotCfg.body_policy`` ``shared``).

    ``PipelineCfg.rl`` with ``shared_iterations``, shared by the bodies (``ResidualPPOCfg.shared_by``).
    """
    rl = replace(cfg.rl, iterations=cfg.zero_shot_cfg.shared_iterations)
    return rl.shared_by(tuple(str(b) for b in bodies))


def _check_body_policy(z: Path, policy: str) -> None:
    """Record the root's body policy, or refuse a run with another one (its data would mix in).

    A root from before the choice existed has no record: it drove its bodies with specialists
    if it has their run folders.
    """
    mark = z / "body_policy.txt"
    was = mark.read_text().strip() if mark.is_file() else None
    if was is None and (z / "rl").is_dir() and any(p.name != SHARED_EMBODIMENT for p in (z / "rl").iterdir()):
        was = "specialists"
    if was is not None and was != policy:
        raise ConfigError(
            f"{z}: this zero-shot stage was run with body_policy '{was}', not '{policy}': "
            f"pass --body-policy {was} to go on with it, or give '{policy}' its own --root"
        )
    z.mkdir(parents=True, exist_ok=True)
    mark.write_text(policy + "\n")


def _body_data_jobs(
    cfg: PipelineCfg, root: Path, bodies: list[Path], clock: _Clock, workers: Workers
) -> None:
    """Train what drives the bodies and record each body's dataset (whatever is missing)."""
    if not bodies:  # body counts of 0 only: nothing to drive (and no policy shared by none)
        return
    zs, z = cfg.zero_shot_cfg, _dir(root)
    episodes = cfg.record_specialists.episodes
    todo = [b for b in bodies if not recorded(z / "data" / f"{b.stem}.h5", episodes)]
    if zs.body_policy == "shared":
        rl, folder = shared_rl_cfg(cfg, bodies), shared_folder(root)
        check_resumable(folder, rl)  # trained on other bodies: refused, not recorded on these
        if todo and not trained_to(folder, rl.iterations):  # one job: in this process, on all its threads
            run_jobs(
                [Job("rl shared", train_residual, (root / "il", folder, rl))], Workers(), stage="zero_shot rl"
            )
            clock.lap("rl", 1, f"policy shared by {len(bodies)} bodies")
        drivers: dict[Path, tuple[Path, str | None]] = {b: (folder, str(b)) for b in todo}
    else:
        rl = replace(cfg.rl, iterations=zs.iterations or cfg.rl.iterations)
        jobs = [
            Job(
                f"rl {b.stem}",
                train_residual,
                (root / "il", z / "rl" / b.stem, replace(rl, embodiment=str(b))),
            )
            for b in bodies
            if not trained_to(z / "rl" / b.stem, rl.iterations)
        ]
        run_jobs(jobs, workers, stage="zero_shot rl")
        clock.lap("rl", len(jobs), "body specialist(s)")
        drivers = {b: (z / "rl" / b.stem, None) for b in todo}
    jobs = [
        Job(
            f"record {b.stem}",
            record_specialist,
            (run, z / "data" / f"{b.stem}.h5", cfg.record_specialists, None, robot),
        )
        for b, (run, robot) in drivers.items()
    ]
    run_jobs(jobs, workers, stage="zero_shot record")
    clock.lap("record", len(jobs), "body dataset(s)")


def run_zero_shot(cfg: PipelineCfg, root: Path, workers: Workers) -> None:
    """Train what drives the bodies, record them, distil and evaluate the left-out generalists."""
    if not cfg.zero_shot:
        return
    zs, z = cfg.zero_shot_cfg, _dir(root)
    _check_body_policy(z, zs.body_policy)
    bodies = body_files(cfg, root)
    clock = _Clock(z / "timings.json")
    _body_data_jobs(cfg, root, bodies, clock, workers)
    shipped = sorted((root / "data").glob("*.h5"))
    todo = generalists(cfg)
    for robot in left_out_robots(cfg):
        if 0 in zs.bodies and not any(g.robot == robot and g.n == 0 for g in todo):
            print(f"zero_shot: no generalist without {robot} on 0 bodies (no dataset would be left)")
    jobs = [
        Job(
            f"distill {g.robot} n{g.n} {g.kind}" + (f" seed {g.seed}" if g.seed else ""),
            distill_job,
            (
                shipped + [z / "data" / f"{b.stem}.h5" for b in bodies[: g.n]],
                g.folder(root),
                distill_cfg(cfg, g),
            ),
        )
        for g in todo
        if latest_checkpoint(g.folder(root)) is None
    ]
    run_jobs(jobs, workers, stage="zero_shot distill")
    clock.lap("distill", len(jobs), "generalist(s)")
    clock.lap("estimator", int(_estimator(cfg, root)), "body estimator")
    cells = [c for c in _cells(cfg, root) if not cell_done(c.out, c.scenes)]
    evaluate_cells(cells, cfg.eval, cfg.camera, workers, "zero_shot eval")
    clock.lap("eval", len(cells), "left-out cell(s)")  # with a shared body policy: its own cells too
    table = _write_report(cfg, root)
    print(table.read_text())
    print(f"zero-shot curve: {table.parent / 'curve.png'}")


def _write_report(cfg: PipelineCfg, root: Path) -> Path:
    todo, first = generalists(cfg), cfg.zero_shot_cfg.seeds[0]
    top = max(cfg.zero_shot_cfg.bodies)
    rows = [
        ZeroShotRow(
            robot,
            base=eval_path(root, "base", robot),
            specialist=eval_path(root, "specialist", robot) if robot in cfg.rl_embodiments else None,
            generalists={(g.kind, g.n): g.result(root) for g in todo if g.robot == robot and g.seed == first},
            seeds={
                kind: [g.result(root) for g in todo if g.robot == robot and g.n == top and g.kind == kind]
                for kind in EMBEDDINGS
            },
            shared=shared_result(root, robot) if _has_shared(cfg) else None,
            estimated=[g.result(root, True) for g in on_estimate(cfg) if g.robot == robot],
        )
        for robot in left_out_robots(cfg)
    ]
    return write_zero_shot_report(
        _dir(root), list(_scenes(cfg)), cfg.zero_shot_cfg.trials, list(cfg.zero_shot_cfg.bodies), rows
    )


def zero_shot_done(cfg: PipelineCfg, root: Path) -> bool:
    """Whether every left-out cell is evaluated and the table written (or the stage is off)."""
    if not cfg.zero_shot:
        return True
    return all(cell_done(c.out, c.scenes) for c in _cells(cfg, root)) and (_dir(root) / "table.md").is_file()


ZERO_SHOT = Stage("zero_shot", run_zero_shot, zero_shot_done, lambda r: [_dir(r)], lambda cfg: cfg.zero_shot)
"""The opt-in zero-shot stage (``PipelineCfg.zero_shot``)."""
