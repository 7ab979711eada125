"""The results page: one run's current results as Markdown, written into the docs and README.

``compass report RUN --out docs/results.md --readme README.md`` replaces the text between
``<!-- results:begin -->`` and ``<!-- results:end -->`` in each file with ``results_block``:
per robot, mean SR ± SE over the main families on the default task for the references
(teacher, blind route follower) and every model, the specialist's margin over the follower,
the share of the base's failures it removes and its WTT change; then the mean SR of each
model on every comparison route kind; then, when the run has one, the zero-shot stage's table
(``zero_shot/table.md``) with its curve copied beside each docs page (``ZERO_SHOT_CURVE``).
Figures come from the run's result files only.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from compass.config import ConfigError
from compass.eval.benchmark import (
    ROUTE_TITLES,
    MeanSR,
    cells_mean_sr_se,
    failures_removed,
    result_cells,
    result_file,
)
from compass.eval.config import EvalCfg
from compass.files import write_atomic

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
ROWS = ("teacher", "follower", "base", "specialist", "generalist-physical", "generalist-onehot")
LABELS = {
    "teacher": "teacher",
    "follower": "route follower",
    "base": "base",
    "specialist": "specialist",
    "generalist-physical": "generalist (phys. e)",
    "generalist-onehot": "generalist (one-hot e)",
}


ZERO_SHOT_CURVE = Path("img") / "results_zero_shot_curve.png"
"""Where ``write_report`` copies the zero-shot stage's curve, relative to each docs page."""


def run_info(run: Path) -> dict[str, Any]:
    """What the pipeline recorded about its run (``run_info.json``).

    Its preset, commit, machine, and ``stage_commits``: the commit each stage last ran at.
    """
    path = run / "run_info.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _commits(info: dict[str, Any]) -> str:
    """``commit `X``` or, where stages ran at several commits, which stages ran at which."""
    stages: dict[str, str] = info.get("stage_commits") or {}
    if len(set(stages.values())) <= 1:
        return f"commit `{info.get('commit', 'unknown')}`"
    groups: dict[str, list[str]] = {}
    for stage, commit in stages.items():
        groups.setdefault(commit, []).append(stage)
    return "commits " + "; ".join(f"`{c}` ({', '.join(s)})" for c, s in groups.items())


def _mean_wtt(cells: dict[str, dict[str, Any]], scenes: list[str]) -> float | None:
    wtts = [cells[s]["wtt"] for s in scenes if s in cells and cells[s]["wtt"] is not None]
    return sum(wtts) / len(wtts) if len(wtts) == len(scenes) else None


def _fmt(stat: MeanSR | None) -> str:
    return "–" if stat is None else str(stat)


def _cells(folder: Path, robot: str) -> dict[str, dict[str, dict[str, Any]]]:
    """Each row model's result file on ``robot`` in ``folder``, by family (read once; absent: none)."""
    return {m: result_cells(p) for m in ROWS if (p := result_file(folder, m, robot)).is_file()}


def _stats(cells: dict[str, dict[str, dict[str, Any]]], scenes: list[str]) -> dict[str, MeanSR | None]:
    return {m: cells_mean_sr_se(cells[m], scenes) if m in cells else None for m in ROWS}


def results_block(run: Path, cfg: EvalCfg, robots: list[str], comparisons: bool = True) -> str:
    """The Markdown between the markers: the default task's table, then (``comparisons``) the comparison tasks'."""
    default, others = _sections(run, cfg, robots)
    return default + others if comparisons else default


def _sections(run: Path, cfg: EvalCfg, robots: list[str]) -> tuple[str, str]:
    """(the default task's table with its header, the comparison tasks' tables) as Markdown."""
    results = run / "results"
    if not results.is_dir():
        raise ConfigError(f"{run}: no results/ folder (run `compass pipeline --out {run}` first)")
    scenes = list(cfg.scenes)
    info = run_info(run)
    timings = json.loads((run / "timings.json").read_text()) if (run / "timings.json").is_file() else {}
    ran = ", ".join(f"{k} {v / 60:.1f} min" for k, v in timings.items())
    files = {robot: _cells(results, robot) for robot in robots}
    missing = [m for m in ROWS if not any(m in files[r] for r in robots)]
    lines = [
        f"Preset `{info.get('preset', '?')}`, {_commits(info)}, "
        f"{info.get('machine', 'machine not recorded')}. Mean SR % ± SE over "
        f"{', '.join(scenes)}; {cfg.trials} trials per family ({cfg.reference_trials or cfg.trials} "
        "for the references). Task: the route "
        f"{ROUTE_TITLES.get(cfg.route or 'replanned', cfg.route or 'replanned')}"
        + (", every robot behind the collision check" if cfg.collision_check else "")
        + ".",
        "",
        f"Stages run: {ran or 'not recorded'}."
        + (f" Not evaluated in this run: {', '.join(LABELS[m] for m in missing)}." if missing else ""),
        "",
        "| robot | "
        + " | ".join(LABELS[m] for m in ROWS)
        + " | specialist − follower | failures removed | WTT change |",
        "|---|" + "---|" * (len(ROWS) + 3),
    ]
    for robot in robots:
        cells = files[robot]
        stats = _stats(cells, scenes)
        spec, base, follow = stats["specialist"], stats["base"], stats["follower"]
        margin = "–" if spec is None or follow is None else f"{100 * (spec.sr - follow.sr):+.1f}"
        share = None if spec is None or base is None else failures_removed(base.sr, spec.sr)
        removed = "–" if share is None else f"{100 * share:.0f} %"
        wtt = "–"
        if spec is not None and base is not None:
            a, b = _mean_wtt(cells["specialist"], scenes), _mean_wtt(cells["base"], scenes)
            if a is not None and b:
                wtt = f"{100 * (a - b) / b:+.0f} %"
        lines.append(
            f"| {robot} | " + " | ".join(_fmt(stats[m]) for m in ROWS) + f" | {margin} | {removed} | {wtt} |"
        )
    more: list[str] = []
    for route in cfg.comparison_routes:
        folder = results / route
        if not folder.is_dir():
            continue
        more += [
            "",
            f"Route {ROUTE_TITLES.get(route, route)}: mean SR %, {cfg.straight_trials_per_cell} trials per family.",
            "",
            "| robot | " + " | ".join(LABELS[m] for m in ROWS) + " |",
            "|---|" + "---|" * len(ROWS),
        ]
        for robot in robots:
            stats = _stats(_cells(folder, robot), scenes)
            more.append(f"| {robot} | " + " | ".join(_fmt(stats[m]) for m in ROWS) + " |")
    return "\n".join(lines), "".join(f"\n{line}" for line in more)


def _zero_shot_section(run: Path) -> str:
    """The zero-shot stage's table (``zero_shot/table.md``) and curve, or "" when the run has none."""
    table = run / "zero_shot" / "table.md"
    if not table.is_file():
        return ""
    commit = (run_info(run).get("stage_commits") or {}).get("zero_shot", "unknown")
    lines = [
        "",
        "",
        f"Robots no specialist was trained for: the zero-shot stage (`compass pipeline --zero-shot`, "
        f"run at commit `{commit}`; its files: `zero_shot/` of the run).",
        "",
        table.read_text().strip(),
    ]
    if (run / "zero_shot" / "curve.png").is_file():
        lines += ["", f"![Zero-shot SR against the number of random bodies]({ZERO_SHOT_CURVE.as_posix()})"]
    return "\n".join(lines)


def replace_block(text: str, block: str, where: str) -> str:
    """``text`` with the part between ``BEGIN`` and ``END`` replaced by ``block``."""
    if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
        raise ConfigError(f"{where}: needs one '{BEGIN}' line followed by one '{END}' line")
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    return f"{head}{BEGIN}\n{block}\n{END}{tail}"


def write_report(
    run: Path, cfg: EvalCfg, robots: list[str], files: list[Path], short: tuple[Path, ...] = ()
) -> str:
    """Write the results block into every file of ``files``; returns the whole block.

    The files of ``short`` (e.g. the README) get the default task's table only.
    """
    for f in [*files, *short]:  # all checked before any is written
        if not f.is_file():
            raise ConfigError(f"{f}: no such file to write the results into")
        replace_block(f.read_text(), "", str(f))
    brief, others = _sections(run, cfg, robots)
    zero_shot = _zero_shot_section(run)
    block = brief + others + zero_shot
    curve = run / "zero_shot" / "curve.png"
    for f in files:
        if zero_shot and curve.is_file():
            (f.parent / ZERO_SHOT_CURVE).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(curve, f.parent / ZERO_SHOT_CURVE)
        write_atomic(f, replace_block(f.read_text(), block, str(f)))
    for f in short:
        write_atomic(f, replace_block(f.read_text(), brief, str(f)))
    return block
