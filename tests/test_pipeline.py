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
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path)]) == 0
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
        assert [r["scene"] for r in report["results"]] == list(cfg.eval.scenes)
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
    assert "Not yet available" in out
    # a rerun skips every finished stage
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("done, skipping") == 8
    for kind in ("physical", "onehot"):
        for emb in cfg.eval.embodiments:
            g = json.loads((root / "results" / f"generalist-{kind}_{emb}.json").read_text())
            assert g["policy"] == f"generalist-{kind}"
            assert f"| {emb} | generalist-{kind} |" in out
    spec = json.loads((root / "results" / "specialist_h1.json").read_text())
    assert spec["policy"] == "specialist" and len(spec["results"]) == len(cfg.eval.scenes)
    assert "| h1 | specialist |" in out
    # --force redoes that stage only (and what follows it)
    before = (root / "il" / "latest").read_text()
    assert main(["pipeline", "--preset", "quick", "--root", str(tmp_path), "--force", "eval_base"]) == 0
    out = capsys.readouterr().out
    assert "eval_base: running" in out and "il: done, skipping" in out
    assert "rl: done, skipping" in out and "eval_specialists: done, skipping" in out
    assert (root / "il" / "latest").read_text() == before
