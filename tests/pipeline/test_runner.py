"""``compass.pipeline.runner``: what ``last_run.json`` says when a stage fails, with fake stages."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

import compass.pipeline.runner as runner
from compass.pipeline.stages import Stage
from compass.presets import get_preset


def test_last_run_names_the_stage_that_failed_and_stops_there(tmp_path: Path, monkeypatch) -> None:
    ran: list[str] = []

    def ok(cfg, root, workers):
        ran.append("one")

    def broken(cfg, root, workers):
        raise ValueError("no such robot 'robo'")

    def never(cfg, root, workers):
        raise AssertionError("a stage after the failed one ran")

    stages = (
        Stage("done_before", never, lambda cfg, root: True, lambda r: []),
        Stage("one", ok, lambda cfg, root: False, lambda r: []),
        Stage("two", broken, lambda cfg, root: False, lambda r: []),
        Stage("three", never, lambda cfg, root: False, lambda r: []),
        Stage("opt_in", never, lambda cfg, root: True, lambda r: [], lambda cfg: False),
    )
    monkeypatch.setattr(runner, "STAGES", stages)
    (tmp_path / "last_run.json").write_text('{"stages": {"stale": "ran"}}')  # a previous call's
    with pytest.raises(ValueError, match="no such robot"):
        runner.run_pipeline(get_preset("quick"), tmp_path)
    assert ran == ["one"]
    states = json.loads((tmp_path / "last_run.json").read_text())["stages"]
    assert states == {"done_before": "skipped", "one": "ran", "two": "failed"}
    assert json.loads((tmp_path / "timings.json").read_text()).keys() == {"one"}


def test_a_changed_config_is_named_before_finished_stages_are_skipped(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.setattr(runner, "STAGES", (Stage("done_before", None, lambda cfg, root: True, lambda r: []),))
    monkeypatch.setattr(runner, "write_summary", lambda *a: tmp_path / "summary.md")
    monkeypatch.setattr(runner, "write_benchmark", lambda *a: tmp_path / "benchmark" / "table.md")
    (tmp_path / "summary.md").write_text("")
    cfg = get_preset("quick")
    runner.run_pipeline(cfg, tmp_path)
    assert "differs" not in capsys.readouterr().out  # first call: nothing to compare with
    changed = replace(cfg, rl=replace(cfg.rl, entropy_coef=0.0))
    runner.run_pipeline(changed, tmp_path)
    out = capsys.readouterr().out
    assert "rl.entropy_coef: 0.01 -> 0.0" in out and "--force STAGE" in out
    runner.run_pipeline(changed, tmp_path)
    assert "differs" not in capsys.readouterr().out  # the file now holds the new config


def test_the_recorded_commit_says_when_the_code_that_ran_was_not_committed(tmp_path):
    import subprocess

    from compass.pipeline.runner import source_commit

    assert source_commit(tmp_path) == "unknown"  # not a git checkout
    git = ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    (tmp_path / "a.py").write_text("x = 1\n")
    subprocess.run([*git, "add", "a.py"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "a"], check=True)
    clean = source_commit(tmp_path)
    assert clean and "+" not in clean and clean != "unknown"
    (tmp_path / "new.py").write_text("")  # untracked files are not the code that ran
    assert source_commit(tmp_path) == clean
    (tmp_path / "a.py").write_text("x = 2\n")
    assert source_commit(tmp_path) == f"{clean}+dirty"
