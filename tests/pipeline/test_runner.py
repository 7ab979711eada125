"""``compass.pipeline.runner``: what ``last_run.json`` says when a stage fails, with fake stages."""

from __future__ import annotations

import json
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
