"""``compass pipeline`` on the ``quick`` preset: stage outputs, resume, rerun, --force, benchmark, ablations.

One quick pipeline run is shared by the module: it is killed in its ``rl`` stage, then
resumed on 2 Ray workers (in-process without Ray). The tests read its files; the ones that
run the pipeline again do it on their own copy of the run folder.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import pytest

import compass.pipeline.stages as stages
from compass.cli import main
from compass.eval.benchmark import MODEL_LABELS
from compass.pipeline.runner import stage_names
from compass.pipeline.stages import REFERENCES
from compass.policies.runs import latest_checkpoint, read_meta
from compass.presets import DISTILL_ABLATION_LABELS, DISTILL_ABLATIONS, get_preset

CFG = get_preset("quick")
SCENES = [*CFG.eval.scenes, *CFG.eval.held_out_scenes]
WORKERS = ["--workers", "2"]
MODELS = {  # model -> the robots it is evaluated on
    "base": CFG.eval.embodiments,
    "specialist": CFG.rl_embodiments,
    "generalist-physical": CFG.eval.embodiments,
    "generalist-onehot": CFG.eval.embodiments,
}


def _main(argv: list[str]) -> tuple[int, str, str]:
    """``compass`` with ``argv``: exit status, stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _pipeline(top: Path, *extra: str) -> tuple[int, str, str]:
    return _main(["pipeline", "--preset", "quick", "--root", str(top), *extra])


def _hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root``, by relative path."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _states(root: Path) -> dict[str, str]:
    """What the last ``compass pipeline`` call did to each stage (``last_run.json``)."""
    return json.loads((root / "last_run.json").read_text())["stages"]


OPT_IN = ("ablations", "zero_shot")
"""Stages the quick preset leaves off (``last_run.json``: ``off``) unless asked for."""


def _only(ran: str, root: Path) -> None:
    """The last call ran stage ``ran`` and skipped every other stage, as done before (opt-in ones: off)."""
    expect = {n: "off" if n in OPT_IN else "skipped" for n in stage_names()}
    assert _states(root) == {**expect, ran: "ran"}


def _trials(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@dataclass(frozen=True)
class QuickRun:
    root: Path
    """The run folder, ``<top>/quick``."""
    killed: tuple[int, str, str]
    """Exit status, stdout and stderr of the run killed in its rl stage."""
    after_kill: dict[str, str]
    """``_hashes(root)`` after the kill."""
    killed_states: dict[str, str]
    """``last_run.json``'s stages after the kill."""
    resumed: tuple[int, str, str]
    """Exit status, stdout and stderr of the resumed run."""


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> QuickRun:
    top = tmp_path_factory.mktemp("pipeline")
    real = stages.train_residual

    def killed(base, out, cfg, **kw):
        # train one PPO iteration, then die mid-stage as a kill would
        real(base, out, replace(cfg, iterations=1), **kw)
        raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(stages, "train_residual", killed)
        first = _pipeline(top)
    root = top / "quick"
    after_kill = _hashes(root)
    return QuickRun(root, first, after_kill, _states(root), _pipeline(top, *WORKERS))


@pytest.fixture
def run_copy(quick_run: QuickRun, tmp_path: Path) -> Path:
    """A copy of the quick run's top folder (its run is ``<copy>/quick``), for tests that run it again."""
    shutil.copytree(quick_run.root, tmp_path / "quick")
    return tmp_path


def test_a_killed_stage_exits_2_and_keeps_the_stages_before_it(quick_run):
    code, _, err = quick_run.killed
    assert code == 2 and "interrupted" in err
    assert quick_run.killed_states == {
        "demos": "ran",
        "il": "ran",
        "eval_base": "ran",
        "eval_references": "ran",
        "rl": "interrupted",
    }
    files = quick_run.after_kill
    assert any(f.startswith("demos/") for f in files) and "il/latest" in files
    assert {f"results/base_{emb}.json" for emb in CFG.eval.embodiments} <= set(files)
    steps = {f.split("/")[3] for f in files if f.startswith("rl/h1/checkpoints/")}
    assert steps == {"step_0000001"}  # the one iteration before the kill
    assert not any(f.startswith(("results/specialist", "data/", "generalist_")) for f in files)


def test_the_resumed_run_keeps_finished_stages_and_continues_the_killed_one(quick_run):
    code, _, _ = quick_run.resumed
    assert code == 0
    before = ("demos", "il", "eval_base", "eval_references")
    assert _states(quick_run.root) == {
        n: "skipped" if n in before else "off" if n in OPT_IN else "ran" for n in stage_names()
    }
    # what the killed run wrote is kept byte for byte: the demos, the base, its evaluation and
    # the specialist's first checkpoint
    now = _hashes(quick_run.root)
    kept = [
        f
        for f in quick_run.after_kill
        if f.startswith(("demos/", "il/", "results/base_", "results/straight/base_", "rl/h1/checkpoints/"))
    ]
    assert kept and {f: now.get(f) for f in kept} == {f: quick_run.after_kill[f] for f in kept}
    # rl continued from its step-1 checkpoint to the preset's iterations
    rl = quick_run.root / "rl" / "h1"
    assert sorted(p.name for p in (rl / "checkpoints").iterdir()) == [f"step_000000{k}" for k in (1, 2, 3)]
    meta = read_meta(latest_checkpoint(rl))
    assert meta["step"] == 3 and meta["env_steps"] == 3 * CFG.rl.steps_per_env * CFG.rl.num_envs


@pytest.mark.parametrize("model", list(MODELS))
def test_each_result_file_has_every_scene_and_agrees_with_its_trials(quick_run, model):
    for emb in MODELS[model]:
        path = quick_run.root / "results" / f"{model}_{emb}.json"
        report = json.loads(path.read_text())
        assert report["policy"] == model and report["embodiment"] == emb
        assert [r["scene"] for r in report["results"]] == SCENES
        trials = _trials(path.with_suffix(".csv"))
        for r in report["results"]:
            rows = [t for t in trials if t["scene"] == r["scene"]]
            assert len(rows) == CFG.eval.trials and len(rows) == r["trials"]  # one CSV row per trial
            for rate, column in (("sr", "success"), ("collision_rate", "collision"), ("fall_rate", "fall"),
                                 ("timeout_rate", "timeout")):  # fmt: skip
                assert r[rate] == pytest.approx(sum(t[column] == "True" for t in rows) / len(rows)), rate
            assert r["sr"] + r["collision_rate"] + r["fall_rate"] + r["timeout_rate"] == pytest.approx(1.0)
            assert (r["wtt"] is None) == (r["sr"] == 0.0)


def test_results_json_holds_every_evaluated_cell_of_both_tasks(quick_run):
    cells = json.loads((quick_run.root / "benchmark" / "results.json").read_text())
    for task, folder, scenes in (
        (None, quick_run.root / "results", SCENES),
        ("straight", quick_run.root / "results" / "straight", list(CFG.eval.scenes)),
    ):
        mine = [c for c in cells if c.get("task") == task and c["model"] not in REFERENCES]
        assert {(c["model"], c["embodiment"]) for c in mine} == {
            (m, e) for m, robots in MODELS.items() for e in robots
        }
        refs = {
            (c["model"], c["embodiment"]) for c in cells if c.get("task") == task and c["model"] in REFERENCES
        }
        assert refs == {(m, e) for m in REFERENCES for e in CFG.rl_embodiments}  # teacher and follower rows
        for model, robots in MODELS.items():
            for emb in robots:
                report = json.loads((folder / f"{model}_{emb}.json").read_text())
                expected = [{"model": model, "embodiment": emb, **r} for r in report["results"]]
                if task:
                    expected = [{**c, "task": task} for c in expected]
                got = [c for c in mine if (c["model"], c["embodiment"]) == (model, emb)]
                assert got == expected and [c["scene"] for c in got] == scenes


def test_the_benchmark_table_and_summary_show_the_results_numbers(quick_run):
    bench = quick_run.root / "benchmark"
    table = (bench / "table.md").read_text()
    summary = (quick_run.root / "summary.md").read_text()
    assert "hospital SR" in table and "hospital (held out)" in summary
    for model, robots in MODELS.items():
        for emb in robots:
            results = json.loads((quick_run.root / "results" / f"{model}_{emb}.json").read_text())["results"]
            office = results[0]
            assert f"| {emb} | {MODEL_LABELS[model]} | {100 * office['sr']:.1f} |" in table
            mean_sr = sum(r["sr"] for r in results if r["scene"] in CFG.eval.scenes) / len(CFG.eval.scenes)
            row = next(line for line in summary.splitlines() if line.startswith(f"| {emb} | {model} |"))
            assert row.endswith(f" | {100 * mean_sr:.1f} |"), row  # the mean over the four families
    assert "| h1 | residual RL specialist | " in table.split("line to the goal is clear")[1]
    assert (bench / "sr.png").stat().st_size > 0 and (bench / "wtt.png").stat().st_size > 0


def test_videos_figures_and_stage_timings_are_written(quick_run):
    root = quick_run.root
    for model, emb in CFG.videos:
        assert (root / "benchmark" / "videos" / f"{model}_{emb}.mp4").stat().st_size > 0
    assert (root / "il" / "world_model.png").is_file()
    timings = json.loads((root / "timings.json").read_text())
    assert {"demos", "il", "eval_base", "rl", "distill", "videos"} <= set(timings)
    assert all(v > 0 for v in timings.values())


def test_a_rerun_skips_every_stage_and_changes_no_file(run_copy):
    root = run_copy / "quick"
    before = _hashes(root)
    code, _, _ = _pipeline(run_copy)
    assert code == 0 and _states(root) == {n: "off" if n in OPT_IN else "skipped" for n in stage_names()}
    after = _hashes(root)
    plots = {f for f in before if f.endswith(".png") and f.startswith("benchmark/")}  # redrawn
    plots.add("last_run.json")  # what this call did
    assert {f: h for f, h in after.items() if f not in plots} == {
        f: h for f, h in before.items() if f not in plots
    }


def test_force_redoes_that_stage_only(run_copy):
    root = run_copy / "quick"
    before = _hashes(root)
    redone = sorted(root.glob("generalist_*/checkpoints/*/*.safetensors"))
    mtimes = {p: p.stat().st_mtime_ns for p in redone}
    code, _, _ = _pipeline(run_copy, "--force", "distill")
    assert code == 0
    _only("distill", root)  # its evaluation is kept: the retrained weights are the same
    assert mtimes and all(p.stat().st_mtime_ns != t for p, t in mtimes.items())  # trained again ...
    after = _hashes(root)
    for f in (
        "il/latest",
        "results/generalist-physical_h1.json",
        *(str(p.relative_to(root)) for p in mtimes),
    ):
        assert after[f] == before[f], f  # ... to the same weights (seeded); the rest untouched

    def others(hashes: dict[str, str]) -> dict[str, str]:  # outside the redone stage's folders
        skip = ("timings.json", "last_run.json")
        return {f: h for f, h in hashes.items() if f not in skip and not f.startswith("generalist_")}

    assert others(after) == others(before)


def test_force_on_an_evaluation_stage_evaluates_again_to_the_same_numbers(run_copy):
    root = run_copy / "quick"
    results = sorted((root / "results").glob("specialist_*")) + sorted(
        (root / "results" / "straight").glob("specialist_*")
    )
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in results}
    code, _, _ = _pipeline(run_copy, "--force", "eval_specialists", *WORKERS)  # as the run did
    assert code == 0
    _only("eval_specialists", root)
    for p, (mtime, data) in before.items():
        assert p.stat().st_mtime_ns != mtime and p.read_bytes() == data, p  # rewritten, same bytes


def test_compass_benchmark_reuses_the_evaluated_cells_and_writes_the_report_elsewhere(run_copy):
    root, report = run_copy / "quick", run_copy / "report"
    cells = sorted((root / "results").rglob("*.json"))
    mtimes = {p: p.stat().st_mtime_ns for p in cells}
    code, _, _ = _main(["benchmark", "--preset", "quick", "--runs", str(root), "--out", str(report)])
    assert code == 0 and cells and {p: p.stat().st_mtime_ns for p in cells} == mtimes  # none evaluated again
    for name in ("table.md", "results.json"):
        assert (report / name).read_text() == (root / "benchmark" / name).read_text()
    assert (report / "base_h1.csv").read_bytes() == (root / "results" / "base_h1.csv").read_bytes()
    assert sorted(p.name for p in (report / "videos").glob("*.mp4")) == [
        f"{m}_{e}.mp4" for m, e in CFG.videos
    ]


def test_the_ablations_stage_trains_and_evaluates_each_variant(run_copy):
    root = run_copy / "quick"
    code, _, _ = _pipeline(run_copy, "--ablations", *WORKERS)
    assert code == 0
    _only("ablations", root)
    results = root / "ablations" / "results"
    table = (root / "ablations" / "table.md").read_text().splitlines()
    rows = {line.split(" | ")[0].lstrip("| "): line for line in table if line.startswith("| ")}
    for variant, name in [(v.replace("_", " "), f"rl-{v}_h1") for v in CFG.rl_ablations]:
        report = json.loads((results / f"{name}.json").read_text())
        cells = report["results"]
        assert [c["scene"] for c in cells] == list(CFG.eval.scenes), name  # every cell measured
        assert all(c["trials"] == CFG.eval.trials for c in cells), name
        # the table's row shows this file's SRs (the table is built from the files, not from memory)
        srs = [f"{100 * c['sr']:.1f}" for c in cells]
        mean = f"{100 * sum(c['sr'] for c in cells) / len(cells):.1f}"
        assert rows[variant] == f"| {variant} | " + " | ".join(srs) + f" | {mean} |"
    for v in CFG.distill_ablations:
        cells = json.loads((results / f"gen-{v}_h1.json").read_text())["results"]
        assert [c["scene"] for c in cells] == list(CFG.eval.scenes), v
    assert {DISTILL_ABLATION_LABELS[v] for v in CFG.distill_ablations} <= set(rows)
    assert not {
        DISTILL_ABLATION_LABELS[v] for v in set(DISTILL_ABLATIONS) - set(CFG.distill_ablations)
    } & set(rows)
    meta = read_meta(latest_checkpoint(root / "ablations" / "rl_warehouse_only"))
    assert meta["config"]["scene"] == "warehouse_mix" and meta["step"] == CFG.rl.iterations


def test_the_zero_shot_stage_leaves_each_robot_out_of_its_own_generalist(run_copy):
    from compass.pipeline.zero_shot import zero_shot_done
    from compass.sim.bodies import body_distance
    from compass.sim.embodiments import get_embodiment, load_embodiment

    root, zs = run_copy / "quick", CFG.zero_shot_cfg
    code, _, _ = _pipeline(run_copy, "--zero-shot")  # in-process
    assert code == 0
    _only("zero_shot", root)
    z = root / "zero_shot"
    bodies = sorted((z / "bodies").glob("*.yaml"))
    assert len(bodies) == max(zs.bodies)
    shipped = [get_embodiment(n) for n in ("carter", "h1", "g1", "spot", "digit")]
    for path in bodies:  # no near twin of a shipped robot
        body = load_embodiment(path)
        assert min(body_distance(body, e) for e in shipped) >= zs.min_distance
    # the default body policy: one residual policy across the bodies, recorded on each
    assert zs.body_policy == "shared" and sorted(p.name for p in (z / "rl").iterdir()) == ["shared"]
    meta = read_meta(latest_checkpoint(z / "rl" / "shared"))
    body_paths = [str(p.resolve()) for p in bodies]
    assert meta["spec"]["bodies"] == body_paths and meta["spec"]["embodiment"] == "shared"
    assert meta["step"] == zs.shared_iterations
    for body in body_paths:
        with h5py.File(z / "data" / f"{Path(body).stem}.h5") as f:
            assert f.attrs["embodiment"] == body and f.attrs["specialist"] == str(
                (z / "rl" / "shared").resolve()
            )
    trained = {p.name: read_meta(latest_checkpoint(p))["trained"] for p in sorted((z / "gen").iterdir())}
    n = max(zs.bodies)
    for kind in ("physical", "onehot"):
        assert trained[f"h1_n{n}_{kind}"] == body_paths  # h1's data left out, the bodies' in
        assert trained[f"digit_n{n}_{kind}"] == ["h1", *body_paths]
        assert trained[f"digit_n0_{kind}"] == ["h1"]
        assert f"h1_n0_{kind}" not in trained  # without h1 nothing is left to distil
        for seed in zs.seeds[1:]:  # the largest count once per distillation seed, the same data
            assert trained[f"h1_n{n}_{kind}_s{seed}"] == body_paths
            meta = read_meta(latest_checkpoint(z / "gen" / f"h1_n{n}_{kind}_s{seed}"))
            assert meta["config"]["seed"] == seed
            assert f"digit_n0_{kind}_s{seed}" not in trained  # smaller counts: the first seed only
    assert len(zs.seeds) > 1 and "distillation seeds" in (z / "table.md").read_text()
    for name in trained:
        robot, count, kind, *seed = name.split("_")
        model = "-".join([kind, count, *seed])
        report = json.loads((z / "results" / f"{model}_{robot}.json").read_text())
        assert report["embodiment"] == robot and [r["scene"] for r in report["results"]] == list(zs.scenes)
        assert all(r["trials"] == zs.trials for r in report["results"])
    for robot in ("h1", "digit"):  # the shared policy itself, on each robot it never saw
        report = json.loads((z / "results" / f"shared_{robot}.json").read_text())
        assert report["embodiment"] == robot and [r["scene"] for r in report["results"]] == list(zs.scenes)
    table = (z / "table.md").read_text()
    assert "| h1 | " in table and "| digit | " in table and (z / "curve.png").stat().st_size > 0
    assert "shared residual" in table
    # the largest count's physical-e generalists, every seed, also on the estimated embedding
    assert {p.name for p in (z / "estimator").iterdir()} == {"estimator.pt", "estimator.onnx"}
    for robot in ("h1", "digit"):
        for seed in zs.seeds:
            name = f"physical-n{n}-est{f'-s{seed}' if seed else ''}_{robot}.json"
            report = json.loads((z / "results" / name).read_text())
            assert [r["scene"] for r in report["results"]] == list(zs.scenes)
            assert all("estimated" in r and "estimated_envs" in r for r in report["results"])
    assert "estimated e" in table
    assert zero_shot_done(replace(CFG, zero_shot=True), root)  # a rerun skips the stage
    (z / "results" / "shared_digit.json").unlink()
    assert not zero_shot_done(replace(CFG, zero_shot=True), root)  # the shared policy's cells count
    (z / "table.md").unlink()
    assert not zero_shot_done(replace(CFG, zero_shot=True), root)


def test_the_zero_shot_stage_can_drive_its_bodies_with_a_specialist_each(run_copy):
    """``body_policy="specialists"``: a residual specialist per body, each trained on its own YAML
    and recording its own body; the root then refuses the other body policy."""
    from compass.config import ConfigError
    from compass.jobs import Workers
    from compass.pipeline.zero_shot import run_zero_shot, zero_shot_done

    root = run_copy / "quick"
    zs = replace(CFG.zero_shot_cfg, body_policy="specialists")
    cfg = replace(CFG, zero_shot=True, zero_shot_cfg=zs)
    run_zero_shot(cfg, root, Workers())
    z = root / "zero_shot"
    bodies = sorted((z / "bodies").glob("*.yaml"))
    assert sorted(p.name for p in (z / "rl").iterdir()) == [p.stem for p in bodies]
    for path in bodies:
        meta = read_meta(latest_checkpoint(z / "rl" / path.stem))
        assert meta["config"]["embodiment"] == str(path.resolve()) and meta["step"] == zs.iterations
        with h5py.File(z / "data" / f"{path.stem}.h5") as f:
            assert f.attrs["embodiment"] == str(path.resolve())
    assert not (z / "results" / "shared_h1.json").exists()
    assert zero_shot_done(cfg, root)
    with pytest.raises(ConfigError, match="body_policy 'specialists'.*pass --body-policy specialists"):
        run_zero_shot(replace(CFG, zero_shot=True), root, Workers())
    (z / "body_policy.txt").unlink()  # a root from before the choice: its specialists say which
    with pytest.raises(ConfigError, match="body_policy 'specialists'"):
        run_zero_shot(replace(CFG, zero_shot=True), root, Workers())
