"""Reports from result files: the benchmark, a pipeline's summary and its ablation tables.

The benchmark is the paper's Table 1 layout, a flat results.json and SR / WTT bar plots; the
ablation tables are the analogues of its Tables 2-3.

Reads the evaluation reports ``<model>_<embodiment>.json`` written by ``evaluate`` (and
their per-trial ``.csv``) from a results folder.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from compass.eval.config import TASK_DRAW, EvalCfg
from compass.files import save_figure, write_atomic

MODEL_ORDER = (
    "teacher",
    "follower",
    "base",
    "specialist",
    "scratch",
    "generalist-physical",
    "generalist-onehot",
)
MODEL_LABELS = {
    "teacher": "teacher (privileged)",
    "follower": "blind route follower",
    "base": "X-Mobility-style base",
    "specialist": "residual RL specialist",
    "scratch": "RL from scratch",
    "generalist-physical": "generalist (physical e)",
    "generalist-onehot": "generalist (one-hot e)",
}


def collect(results_dir: Path) -> list[dict[str, Any]]:
    """One dict per (model, embodiment, scene) cell, with the evaluation fields and ``model``."""
    cells = []
    for path in sorted(results_dir.glob("*_*.json")):
        report = json.loads(path.read_text())
        model = path.stem.rsplit("_", 1)[0]
        if "results" not in report:
            continue
        for r in report["results"]:
            cells.append({"model": model, "embodiment": report["embodiment"], **r})
    return cells


def table_markdown(cells: list[dict[str, Any]], scenes: list[str], embodiments: list[str]) -> str:
    """Rows = embodiment x model, columns = scene (SR %, WTT), as in the paper's Table 1."""
    index = {(c["model"], c["embodiment"], c["scene"]): c for c in cells}
    head = "| robot | model | " + " | ".join(f"{s} SR | {s} WTT" for s in scenes) + " |"
    lines = [head, "|---|---|" + "---|---|" * len(scenes)]
    for emb in embodiments:
        for model in MODEL_ORDER:
            row = [index.get((model, emb, s)) for s in scenes]
            if not any(row):
                continue
            vals = []
            for c in row:
                if c is None:
                    vals += ["–", "–"]
                else:
                    vals += [f"{100 * c['sr']:.1f}", "–" if c["wtt"] is None else f"{c['wtt']:.0f}"]
            lines.append(f"| {emb} | {MODEL_LABELS.get(model, model)} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


SPLITS = {
    "route": ("a blocked straight line", "line clear", "line blocked"),
    "map": ("a map route the world blocks", "map route clear", "map route blocked"),
}
"""Clear/blocked splits: ``route`` by the straight start->goal line, ``map`` by whether the
route planned on the building's map runs into something the map misses."""


def route_split_markdown(
    cells: list[dict[str, Any]], scenes: list[str], embodiments: list[str], split: str = "route"
) -> str:
    """SR over ``scenes`` pooled by whether the task's straight line (or map route) was clear or blocked.

    A blocked line means the goal needs a detour the straight route does not show; this is
    where policies given the paper's simplified route fail. A blocked map route means an
    obstacle the building's map misses stands on the planned route: the camera must find
    the way round. Cells without the split are left out.
    """
    what, clear_label, blocked_label = SPLITS[split]
    rate, sr_clear, sr_blocked = f"{split}_blocked_rate", f"sr_{split}_clear", f"sr_{split}_blocked"
    lines = [
        f"| robot | model | tasks with {what} | SR, {clear_label} | SR, {blocked_label} |",
        "|---|---|---|---|---|",
    ]
    for emb in embodiments:
        for model in MODEL_ORDER:
            row = [
                c
                for c in cells
                if c["model"] == model and c["embodiment"] == emb and c["scene"] in scenes
                and c.get(rate) is not None
            ]  # fmt: skip
            if not row:
                continue
            n = sum(c["trials"] for c in row)
            n_blocked = sum(c["trials"] * c[rate] for c in row)
            won = {True: 0.0, False: 0.0}
            for c in row:
                nb = c["trials"] * c[rate]
                won[True] += nb * (c[sr_blocked] or 0.0)
                won[False] += (c["trials"] - nb) * (c[sr_clear] or 0.0)
            clear = "–" if n - n_blocked < 0.5 else f"{100 * won[False] / (n - n_blocked):.1f}"
            blocked = "–" if n_blocked < 0.5 else f"{100 * won[True] / n_blocked:.1f}"
            label = MODEL_LABELS.get(model, model)
            lines.append(f"| {emb} | {label} | {100 * n_blocked / n:.0f} % | {clear} | {blocked} |")
    return "\n".join(lines) if len(lines) > 2 else ""


def bar_plots(
    cells: list[dict[str, Any]], scenes: list[str], embodiments: list[str], out_dir: Path
) -> list[Path]:
    """sr.png and wtt.png: grouped bars per robot, one bar per model, one panel per scene.

    No plots (an empty list) when no cell has a model: a run before its first evaluation.
    """
    paths: list[Path] = []
    models = [m for m in MODEL_ORDER if any(c["model"] == m for c in cells)]
    if not models:
        return paths
    index = {(c["model"], c["embodiment"], c["scene"]): c for c in cells}
    for metric, label in (("sr", "success rate"), ("wtt", "weighted travel time (640 trials)")):
        fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), sharey=True, squeeze=False)
        width = 0.8 / max(1, len(models))
        x = np.arange(len(embodiments))
        for ax, scene in zip(axes[0], scenes, strict=True):
            for k, model in enumerate(models):
                vals = []
                for emb in embodiments:
                    c = index.get((model, emb, scene))
                    v = None if c is None else c[metric]
                    vals.append(np.nan if v is None else v)
                ax.bar(
                    x + (k - (len(models) - 1) / 2) * width, vals, width, label=MODEL_LABELS.get(model, model)
                )
            ax.set_xticks(x, embodiments)
            ax.set_title(scene, fontsize=9)
            ax.grid(axis="y", alpha=0.3)
        axes[0][0].set_ylabel(label)
        if metric == "sr":
            axes[0][0].set_ylim(0, 1)
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper center", ncol=len(models), fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.9))  # the legend sits above the panels, not on a bar
        path = save_figure(fig, out_dir / f"{metric}.png")
        plt.close(fig)
        paths.append(path)
    return paths


def write_benchmark(
    results_dir: str | Path,
    out_dir: str | Path,
    scenes: list[str],
    embodiments: list[str],
    straight_scenes: list[str] | None = None,
) -> Path:
    """Write table.md, results.json and the bar plots; returns the table path.

    The table has the default task (the route the cells name, ``ROUTE_TITLES``) and, when
    ``results_dir/straight`` holds reports, the paper's straight-route task on
    ``straight_scenes`` (default: ``scenes``) for the comparison with its Table 1; each with
    its clear/blocked split. Plots of the straight task go to ``out_dir/straight``.
    """
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cells = collect(results_dir)
    others = {k: collect(results_dir / k) for k in COMPARISONS if (results_dir / k).is_dir()}
    write_atomic(
        out_dir / "results.json",
        json.dumps([*cells, *({**c, "task": k} for k, cs in others.items() for c in cs)], indent=1),
    )
    table = out_dir / "table.md"
    text = f"## Default task: the route {_route_title(cells)}{_check_title(cells)} (SR %, WTT)\n\n"
    text += table_markdown(cells, scenes, embodiments) + "\n"
    text += _splits(cells, scenes, embodiments, ("map", "route"))
    text += _route_stats(cells, embodiments)
    text += _causes(cells, [*scenes, *sorted({c["scene"] for c in cells} - set(scenes))], embodiments)
    paired = paired_markdown(results_dir, scenes, embodiments)
    if paired:
        text += (
            f"\nPaired differences on the same seeded trials (SR points ± paired SE, trials; –: no trials "
            f"in common, or cells whose tasks were drawn another way, as before per-env task streams):\n\n{paired}\n"
        )
        for split in MAP_ROUTE_SPLITS:
            if part := paired_markdown(results_dir, scenes, embodiments, split):
                text += f"\nThe same, on the tasks whose map route is {split} only:\n\n{part}\n"
    bar_plots(cells, scenes, embodiments, out_dir)
    for kind, comp in others.items():
        sscenes = straight_scenes or scenes
        text += f"\n## {COMPARISONS[kind]}{_check_title(comp)} (SR %, WTT)\n\n"
        text += table_markdown(comp, sscenes, embodiments) + "\n"
        text += _splits(
            comp, sscenes, embodiments, ("map", "route") if kind != "straight" else ("route", "map")
        )
        (out_dir / kind).mkdir(exist_ok=True)
        bar_plots(comp, sscenes, embodiments, out_dir / kind)
    return write_atomic(table, text)  # last: its presence marks the report as written


COMPARISONS = {
    "planned": "Comparison task: the fixed map route, planned once on the building's map",
    "oracle": "Comparison task: the route planned on the true map (an upper bound)",
    "straight": "The paper's task: the straight line to the goal as the route",
}
"""Comparison route kinds (``EvalCfg.comparison_routes``): the subfolder of results each fills."""
SPLIT_TITLES = {
    "map": "whether the building's map route runs into something the map misses",
    "route": "whether the straight line to the goal is clear",
}


ROUTE_TITLES = {
    "replanned": "replanned on the stale map plus what the robot sensed (the default)",
    "planned": "the fixed map route (planned once on the stale map)",
    "oracle": "planned on the true map (an upper bound)",
    "straight": "the straight line to the goal (the paper's)",
}
"""What each route kind (``SimCfg.route``) is, as reports name it."""


def _check_title(cells: list[dict[str, Any]]) -> str:
    """How the report names whether the cells drove behind the collision check (``SimCfg.collision_check``)."""
    checked = {bool(c.get("collision_check", False)) for c in cells}
    if checked == {True}:
        return ", behind the collision check"
    return ", some cells behind the collision check" if len(checked) > 1 else ""


def _route_title(cells: list[dict[str, Any]]) -> str:
    routes = sorted({str(c.get("route", "planned")) for c in cells})
    return " / ".join(ROUTE_TITLES.get(r, r) for r in routes) or "–"


def _splits(
    cells: list[dict[str, Any]], scenes: list[str], embodiments: list[str], splits: tuple[str, ...]
) -> str:
    text = ""
    for split in splits:
        body = route_split_markdown(cells, scenes, embodiments, split)
        if body:
            text += f"\nSR by {SPLIT_TITLES[split]} (pooled over the scenes above):\n\n{body}\n"
    return text


def _causes(cells: list[dict[str, Any]], scenes: list[str], embodiments: list[str]) -> str:
    """Failure causes per robot, model and family: % of the cell's trials (``compass.eval.failures``)."""
    from compass.eval.failures import CAUSES

    names = [*CAUSES, "unknown"]
    index = {(c["model"], c["embodiment"], c["scene"]): c for c in cells}
    rows = []
    for emb in embodiments:
        for model in MODEL_ORDER:
            for scene in scenes:
                cell = index.get((model, emb, scene))
                if cell is None:
                    continue
                shares = cell.get("causes")
                if shares is None:  # written before causes were recorded
                    shares = {"unknown": 1.0 - cell["sr"]}
                vals = [f"{100 * shares[c]:.0f}" if shares.get(c) else "" for c in names]
                rows.append(
                    f"| {emb} | {MODEL_LABELS.get(model, model)} | {scene} | " + " | ".join(vals) + " |"
                )
    if not rows:
        return ""
    head = "| robot | model | scene | " + " | ".join(n.replace("_", " ") for n in names) + " |"
    return (
        "\nFailure causes (% of the cell's trials; compass.eval.failures):\n\n"
        + "\n".join([head, "|---|---|---|" + "---|" * len(names), *rows])
        + "\n"
    )


def _route_stats(cells: list[dict[str, Any]], embodiments: list[str]) -> str:
    """Replans and route flips per trial of the replanned route, per robot and model (trial-weighted)."""
    rows = []
    for emb in embodiments:
        for model in MODEL_ORDER:
            mine = [
                c
                for c in cells
                if c["model"] == model and c["embodiment"] == emb and c.get("replans") is not None
            ]
            if mine:
                n = sum(c["trials"] for c in mine)
                rp = sum(c["replans"] * c["trials"] for c in mine) / n
                fl = sum(c["route_flips"] * c["trials"] for c in mine) / n
                rows.append(f"| {emb} | {MODEL_LABELS.get(model, model)} | {rp:.2f} | {fl:.2f} |")
    if not rows:
        return ""
    head = "\nRoute statistics (per trial, all scenes):\n\n| robot | model | replans | route flips |\n|---|---|---|---|\n"
    return head + "\n".join(rows) + "\n"


def result_file(results_dir: Path, model: str, embodiment: str) -> Path:
    """Where ``model``'s report on ``embodiment`` lives: ``<results_dir>/<model>_<embodiment>.json``."""
    return results_dir / f"{model}_{embodiment}.json"


SUMMARY_MODELS = tuple(m for m in MODEL_ORDER if m != "scratch")
"""The models a pipeline's summary lists, in this order."""


def write_summary(results_dir: Path, out: Path, preset: str, cfg: EvalCfg) -> Path:
    """Markdown table: SR / WTT per embodiment, model and scene; mean SR over the main families.

    The default task from ``results_dir``, then the paper's straight-route task from
    ``results_dir/straight`` when ``cfg`` runs it.
    """
    scenes, held = list(cfg.scenes), list(cfg.held_out_scenes)
    lines = [
        f"## Preset {preset}: SR % / WTT (scaled to 640 trials), {cfg.trials} trials per cell"
        + (f" ({cfg.held_out_trials} per held-out cell)" if held and cfg.held_out_trials else ""),
        "",
        "| embodiment | model | "
        + " | ".join([*scenes, *(f"{s} (held out)" for s in held)])
        + f" | mean SR ({len(scenes)} families) |",
        "|---|---|" + "---|" * (len(scenes) + len(held) + 1),
    ]
    lines[0] += f" — default task: the route {_route_title(collect(results_dir))}"
    lines += _summary_rows(results_dir, cfg.embodiments, scenes, held)
    if cfg.straight_trials_per_cell > 0:
        lines += [
            "",
            f"## The paper's straight-route task: SR % / WTT, {cfg.straight_trials_per_cell} trials per cell",
            "",
            "| embodiment | model | " + " | ".join(scenes) + f" | mean SR ({len(scenes)} families) |",
            "|---|---|" + "---|" * (len(scenes) + 1),
        ]
        lines += _summary_rows(results_dir / "straight", cfg.embodiments, scenes, [])
    return write_atomic(out, "\n".join(lines) + "\n")


def _summary_rows(
    results_dir: Path, embodiments: Sequence[str], scenes: list[str], held: list[str]
) -> list[str]:
    lines = []
    for emb in embodiments:
        for model in SUMMARY_MODELS:
            path = result_file(results_dir, model, emb)
            if not path.is_file():
                continue
            cells = result_cells(path)
            row = []
            for s in [*scenes, *held]:
                r = cells.get(s)
                if r is None:
                    row.append("–")
                else:
                    wtt = "–" if r["wtt"] is None else f"{r['wtt']:.0f}"
                    row.append(f"{100 * r['sr']:.1f} / {wtt}")
            main = [cells[s]["sr"] for s in scenes if s in cells]
            mean = f"{100 * sum(main) / len(main):.1f}" if main else "–"
            lines.append(f"| {emb} | {model} | " + " | ".join(row) + f" | {mean} |")
    return lines


@dataclass(frozen=True)
class PairedDiff:
    """SR of B minus SR of A over the trials both have, with the paired standard error."""

    trials: int
    sr_a: float
    sr_b: float
    diff: float
    se: float
    changed: int
    """Trials whose outcome differs."""

    def __str__(self) -> str:
        return f"{100 * self.diff:+.1f} ± {100 * self.se:.1f}"


MAP_ROUTE_SPLITS = ("clear", "blocked")
"""``map_route`` filters of the paired comparison: tasks whose building's-map route is clear or blocked."""


def trial_outcomes(path: Path, scenes: set[str], map_route: str | None = None) -> dict[tuple[str, str], bool]:
    """(scene, trial) -> success of a per-trial CSV, for the trials of ``scenes``.

    ``map_route`` (``MAP_ROUTE_SPLITS``) keeps only the tasks whose map route the world leaves
    clear or blocks (the CSV's ``map_blocked``; a ValueError for a CSV without it).
    """
    import csv

    if map_route is not None and map_route not in MAP_ROUTE_SPLITS:
        raise ValueError(f"map_route: unknown split '{map_route}' (known: {', '.join(MAP_ROUTE_SPLITS)})")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if map_route is not None and rows and "map_blocked" not in rows[0]:
        raise ValueError(f"{path}: no map_blocked column (written before the map-route split)")
    keep = {None: None, "clear": "False", "blocked": "True"}[map_route]
    return {
        (r["scene"], r["trial"]): r["success"] == "True"
        for r in rows
        if r["scene"] in scenes and (keep is None or r["map_blocked"] == keep)
    }


def _task_draws(csv_path: Path) -> dict[str, str | None]:
    """How each family's tasks were drawn, from the result JSON beside a CSV (None: unknown).

    Cells written before ``task_draw`` was recorded but with failure ``causes`` come from code
    that already drew tasks per env (the causes came later); cells with neither are older.
    """
    path = csv_path.with_suffix(".json")
    if not path.is_file():
        return {}
    return {
        scene: cell.get("task_draw") or (TASK_DRAW if "causes" in cell else None)
        for scene, cell in result_cells(path).items()
    }


def paired_difference(a: Path, b: Path, scenes: list[str], map_route: str | None = None) -> PairedDiff | None:
    """SR of B − SR of A on the same seeded trials; None without two trials in common.

    ``map_route``: only the tasks whose map route is ``clear`` or ``blocked`` (``trial_outcomes``).

    Trial k of a cell is the same task for every policy (``compass.eval.evaluate.evaluate_scene``)
    when both cells drew their tasks the same way (``SceneResult.task_draw``, read from the
    result JSON beside each CSV): families where either does not are left out.
    """
    return pooled_difference([(a, b)], scenes, map_route)


def pooled_difference(
    pairs: list[tuple[Path, Path]], scenes: list[str], map_route: str | None = None
) -> PairedDiff | None:
    """``paired_difference`` over several (A, B) pairs of cells at once, their paired trials pooled.

    For one comparison made on several robots or seeds: the SE is that of the pooled per-trial
    differences, so pairs that share tasks (seeds of one robot) count as independent.
    """
    oa_all: list[bool] = []
    ob_all: list[bool] = []
    for a, b in pairs:
        if not (a.is_file() and b.is_file()):
            return None
        da, db = _task_draws(a), _task_draws(b)
        common = [s for s in scenes if da.get(s) is not None and da.get(s) == db.get(s)]
        oa, ob = trial_outcomes(a, set(common), map_route), trial_outcomes(b, set(common), map_route)
        keys = sorted(set(oa) & set(ob))
        oa_all += [oa[k] for k in keys]
        ob_all += [ob[k] for k in keys]
    if len(oa_all) < 2:
        return None
    d = [int(vb) - int(va) for va, vb in zip(oa_all, ob_all, strict=True)]
    n = len(d)
    mean = sum(d) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in d) / (n - 1))
    return PairedDiff(n, sum(oa_all) / n, sum(ob_all) / n, mean, sd / math.sqrt(n), sum(v != 0 for v in d))


PAIRS = (
    ("follower", "specialist"),
    ("base", "specialist"),
    ("specialist", "generalist-physical"),
    ("generalist-onehot", "generalist-physical"),
)
"""The benchmark's paired differences (B − A): what the camera policy adds over the route, what
residual RL adds over the base, what distillation costs, what the physical embedding adds."""


def paired_markdown(
    results_dir: Path, scenes: list[str], embodiments: list[str], map_route: str | None = None
) -> str:
    """Paired differences (``PAIRS``) per robot over ``scenes``, SR points ± paired SE.

    ``map_route``: only the tasks whose map route is ``clear`` or ``blocked`` (pairs whose files
    have no ``map_blocked`` column show –).
    """
    rows = []
    for emb in embodiments:
        cells = []
        for a, b in PAIRS:
            try:
                pd = paired_difference(
                    result_file(results_dir, a, emb).with_suffix(".csv"),
                    result_file(results_dir, b, emb).with_suffix(".csv"),
                    scenes,
                    map_route,
                )
            except ValueError:  # an older CSV without map_blocked
                pd = None
            cells.append("–" if pd is None else f"{pd} ({pd.trials})")
        if any(c != "–" for c in cells):
            rows.append(f"| {emb} | " + " | ".join(cells) + " |")
    if not rows:
        return ""
    head = (
        "| robot | "
        + " | ".join(f"{MODEL_LABELS.get(b, b)} − {MODEL_LABELS.get(a, a)}" for a, b in PAIRS)
        + " |"
    )
    return "\n".join([head, "|---|" + "---|" * len(PAIRS), *rows])


@dataclass(frozen=True)
class MeanSR:
    """Mean SR over a result file's families and its standard error."""

    sr: float
    se: float

    def __str__(self) -> str:
        return f"{100 * self.sr:.1f} ± {100 * self.se:.1f}"


def failures_removed(base: float, model: float) -> float | None:
    """Share of the base's failures a model removes: (SR_model − SR_base) / (1 − SR_base); None at a perfect base."""
    return None if base >= 1.0 else (model - base) / (1.0 - base)


def result_cells(path: Path) -> dict[str, dict[str, Any]]:
    """A result file's rows by family."""
    return {r["scene"]: r for r in json.loads(path.read_text())["results"]}


def mean_sr_se(path: Path | None, scenes: list[str]) -> MeanSR | None:
    """Mean SR over ``scenes`` and its standard error (None if the file or any family is missing)."""
    if path is None or not path.is_file():
        return None
    return cells_mean_sr_se(result_cells(path), scenes)


def cells_mean_sr_se(cells: dict[str, dict[str, Any]], scenes: list[str]) -> MeanSR | None:
    """Mean SR over ``scenes`` of ``result_cells`` and its SE, sqrt(sum p(1-p)/n) / F (None if any is missing)."""
    if not all(s in cells for s in scenes):
        return None
    ps = [(cells[s]["sr"], cells[s]["trials"]) for s in scenes]
    var = sum(p * (1 - p) / n for p, n in ps) / len(ps) ** 2
    return MeanSR(sum(p for p, _ in ps) / len(ps), math.sqrt(var))


def mean_sr(path: Path, scenes: list[str]) -> tuple[list[float | None], float | None]:
    """SR per scene of one result file (None where missing) and their mean over those present."""
    if not path.is_file():
        return [None] * len(scenes), None
    cells = {s: r["sr"] for s, r in result_cells(path).items()}
    row = [cells.get(s) for s in scenes]
    have = [v for v in row if v is not None]
    return row, (sum(have) / len(have) if have else None)


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def write_ablation_table(
    out: Path,
    scenes: list[str],
    trials: int,
    robot: str,
    rl_rows: list[tuple[str, Path]],
    distill_rows: list[tuple[str, dict[str, Path]]],
) -> Path:
    """The Table 2 (residual RL on ``robot``) and Table 3 (distillation) analogues as Markdown.

    ``rl_rows``: (variant, result file on ``robot``); ``distill_rows``: (variant, {robot:
    result file}); missing files show as dashes.
    """
    lines = [
        f"### Residual RL ablations on {robot} (SR %, {trials} trials per cell, same PPO budget)",
        "",
        "| variant | " + " | ".join(scenes) + " | mean SR |",
        "|---|" + "---|" * (len(scenes) + 1),
    ]
    for label, path in rl_rows:
        row, mean = mean_sr(path, scenes)
        lines.append(f"| {label} | " + " | ".join(_pct(v) for v in row) + f" | {_pct(mean)} |")
    robots = list(distill_rows[0][1]) if distill_rows else []
    lines += [
        "",
        "### Distillation ablations, physical embedding (mean SR % over the four families)",
        "",
        "| variant | " + " | ".join(robots) + " | mean |",
        "|---|" + "---|" * (len(robots) + 1),
    ]
    for label, files in distill_rows:
        means = [mean_sr(files[e], scenes)[1] for e in robots]
        have = [m for m in means if m is not None]
        overall = sum(have) / len(have) if have else None
        lines.append(f"| {label} | " + " | ".join(_pct(m) for m in means) + f" | {_pct(overall)} |")
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(out, "\n".join(lines) + "\n")
