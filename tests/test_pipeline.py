from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from compass.cli import main
from compass.presets import get_preset


def test_quick_pipeline_killed_resumes_then_skips_then_forces(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import compass.pipeline as pipeline

    real = pipeline.train_residual

    def killed(base, out, cfg, **kw):
        # train one PPO iteration, then die mid-stage as a kill would
        real(base, out, replace(cfg, iterations=1), **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "train_residual", killed)
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path)]) == 2
    assert "interrupted" in capsys.readouterr().err
    monkeypatch.setattr(pipeline, "train_residual", real)
    # the killed in-process run resumes as jobs on 2 Ray workers (in-process without Ray)
    workers = ["--workers", "2"]
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path), *workers]) == 0
    out = capsys.readouterr().out
    for stage in ("demos", "il", "eval_base"):
        assert f"{stage}: done, skipping" in out
    assert "rl: running" in out
    root = tmp_path / "quick"
    cfg = get_preset("quick")
    for emb in cfg.eval.embodiments:
        report = json.loads((root / "results" / f"base_{emb}.json").read_text())
        assert f"| {emb} | base |" in out
        assert report["embodiment"] == emb and report["policy"] == "base"
        assert [r["scene"] for r in report["results"]] == [*cfg.eval.scenes, "hospital"]
        for r in report["results"]:
            assert r["trials"] == cfg.eval.trials
            assert {"sr", "wtt", "collision_rate", "fall_rate", "timeout_rate"} <= set(r)
    assert (root / "il" / "world_model.png").is_file()
    table = (root / "benchmark" / "table.md").read_text()
    assert "| h1 | residual RL specialist |" in table and "| carter | generalist (one-hot e) |" in table
    assert (root / "benchmark" / "sr.png").is_file() and (root / "benchmark" / "wtt.png").is_file()
    cells = json.loads((root / "benchmark" / "results.json").read_text())
    models = {c["model"] for c in cells}
    assert {"base", "specialist", "generalist-physical", "generalist-onehot"} <= models
    assert all({"model", "embodiment", "scene", "sr", "wtt"} <= set(c) for c in cells)
    assert (root / "results" / "base_h1.csv").read_text().startswith("scene,embodiment,trial,success")
    assert "hospital (held out)" in out and "hospital SR" in table
    assert "| h1 | residual RL specialist | " in table.split("line to the goal is clear")[1]
    for model, emb in cfg.videos:
        assert (root / "benchmark" / "videos" / f"{model}_{emb}.mp4").stat().st_size > 0
    timings = json.loads((root / "timings.json").read_text())
    assert {"demos", "il", "eval_base", "rl", "distill", "videos"} <= set(timings)
    assert all(v > 0 for v in timings.values()) and "pipeline: ran rl, " in out
    # a rerun skips every finished stage
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("done, skipping") == 10
    for kind in ("physical", "onehot"):
        for emb in cfg.eval.embodiments:
            g = json.loads((root / "results" / f"generalist-{kind}_{emb}.json").read_text())
            assert g["policy"] == f"generalist-{kind}"
            assert f"| {emb} | generalist-{kind} |" in out
    spec = json.loads((root / "results" / "specialist_h1.json").read_text())
    assert spec["policy"] == "specialist" and len(spec["results"]) == len(cfg.eval.scenes) + 1
    assert "| h1 | specialist |" in out
    # --force redoes that stage only (and what follows it)
    before = (root / "il" / "latest").read_text()
    assert (
        main(["pipeline", "--preset", "quick", "--root", str(tmp_path), "--force", "eval_base", *workers])
        == 0
    )
    out = capsys.readouterr().out
    assert "eval_base: running" in out and "il: done, skipping" in out
    assert "rl: done, skipping" in out and "eval_specialists: done, skipping" in out
    assert (root / "il" / "latest").read_text() == before

    # compass benchmark reuses the evaluated cells and writes the report elsewhere
    report_dir = tmp_path / "report"
    assert main(["benchmark", "--preset", "quick", "--runs", str(root), "--out", str(report_dir)]) == 0
    out = capsys.readouterr().out
    assert "benchmark: eval" not in out  # every cell was there already
    assert (report_dir / "table.md").read_text() == (root / "benchmark" / "table.md").read_text()
    assert (report_dir / "base_h1.csv").is_file() and list((report_dir / "videos").glob("*.mp4"))
    # the ablations stage (opt-in) trains and evaluates the Table 2-3 variants
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path), "--ablations", *workers]) == 0
    out = capsys.readouterr().out
    assert "ablations: running" in out and out.count("done, skipping") == 9
    table = (root / "ablations" / "table.md").read_text()
    for label in (
        "curriculum",
        "depth critic",
        "warehouse only",
        "MSE on the mean",
        "successful episodes only",
    ):
        assert label in table
    assert "–" not in table.split("### Distillation")[0].split("\n", 4)[-1]  # every RL cell measured
    rl_cfg = json.loads(
        (root / "ablations" / "rl_warehouse_only" / "checkpoints" / "step_0000003" / "meta.json").read_text()
    )
    assert rl_cfg["config"]["scene"] == "warehouse_mix"


def test_evaluate_cell_adds_only_missing_scenes(tmp_path: Path, tiny_base_run: Path) -> None:
    from compass.pipeline import cell_done, evaluate_cell
    from compass.sim.camera import CameraCfg
    from tests.conftest import TINY

    il = tiny_base_run
    base = get_preset("quick")
    cfg = replace(
        base,
        il=replace(base.il, model=TINY),
        eval=replace(base.eval, trials=2, num_envs=2, scenes=("office",), held_out_scenes=()),
    )
    assert CameraCfg(cfg.il.model.image_height, cfg.il.model.image_width) == CameraCfg(32, 48)
    out = tmp_path / "results" / "base_h1.json"
    evaluate_cell(cfg, il, "h1", out)
    first = json.loads(out.read_text())["results"]
    assert [r["scene"] for r in first] == ["office"]
    wider = replace(cfg, eval=replace(cfg.eval, held_out_scenes=("hospital",)))
    assert cell_done(cfg, out) and not cell_done(wider, out)
    evaluate_cell(wider, il, "h1", out)
    merged = json.loads(out.read_text())["results"]
    assert [r["scene"] for r in merged] == ["office", "hospital"] and merged[0] == first[0]
    rows = out.with_suffix(".csv").read_text().splitlines()
    assert len(rows) == 1 + 4 and sum(r.startswith("hospital,") for r in rows) == 2
