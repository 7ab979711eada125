"""``compass.eval.zero_shot``: the left-out generalists' table, goals and curve, from result files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from compass.eval.benchmark import mean_sr_se
from compass.eval.zero_shot import ZeroShotRow, seed_mean, write_zero_shot_report

SCENES = ["a", "b"]


def _result(path: Path, srs: list[float], trials: int = 100) -> Path:
    results = [{"scene": s, "sr": sr, "trials": trials} for s, sr in zip(SCENES, srs, strict=True)]
    path.write_text(json.dumps({"policy": "x", "embodiment": "r", "results": results}))
    return path


def test_mean_sr_and_its_standard_error_by_hand(tmp_path):
    v = mean_sr_se(_result(tmp_path / "r.json", [0.5, 0.9]), SCENES)
    assert v is not None
    assert v.sr == pytest.approx(0.7)
    assert v.se == pytest.approx(math.sqrt(0.25 / 100 + 0.09 / 100) / 2)  # sqrt(sum p(1-p)/n) / F
    assert str(v) == "70.0 ± 2.9"
    assert mean_sr_se(tmp_path / "missing.json", SCENES) is None
    assert mean_sr_se(_result(tmp_path / "one.json", [0.5, 0.5]), [*SCENES, "c"]) is None  # a family missing


def test_the_report_checks_each_goal_and_draws_the_curve(tmp_path):
    r = lambda name, a, b: _result(tmp_path / f"{name}.json", [a, b])  # noqa: E731
    rows = [
        ZeroShotRow(  # +20 over its base, 0.95 of its specialist: both goals met
            "good",
            base=r("good_base", 0.4, 0.6),
            specialist=r("good_spec", 0.8, 0.8),
            generalists={
                ("physical", 0): r("g0", 0.5, 0.5),
                ("physical", 4): r("g4", 0.76, 0.76),
                ("onehot", 0): r("o0", 0.5, 0.5),
                ("onehot", 4): r("o4", 0.6, 0.6),
            },
        ),
        ZeroShotRow(  # 10 points under its base: more than one SE below, goals missed
            "bad",
            base=r("bad_base", 0.6, 0.6),
            specialist=None,
            generalists={("physical", 4): r("b4", 0.5, 0.5), ("onehot", 4): r("bo4", 0.5, 0.5)},
        ),
    ]
    table = write_zero_shot_report(tmp_path / "out", SCENES, 100, [0, 4], rows).read_text()
    assert "| good | 50.0 ± 3.5 | 80.0 ± 2.8 | 50.0 ± 3.5 | 76.0 ± 3.0 | 50.0 ± 3.5 | 60.0 ± 3.5 |" in table
    assert "| bad | 60.0 ± 3.5 | – | – | 50.0 ± 3.5 | – | 50.0 ± 3.5 |" in table
    goal_rows = [
        line for line in table.splitlines() if line.startswith("| good | +") or line.startswith("| bad | -")
    ]
    assert goal_rows == [  # 26 of its base's 50 failure points removed (52 %), 0.95 of its specialist
        "| good | +26.0 | 52 % | met | 0.95 | met | no |",
        "| bad | -10.0 | -25 % | missed | – | – | yes |",
    ]
    se = (
        math.sqrt(sum(2 * p * (1 - p) / 100 / 4 for p in (0.76, 0.6, 0.5, 0.5))) / 2
    )  # four files' SE², /2 robots
    assert f"mean over 2 robots: +8.0 ± {100 * se:.1f} points (goal ≥ +3 and beyond its SE: met)" in table
    assert next(line for line in table.splitlines() if line.startswith("| robot | base")).count("n=") == 4
    records = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    assert {"robot": "bad", "model": "generalist-physical", "bodies": 4}.items() <= records[-2].items()
    assert (tmp_path / "out" / "curve.png").stat().st_size > 1000


def test_the_goals_are_judged_on_the_mean_over_distillation_seeds(tmp_path):
    r = lambda name, a: _result(tmp_path / f"{name}.json", [a, a])  # noqa: E731
    seeds = [r("p_s0", 0.3), r("p_s1", 0.7), r("p_s2", 0.8)]  # seed 0 alone is 30 points below its base
    v = seed_mean(seeds, lambda p: mean_sr_se(p, SCENES))
    assert v is not None and v.sr == pytest.approx(0.6)
    se = [math.sqrt(2 * p * (1 - p) / 100) / 2 for p in (0.3, 0.7, 0.8)]  # each file's own
    var_seeds = (0.09 + 0.01 + 0.04) / 2  # sd² over the seeds
    assert v.se == pytest.approx(math.sqrt(var_seeds / 3 + sum(x * x for x in se) / 3))
    assert seed_mean([seeds[0], tmp_path / "missing.json"], lambda p: mean_sr_se(p, SCENES)) is None
    onehot = [r("o_s0", 0.5), r("o_s1", 0.5), r("o_s2", 0.5)]
    row = ZeroShotRow(
        "robot",
        base=r("base", 0.6),
        specialist=r("spec", 0.8),
        generalists={("physical", 4): seeds[0], ("onehot", 4): onehot[0]},
        seeds={"physical": seeds, "onehot": onehot},
    )
    table = write_zero_shot_report(tmp_path / "out", SCENES, 100, [4], [row]).read_text()
    assert (
        "| robot | 60.0 ± 3.5 | 80.0 ± 2.8 | 30.0 ± 3.2 | 50.0 ± 3.5 |" in table
    )  # the curve's columns: seed 0
    assert (  # equal seeds still carry the tasks' SE: 50.0 ± 3.5, not ± 0.0
        "| robot | 60.0 ± 3.5 | 80.0 ± 2.8 | 60.0 ± 15.6 | 30.0 / 70.0 / 80.0 | 50.0 ± 3.5 | 50.0 / 50.0 / 50.0 |"
        in table
    )
    assert "| robot | +0.0 | 0 % | missed | 0.75 | missed | no |" in table  # on the mean, not seed 0's -30
    gain = next(x for x in table.splitlines() if x.startswith("Physical − one-hot"))
    assert "mean over 3 distillation seeds and 1 robots: +10.0 ± 16.0 points" in gain  # +10 within its SE
    assert gain.endswith("(goal ≥ +3 and beyond its SE: missed).")
    records = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    mean = next(x for x in records if x["model"] == "generalist-physical-seed-mean")
    assert mean["seeds"] == pytest.approx([0.3, 0.7, 0.8]) and mean["mean_sr"] == pytest.approx(0.6)


def test_the_shared_residual_policy_gets_its_own_rows_beside_base_and_specialist(tmp_path):
    """A row with a ``shared`` result: its mean SR and its difference from the base; none: no such table."""
    r = lambda name, a, b: _result(tmp_path / f"{name}.json", [a, b])  # noqa: E731
    row = ZeroShotRow(
        "h1",
        base=r("base", 0.4, 0.6),
        specialist=r("spec", 0.8, 0.8),
        generalists={("physical", 4): r("g4", 0.7, 0.7), ("onehot", 4): r("o4", 0.6, 0.6)},
        shared=r("shared", 0.6, 0.7),
    )
    table = write_zero_shot_report(tmp_path / "out", SCENES, 100, [4], [row]).read_text()
    assert "| h1 | 50.0 ± 3.5 | 80.0 ± 2.8 | 65.0 ± 3.4 | +15.0 |" in table
    records = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    shared = next(x for x in records if x["model"] == "shared")
    assert shared["robot"] == "h1" and shared["bodies"] is None and shared["mean_sr"] == pytest.approx(0.65)
    plain = write_zero_shot_report(
        tmp_path / "out2", SCENES, 100, [4], [ZeroShotRow("h1", row.base, row.specialist, row.generalists)]
    )
    assert "shared residual" not in plain.read_text()


def test_the_estimated_embedding_is_paired_with_the_declared_one_seed_by_seed(tmp_path):
    """Each seed's estimated cell against its declared cell on the same trials, averaged over seeds."""
    import csv

    def cell(name: str, outcomes: list[bool]) -> Path:
        path = tmp_path / f"{name}.json"
        n = len(outcomes) // 2
        results = [
            {
                "scene": s,
                "sr": sum(outcomes[i * n : (i + 1) * n]) / n,
                "trials": n,
                "task_draw": "per-env-streams",
            }
            for i, s in enumerate(SCENES)
        ]
        path.write_text(json.dumps({"policy": "x", "embodiment": "r", "results": results}))
        with path.with_suffix(".csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["scene", "trial", "success"])
            w.writeheader()
            w.writerows(
                {"scene": SCENES[k // n], "trial": k % n, "success": o} for k, o in enumerate(outcomes)
            )
        return path

    t, f = True, False
    row = ZeroShotRow(
        "digit",
        base=_result(tmp_path / "base.json", [0.5, 0.5]),
        specialist=None,
        generalists={
            ("physical", 4): cell("d0", [t, t, f, f]),
            ("onehot", 4): _result(tmp_path / "o.json", [0.5, 0.5]),
        },
        seeds={"physical": [cell("d0", [t, t, f, f]), cell("d1", [t, t, t, f])], "onehot": []},
        estimated=[cell("e0", [t, f, f, f]), cell("e1", [t, t, t, f])],  # -1 trial of 4, then the same
    )
    table = write_zero_shot_report(tmp_path / "out", SCENES, 2, [4], [row]).read_text()
    line = next(x for x in table.splitlines() if x.startswith("| digit | 62.5"))
    assert "| -12.5 ± 12.5 | 1 | missed |" in line  # (-25 + 0) / 2; SE sqrt(0.25^2 + 0) / 2
    records = json.loads((tmp_path / "out" / "results.json").read_text())["rows"]
    est = next(x for x in records if x["model"] == "generalist-physical-estimated-seed-mean")
    assert est["minus_declared"] == pytest.approx(-0.125) and est["mean_sr"] == pytest.approx(0.5)
    row.estimated.pop()  # a seed without its estimated cell: no difference claimed
    table = write_zero_shot_report(tmp_path / "out", SCENES, 2, [4], [row]).read_text()
    assert "| – | – | – |" in next(x for x in table.splitlines() if x.startswith("| digit | 62.5"))
