"""Evaluation cells: result files filled scene by scene."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from compass.eval.cells import Cell, cell_done, evaluate_cells
from compass.eval.config import EvalCfg
from tests.conftest import TINY_CAMERA


def test_evaluate_cells_adds_only_missing_scenes(tmp_path: Path, tiny_base_run: Path) -> None:
    cfg = EvalCfg(trials=2, num_envs=2, scenes=("office",), held_out_scenes=())
    camera = TINY_CAMERA  # the tiny base's camera
    out = tmp_path / "results" / "base_h1.json"
    evaluate_cells([Cell(tiny_base_run, "h1", out, tuple(cfg.all_scenes))], cfg, camera)
    first = json.loads(out.read_text())["results"]
    assert [r["scene"] for r in first] == ["office"]
    wider = replace(cfg, held_out_scenes=("hospital",))
    assert cell_done(out, cfg.all_scenes) and not cell_done(out, wider.all_scenes)
    evaluate_cells([Cell(tiny_base_run, "h1", out, tuple(wider.all_scenes))], wider, camera)
    merged = json.loads(out.read_text())["results"]
    assert [r["scene"] for r in merged] == ["office", "hospital"] and merged[0] == first[0]
    rows = out.with_suffix(".csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and sum(r.startswith("hospital,") for r in rows) == 2
