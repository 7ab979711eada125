"""``compass report``: a run's results table written between the markers of the docs and README."""

import json

import pytest

from compass.cli import main
from compass.config import ConfigError
from compass.eval.config import EvalCfg
from compass.eval.report import BEGIN, END, write_report

SCENES = ("office", "combined")


def _result(folder, model, robot, sr, wtt=100.0):
    folder.mkdir(parents=True, exist_ok=True)
    rows = [{"scene": s, "trials": 100, "sr": sr, "wtt": wtt} for s in SCENES]
    (folder / f"{model}_{robot}.json").write_text(
        json.dumps({"policy": model, "embodiment": robot, "results": rows})
    )


def test_the_report_rewrites_only_the_marked_block_of_each_file(tmp_path):
    run = tmp_path / "run"
    _result(run / "results", "base", "h1", 0.5, 200.0)
    _result(run / "results", "specialist", "h1", 0.8, 150.0)
    _result(run / "results", "follower", "h1", 0.6)
    _result(run / "results" / "planned", "specialist", "h1", 0.7)
    (run / "run_info.json").write_text(
        json.dumps({"preset": "standard", "commit": "abc1234", "machine": "2 cores, X"})
    )
    page, readme = tmp_path / "results.md", tmp_path / "README.md"
    for f in (page, readme):
        f.write_text(f"# {f.name}\nbefore\n{BEGIN}\nold table\n{END}\nafter\n")
    cfg = EvalCfg(scenes=SCENES, comparison_routes=("planned",))
    block = write_report(run, cfg, ["h1"], [page], short=(readme,))
    for f in (page, readme):
        text = f.read_text()
        assert (
            "old table" not in text and text.startswith(f"# {f.name}\nbefore\n") and text.endswith("after\n")
        )
    assert block in page.read_text() and "fixed map route" not in readme.read_text()  # the README: one table
    assert "commit `abc1234`" in block
    assert "Not evaluated in this run: teacher, generalist (phys. e)" in block  # no result file of theirs
    row = next(line for line in block.splitlines() if line.startswith("| h1 |"))
    assert "+20.0" in row and "60 %" in row and "-25 %" in row  # over the follower, failures removed, WTT
    assert "fixed map route" in block  # the comparison task's table
    assert "zero-shot" not in block  # the run has no zero-shot stage


def test_the_zero_shot_table_and_curve_go_to_the_docs_page_not_the_readme(tmp_path):
    from compass.eval.report import ZERO_SHOT_CURVE

    run = tmp_path / "run"
    _result(run / "results", "base", "h1", 0.5)
    (run / "zero_shot").mkdir(parents=True)
    (run / "zero_shot" / "table.md").write_text(
        "### Zero-shot generalists\n\n| robot | base |\n| h1 | 50.0 |\n"
    )
    (run / "zero_shot" / "curve.png").write_bytes(b"png bytes")
    (run / "run_info.json").write_text(json.dumps({"stage_commits": {"zero_shot": "def5678"}}))
    docs = tmp_path / "docs"
    docs.mkdir()
    page, readme = docs / "results.md", tmp_path / "README.md"
    for f in (page, readme):
        f.write_text(f"{BEGIN}\n{END}\n")
    write_report(run, EvalCfg(scenes=SCENES), ["h1"], [page], short=(readme,))
    text = page.read_text()
    assert "| h1 | 50.0 |" in text and "commit `def5678`" in text
    assert f"]({ZERO_SHOT_CURVE.as_posix()})" in text
    assert (docs / ZERO_SHOT_CURVE).read_bytes() == b"png bytes"
    assert "Zero-shot" not in readme.read_text()


def test_a_file_without_markers_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys):
    run = tmp_path / "run"
    _result(run / "results", "base", "h1", 0.5)
    good, bad = tmp_path / "good.md", tmp_path / "bad.md"
    good.write_text(f"{BEGIN}\nx\n{END}\n")
    bad.write_text("no markers\n")
    with pytest.raises(ConfigError, match="needs one"):
        write_report(run, EvalCfg(scenes=SCENES), ["h1"], [good, bad])
    assert good.read_text() == f"{BEGIN}\nx\n{END}\n"
    assert main(["report", str(tmp_path / "missing"), "--out", str(good)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no results/ folder" in err and "\n" not in err
