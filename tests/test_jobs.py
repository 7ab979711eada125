"""compass.jobs: independent jobs in-process or as Ray tasks, and the pipeline's use of them."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import pytest

from compass.config import ConfigError
from compass.jobs import Job, Workers, ray_installed, resolve, run_jobs
from tests.conftest import TINY, TINY_CAMERA

needs_ray = pytest.mark.skipif(not ray_installed(), reason="Ray not installed (pip install -e '.[ray]')")


def square(x: int) -> int:
    return x * x


def task_name() -> str:
    import ray

    return str(ray.get_runtime_context().get_task_name())


def threads_seen() -> tuple[int, int]:
    import numba
    import torch

    return torch.get_num_threads(), numba.get_num_threads()


def refuse(name: str) -> None:
    raise ConfigError(f"{name}: no such robot")


def die_once(marker: str) -> str:
    """Kill this worker process the first time (as an OOM kill would), succeed when rerun."""
    path = Path(marker)
    if not path.exists():
        path.write_text("died")
        os._exit(1)
    return path.read_text()


def die_always() -> None:
    os._exit(1)


def test_serial_jobs_run_in_order_and_report_each_result() -> None:
    seen: list[tuple[str, int]] = []
    jobs = [Job(f"sq {i}", square, (i,)) for i in range(4)]
    assert run_jobs(jobs, Workers(1), on_result=lambda j, r: seen.append((j.label, r))) == [0, 1, 4, 9]
    assert seen == [("sq 0", 0), ("sq 1", 1), ("sq 2", 4), ("sq 3", 9)]


def test_workers_refuse_bad_counts_and_share_threads() -> None:
    with pytest.raises(ValueError, match="--workers"):
        Workers(0)
    with pytest.raises(ValueError, match="threads"):
        Workers(2, threads=0)
    assert Workers(2, threads=3).job_threads() == 3
    assert Workers(64).job_threads() == 1  # never below one thread
    assert not Workers(1).parallel and Workers(2).parallel and Workers(1, address="ray://x:1").parallel


def test_without_ray_the_jobs_run_in_process(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setattr("compass.jobs.ray_installed", lambda: False)
    assert resolve(Workers(4)) == Workers(1)
    assert "Ray is not installed" in capsys.readouterr().out
    assert run_jobs([Job("sq", square, (3,))], Workers(4)) == [9]


@needs_ray
def test_ray_jobs_return_in_job_order_with_their_thread_count(tmp_path: Path) -> None:
    # Ray workers import this module's functions (tests.test_jobs): conftest puts the
    # repository root on their path, and keeps one Ray instance for the session
    out = run_jobs([Job(f"sq {i}", square, (i,)) for i in range(5)], Workers(2, threads=1))
    assert out == [0, 1, 4, 9, 16]
    assert run_jobs([Job("threads", threads_seen)], Workers(2, threads=1)) == [(1, 1)]
    # a task is named after its job: the worker's log lines start "(rl h1 pid=...)"
    assert run_jobs([Job("rl h1", task_name)], Workers(2, threads=1)) == ["rl h1"]
    with pytest.raises(ConfigError, match="no such robot"):  # the job's own error, one line
        run_jobs([Job("bad", refuse, ("robo",)), Job("sq", square, (2,))], Workers(2, threads=1))
    marker = tmp_path / "marker"
    assert run_jobs([Job("dies", die_once, (str(marker),))], Workers(2, threads=1)) == ["died"]
    with pytest.raises(RuntimeError, match="job 'doomed' was lost .*rerun the same command"):
        run_jobs([Job("doomed", die_always)], Workers(2, threads=1))


@needs_ray
def test_parallel_evaluation_writes_what_the_serial_one_writes(tmp_path: Path, tiny_base_run: Path) -> None:
    """Two scenes x two robots on 2 Ray workers, 1 thread each == the same jobs in-process."""
    from compass import threads
    from compass.eval.cells import Cell, evaluate_cells
    from compass.presets import get_preset

    il = tiny_base_run
    base = get_preset("quick")
    cfg = replace(
        base,
        il=replace(base.il, model=TINY),
        eval=replace(base.eval, trials=3, num_envs=2, scenes=("office", "warehouse_single_rack")),
    )
    scenes = ("office", "warehouse_single_rack")
    files = {}
    before = threads.pool_threads()
    try:
        for name, workers in (("serial", Workers(1)), ("ray", Workers(2, threads=1))):
            if name == "serial":
                threads.configure(1)
            cells = [Cell(il, emb, tmp_path / name / f"base_{emb}.json", scenes) for emb in ("carter", "h1")]
            evaluate_cells(cells, cfg.eval, TINY_CAMERA, workers)
            files[name] = {c.out.name: c.out.read_text() for c in cells}
            files[name] |= {
                c.out.with_suffix(".csv").name: c.out.with_suffix(".csv").read_text() for c in cells
            }
    finally:
        threads.configure(before)
    assert files["serial"] == files["ray"]
    report = json.loads(files["ray"]["base_h1.json"])
    assert [r["scene"] for r in report["results"]] == list(scenes)
    rows = files["ray"]["base_h1.csv"].splitlines()[1:]  # a row per trial: 3 per scene
    assert [r.split(",")[0] for r in rows] == ["office"] * 3 + ["warehouse_single_rack"] * 3
