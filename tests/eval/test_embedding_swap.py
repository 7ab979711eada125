"""``benchmarks/embedding_swap.py``: a generalist driven on another robot's embedding."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from compass.eval.cells import eval_scene_job
from compass.policies.closed_loop import policy_setup
from compass.presets import get_preset

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "embedding_swap.py"


def swap(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_its_own_embedding_gives_the_cells_trials(tiny_generalist_run, tmp_path):
    """Fed its own embedding, the script's trials are the evaluation cell's, trial by trial."""
    cfg = get_preset("quick")
    out = tmp_path / "h1_as_h1.json"
    run = swap(str(tiny_generalist_run), "--robot", "h1", "--embedding-of", "h1", "--preset", "quick",
               "--trials", "2", "--threads", "1", "--out", str(out))  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["robot"] == "h1" and report["embedding_of"] == "h1"
    with out.with_suffix(".csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(cfg.eval.scenes)
    scene = cfg.eval.scenes[0]
    camera = policy_setup(str(tiny_generalist_run))[2]
    job = eval_scene_job(cfg.eval, camera, tiny_generalist_run, "h1", scene, None, 2)
    own = [(str(r["trial"]), str(r["success"])) for r in job["records"]]
    assert own == [(r["trial"], r["success"]) for r in rows if r["scene"] == scene]
    assert "all embedding of h1" in json.loads(out.read_text())["policy"]


def test_an_unknown_field_is_refused_in_one_line(tiny_generalist_run, tmp_path, monkeypatch, capsys):
    spec = importlib.util.spec_from_file_location("embedding_swap", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    argv = [str(tiny_generalist_run), "--robot", "h1", "--embedding-of", "carter", "--fields", "mass"]
    monkeypatch.setattr(sys, "argv", ["embedding_swap.py", *argv, "--out", str(tmp_path / "x.json")])
    with pytest.raises(SystemExit) as exit_:
        module.main()
    assert exit_.value.code == 2
    assert "unknown feature mass" in capsys.readouterr().err.strip().splitlines()[-1]
    assert not (tmp_path / "x.json").exists()
