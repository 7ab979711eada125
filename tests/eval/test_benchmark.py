"""``compass.eval.benchmark``: the report written from small hand-made evaluation results."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from compass.eval.benchmark import collect, route_split_markdown, table_markdown, write_benchmark

SCENES = ["office", "warehouse"]


def _cell(scene: str, trials: int, sr: float, wtt: float | None, **split: float | None) -> dict[str, Any]:
    return {"scene": scene, "trials": trials, "sr": sr, "wtt": wtt, **split}


def _report(folder: Path, model: str, embodiment: str, cells: list[dict[str, Any]]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    report = {"policy": model, "embodiment": embodiment, "results": cells}
    (folder / f"{model}_{embodiment}.json").write_text(json.dumps(report))


@pytest.fixture
def results(tmp_path: Path) -> Path:
    """h1: base on both scenes with the straight-line split; specialist on office only.
    carter: a one-hot generalist that never succeeds (no WTT)."""
    folder = tmp_path / "results"
    # office: 4 trials, 2 with a blocked line (1 of them won), both clear ones won -> SR 3/4
    # warehouse: 6 trials, 2 blocked (none won), 4 clear (1 won) -> SR 1/6
    _report(folder, "base", "h1", [
        _cell("office", 4, 0.75, 123.4, route_blocked_rate=0.5, sr_route_clear=1.0, sr_route_blocked=0.5),
        _cell("warehouse", 6, 1 / 6, 2000.0, route_blocked_rate=1 / 3, sr_route_clear=0.25,
              sr_route_blocked=0.0),
    ])  # fmt: skip
    _report(folder, "specialist", "h1", [_cell("office", 4, 1.0, 80.6)])
    _report(
        folder,
        "generalist-onehot",
        "carter",
        [_cell("office", 4, 0.0, None), _cell("warehouse", 4, 0.0, None)],
    )
    (folder / "timings_x.json").write_text(json.dumps({"rl": 3.0}))  # no "results": not a report
    return folder


def test_collect_flattens_every_report_into_cells_named_by_model(results):
    cells = collect(results)
    assert [(c["model"], c["embodiment"], c["scene"]) for c in cells] == [
        ("base", "h1", "office"),
        ("base", "h1", "warehouse"),
        ("generalist-onehot", "carter", "office"),
        ("generalist-onehot", "carter", "warehouse"),
        ("specialist", "h1", "office"),
    ]  # files in name order, scenes in report order
    assert cells[0]["sr"] == 0.75 and cells[0]["route_blocked_rate"] == 0.5


def test_the_table_has_a_row_per_robot_and_model_in_the_papers_order(results):
    table = table_markdown(collect(results), SCENES, ["h1", "carter"]).splitlines()
    assert table[0] == "| robot | model | office SR | office WTT | warehouse SR | warehouse WTT |"
    assert table[2:] == [
        "| h1 | X-Mobility-style base | 75.0 | 123 | 16.7 | 2000 |",
        "| h1 | residual RL specialist | 100.0 | 81 | – | – |",  # no warehouse cell
        "| carter | generalist (one-hot e) | 0.0 | – | 0.0 | – |",  # no success, no WTT
    ]


def test_the_route_split_pools_trials_over_scenes(results):
    # h1 base: 10 trials, 2 + 2 = 4 with a blocked line (40 %); clear: 2 * 1.0 + 4 * 0.25 = 3 won
    # of 6 (50.0 %); blocked: 2 * 0.5 + 2 * 0.0 = 1 won of 4 (25.0 %). Cells without the split
    # (the specialist, the generalist) get no row.
    split = route_split_markdown(collect(results), SCENES, ["h1", "carter"], "route").splitlines()
    assert split[2:] == ["| h1 | X-Mobility-style base | 40 % | 50.0 | 25.0 |"]
    assert route_split_markdown(collect(results), SCENES, ["h1"], "map") == ""  # no map split here


def test_write_benchmark_writes_the_table_results_json_and_plots(results, tmp_path):
    out = tmp_path / "report"
    table = write_benchmark(results, out, SCENES, ["h1", "carter"])
    assert table == out / "table.md"
    assert json.loads((out / "results.json").read_text()) == collect(results)
    text = table.read_text()
    assert "| h1 | X-Mobility-style base | 75.0 | 123 | 16.7 | 2000 |" in text
    assert "| h1 | X-Mobility-style base | 40 % | 50.0 | 25.0 |" in text
    assert "straight line to the goal as the route" not in text  # no results/straight
    assert (out / "sr.png").stat().st_size > 0 and (out / "wtt.png").stat().st_size > 0
    assert not (out / "straight").exists()


def test_a_run_before_its_first_evaluation_gets_an_empty_table_and_no_plots(tmp_path):
    (tmp_path / "results").mkdir()
    table = write_benchmark(tmp_path / "results", tmp_path / "out", SCENES, ["h1"])
    assert table.is_file() and "| h1 |" not in table.read_text()
    assert not (tmp_path / "out" / "sr.png").exists()


def test_the_straight_route_task_gets_its_own_section_cells_and_plots(results, tmp_path):
    _report(results / "straight", "base", "h1", [_cell("office", 8, 0.125, 640.0)])
    out = tmp_path / "report"
    write_benchmark(results, out, SCENES, ["h1", "carter"], straight_scenes=["office"])
    cells = json.loads((out / "results.json").read_text())
    straight = [c for c in cells if c.get("task") == "straight"]
    assert len(cells) == 6 and straight == [{**_cell("office", 8, 0.125, 640.0), "model": "base",
                                             "embodiment": "h1", "task": "straight"}]  # fmt: skip
    default, paper = (out / "table.md").read_text().split("## The paper's task")
    assert "| h1 | X-Mobility-style base | 12.5 | 640 |" in paper
    assert "12.5" not in default and "| office SR | office WTT |" in paper.splitlines()[2]
    assert (out / "straight" / "sr.png").is_file() and (out / "straight" / "wtt.png").is_file()


def test_the_summary_has_a_row_per_result_file_with_sr_wtt_and_the_mean_over_main_families(results, tmp_path):
    from compass.eval.benchmark import write_summary
    from compass.eval.config import EvalCfg

    cfg = EvalCfg(trials=4, scenes=("office",), held_out_scenes=("warehouse",), embodiments=("h1", "carter"),
                  straight_trials=0)  # fmt: skip
    text = write_summary(results, tmp_path / "summary.md", "quick", cfg).read_text()
    rows = [line for line in text.splitlines() if line.startswith("| h1 ") or line.startswith("| carter ")]
    assert (
        len(rows) == 3
    )  # one per result file of a listed robot    # h1 base: office 75 % (WTT 123), held-out warehouse 16.7 % beside, not in, the mean
    assert rows[0] == "| h1 | base | 75.0 / 123 | 16.7 / 2000 | 75.0 |"
    assert rows[1] == "| h1 | specialist | 100.0 / 81 | – | 100.0 |"  # no warehouse cell
    assert rows[2].startswith("| carter | generalist-onehot | 0.0 / – |")  # never succeeded: no WTT
    assert "straight-route" not in text  # skipped with straight_trials=0
    # the title names the cells' route kind (these cells name none: the fixed map route of older files)
    assert "default task: the route the fixed map route" in text.splitlines()[0]
    _report(results, "base", "spot", [{**_cell("office", 4, 1.0, 100.0), "route": "replanned"}])
    text = write_summary(results, tmp_path / "summary.md", "quick", cfg).read_text()
    assert "replanned on the stale map plus what the robot sensed" in text.splitlines()[0]


def test_the_ablation_table_reads_each_variants_file_and_dashes_a_missing_one(results, tmp_path):
    from compass.eval.benchmark import write_ablation_table

    base, spec = results / "base_h1.json", results / "specialist_h1.json"
    out = write_ablation_table(
        tmp_path / "ablations" / "table.md", SCENES, 4, "h1",
        [("default", base), ("curriculum", spec), ("depth critic", tmp_path / "none.json")],
        [("KL, all data", {"h1": base}), ("MSE on the mean", {"h1": spec})],
    )  # fmt: skip
    lines = out.read_text().splitlines()
    assert "| default | 75.0 | 16.7 | 45.8 |" in lines  # mean of 3/4 and 1/6
    assert "| curriculum | 100.0 | – | 100.0 |" in lines  # its one family
    assert "| depth critic | – | – | – |" in lines  # not run: dashes, not zeros
    assert "| KL, all data | 45.8 | 45.8 |" in lines and "| MSE on the mean | 100.0 | 100.0 |" in lines


def test_paired_differences_pair_trials_by_scene_and_number(tmp_path):
    import csv

    from compass.eval.benchmark import paired_difference, pooled_difference

    def trials(path, outcomes):
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["scene", "trial", "success"])
            w.writeheader()
            w.writerows({"scene": "office", "trial": k, "success": o} for k, o in enumerate(outcomes))

    def cell(path, **fields):
        path.write_text(json.dumps({"results": [{"scene": "office", **fields}]}))

    trials(tmp_path / "a.csv", [True, False, False, True])
    trials(tmp_path / "b.csv", [True, True, True, True])
    cell(tmp_path / "a.json", task_draw="per-env-streams")
    cell(tmp_path / "b.json", causes={})  # written before task_draw, after per-env streams
    pd = paired_difference(tmp_path / "a.csv", tmp_path / "b.csv", ["office"])
    assert pd is not None and pd.trials == 4 and pd.changed == 2
    assert pd.diff == pytest.approx(0.5) and pd.se == pytest.approx((1 / 3) ** 0.5 / 2)
    assert paired_difference(tmp_path / "a.csv", tmp_path / "b.csv", ["combined"]) is None
    trials(tmp_path / "c.csv", [False, False, False, False])  # a second pair, pooled with the first
    cell(tmp_path / "c.json", task_draw="per-env-streams")
    pooled = pooled_difference(
        [(tmp_path / "a.csv", tmp_path / "b.csv"), (tmp_path / "a.csv", tmp_path / "c.csv")], ["office"]
    )
    assert (
        pooled is not None
        and pooled.trials == 8
        and pooled.changed == 4
        and pooled.diff == pytest.approx(0.0)
    )
    cell(tmp_path / "b.json")  # older: its trial k is another task than a's
    assert paired_difference(tmp_path / "a.csv", tmp_path / "b.csv", ["office"]) is None


def test_paired_differences_split_by_whether_the_map_route_is_blocked(tmp_path):
    import csv

    from compass.eval.benchmark import paired_difference

    def trials(path, outcomes, blocked=(False, True, False, True)):
        fields = (
            ["scene", "trial", "success", "map_blocked"]
            if blocked is not None
            else ["scene", "trial", "success"]
        )
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            for k, o in enumerate(outcomes):
                row = {"scene": "office", "trial": k, "success": o}
                if blocked is not None:
                    row["map_blocked"] = blocked[k]
                w.writerow(row)
        path.with_suffix(".json").write_text(
            json.dumps({"results": [{"scene": "office", "task_draw": "per-env-streams"}]})
        )

    trials(tmp_path / "a.csv", [True, False, True, False])
    trials(tmp_path / "b.csv", [True, True, False, True])
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    blocked = paired_difference(a, b, ["office"], "blocked")
    clear = paired_difference(a, b, ["office"], "clear")
    assert blocked is not None and blocked.trials == 2 and blocked.diff == pytest.approx(1.0)
    assert clear is not None and clear.trials == 2 and clear.diff == pytest.approx(-0.5)
    assert paired_difference(a, b, ["office"]).trials == 4
    with pytest.raises(ValueError, match="unknown split 'half'"):
        paired_difference(a, b, ["office"], "half")
    trials(tmp_path / "old.csv", [True, True, True, True], blocked=None)
    with pytest.raises(ValueError, match="no map_blocked column"):
        paired_difference(tmp_path / "old.csv", b, ["office"], "clear")
    assert paired_difference(tmp_path / "old.csv", b, ["office"]).trials == 4  # older files still pair

    from compass.eval.benchmark import paired_markdown

    results = tmp_path / "results"
    results.mkdir()
    trials(results / "follower_h1.csv", [True, False, True, False])
    trials(results / "specialist_h1.csv", [True, True, False, True])
    row = paired_markdown(results, ["office"], ["h1"], "blocked").splitlines()[-1]
    assert row.startswith("| h1 | +100.0 ± 0.0 (2) |"), row  # specialist − follower, blocked tasks only
    trials(results / "specialist_h1.csv", [True, True, False, True], blocked=None)
    assert paired_markdown(results, ["office"], ["h1"], "blocked") == ""  # no split for older files


def test_the_table_names_every_failure_cause_and_older_cells_as_unknown(tmp_path):
    results = tmp_path / "results"
    causes = {"collision_unmapped": 0.25, "stalled": 0.125}
    _report(results, "specialist", "h1", [_cell("office", 8, 0.625, 300.0, causes=causes)])
    _report(results, "base", "h1", [_cell("office", 8, 0.5, 400.0)])  # a cell from before causes
    table = write_benchmark(results, tmp_path / "out", ["office"], ["h1"]).read_text()
    rows = {
        line.split(" | ")[1]: line
        for line in table.splitlines()
        if line.startswith("| h1 |") and "office |" in line
    }
    spec = rows["residual RL specialist"].split(" | ")
    assert spec[3:6] == ["", "25", ""] and spec[7] == "12"  # collision unmapped, stalled (% of trials)
    assert rows["X-Mobility-style base"].rstrip(" |").endswith("50")  # unknown: every failure


def test_the_default_tasks_title_says_whether_the_cells_drove_behind_the_collision_check():
    from compass.eval.benchmark import _check_title

    assert (
        _check_title([{"collision_check": True}, {"collision_check": True}]) == ", behind the collision check"
    )
    assert _check_title([{"collision_check": False}, {}]) == ""  # older results: no check recorded
    assert "some cells" in _check_title([{"collision_check": True}, {"collision_check": False}])
