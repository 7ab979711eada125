"""The zero-shot report: left-out generalists beside each robot's base and own specialist.

``write_zero_shot_report`` reads result files (``compass.eval.cells``) and writes
``table.md`` (mean SR ± standard error per robot and body count, the largest count's mean
over distillation seeds, the goals judged on that mean, and the estimated embedding beside
the declared one), ``results.json`` (the same
numbers) and ``curve.png`` (zero-shot SR against the number of random training bodies,
physical vs one-hot embedding; one seed).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from compass.eval.benchmark import MeanSR, failures_removed, mean_sr_se, paired_difference
from compass.files import save_figure, write_atomic

KIND_LABELS = {"physical": "physical e", "onehot": "one-hot e (nearest slot)"}


@dataclass(frozen=True)
class ZeroShotRow:
    """One left-out robot: its base's and own specialist's result files, and its generalists'."""

    robot: str
    base: Path
    specialist: Path | None
    """None for a robot no specialist is trained for (digit)."""
    generalists: dict[tuple[str, int], Path] = field(default_factory=dict)
    """(embedding, body count) -> result file (the first distillation seed)."""
    seeds: dict[str, list[Path]] = field(default_factory=dict)
    """embedding -> result files of the largest count's generalists, one per distillation seed."""
    shared: Path | None = None
    """With ``ZeroShotCfg.body_policy`` ``shared``: the residual policy shared by the random bodies,
    driving this robot itself (it saw none of the shipped robots)."""
    estimated: list[Path] = field(default_factory=list)
    """The physical-e generalists of ``seeds`` (same order) on the body estimator's estimated
    embedding (``ZeroShotCfg.estimated``)."""


Stat = Callable[[Path | None], MeanSR | None]
"""A result file's ``mean_sr_se`` over the report's families."""


def seed_mean(paths: list[Path], stat: Stat) -> MeanSR | None:
    """Mean SR over distillation seeds and its SE (one seed: its own; None if any is missing).

    SE² = sd² / k + mean(SE_i²): the seeds' spread (sd of their SRs, over k seeds) for the
    distillation's luck, plus the files' own binomial SEs for the tasks', which every seed
    shares (all are evaluated on the same seeded tasks), so no number of seeds averages it out.
    """
    vals = [stat(p) for p in paths]
    if not vals or any(v is None for v in vals):
        return None
    if len(vals) == 1:
        return vals[0]
    got = [v for v in vals if v is not None]
    k = len(got)
    mean = sum(v.sr for v in got) / k
    var_seeds = sum((v.sr - mean) ** 2 for v in got) / (k - 1)
    var_tasks = sum(v.se**2 for v in got) / k
    return MeanSR(mean, math.sqrt(var_seeds / k + var_tasks))


def _top(row: ZeroShotRow, kind: str, top: int, stat: Stat) -> MeanSR | None:
    """The largest count's generalist of ``kind``: its mean over seeds (a row without seeds: its one file)."""
    paths = row.seeds.get(kind)
    return seed_mean(paths, stat) if paths else stat(row.generalists.get((kind, top)))


def _cell(v: MeanSR | None) -> str:
    return "–" if v is None else str(v)


REMOVED_GOAL = 0.5
"""Share of its base's failures a left-out robot's physical-e generalist should remove."""
OF_SPECIALIST_GOAL = 0.95
"""Share of the robot's own specialist's SR it should reach."""
PHYSICAL_GAIN_GOAL = 0.03
"""Physical − one-hot e, mean over the left-out robots, that the embedding should earn (and beyond its SE)."""
ESTIMATE_TOLERANCE = 0.02
"""The estimated embedding may cost at most this much SR against the declared one."""


def _seed_count(rows: list[ZeroShotRow]) -> int:
    return max((len(p) for row in rows for p in row.seeds.values()), default=1)


def _seed_lines(rows: list[ZeroShotRow], stat: Stat, top: int) -> list[str]:
    """The largest count's generalists over their distillation seeds: mean ± SE and each seed."""
    k = _seed_count(rows)
    if k <= 1:
        return []
    head = " | ".join(f"{KIND_LABELS[kind]}: mean ± SE | each seed" for kind in KIND_LABELS)
    lines = [
        "",
        f"On {top} bodies over {k} distillation seeds (SE² = sd²/{k} over the seeds + the mean of "
        "their own SE², for the tasks all seeds share):",
        "",
        f"| robot | base | own specialist | {head} |",
        "|---|---|---|" + "---|---|" * len(KIND_LABELS),
    ]
    for row in rows:
        cells = []
        for kind in KIND_LABELS:
            each = [stat(p) for p in row.seeds.get(kind, [])]
            cells += [
                _cell(seed_mean(row.seeds.get(kind, []), stat)),
                " / ".join("–" if v is None else f"{100 * v.sr:.1f}" for v in each) or "–",
            ]
        lines.append(
            f"| {row.robot} | {_cell(stat(row.base))} | {_cell(stat(row.specialist))} | "
            + " | ".join(cells)
            + " |"
        )
    return lines


def _goal_lines(rows: list[ZeroShotRow], stat: Stat, top: int) -> list[str]:
    """Each robot's physical-e generalist on ``top`` bodies (mean over seeds) against the stage's goals.

    The goals: it removes >= ``REMOVED_GOAL`` of its base's failures, reaches >= ``OF_SPECIALIST_GOAL``
    of the robot's own specialist and is never below its base by more than one SE; over the
    robots, physical e beats one-hot e by >= ``PHYSICAL_GAIN_GOAL`` and by more than its SE.
    """
    k = _seed_count(rows)
    over = f", mean over {k} distillation seeds" if k > 1 else ""
    lines = [
        "",
        f"Goals, physical e on {top} bodies{over} (difference SE: both SEs combined as if independent; the "
        "two share seeded tasks, so this SE is, if anything, too large):",
        "",
        f"| robot | zero-shot − base | base failures removed | ≥ {100 * REMOVED_GOAL:.0f} % | "
        f"zero-shot / specialist | ≥ {OF_SPECIALIST_GOAL:.2f} | below base by > 1 SE |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        gen = _top(row, "physical", top, stat)
        base = stat(row.base)
        spec = stat(row.specialist)
        if gen is None or base is None:
            lines.append(f"| {row.robot} | – | – | – | – | – | – |")
            continue
        diff = gen.sr - base.sr
        se = math.hypot(gen.se, base.se)
        removed = failures_removed(base.sr, gen.sr)
        removed_cell = "–" if removed is None else f"{100 * removed:.0f} %"
        removed_ok = "–" if removed is None else ("met" if removed >= REMOVED_GOAL - 1e-9 else "missed")
        ratio = "–" if spec is None or spec.sr == 0 else f"{gen.sr / spec.sr:.2f}"
        ratio_ok = (
            "–"
            if spec is None or spec.sr == 0
            else ("met" if gen.sr >= OF_SPECIALIST_GOAL * spec.sr - 1e-9 else "missed")
        )
        below = "yes" if diff < -se else "no"
        lines.append(
            f"| {row.robot} | {100 * diff:+.1f} | {removed_cell} | {removed_ok} | {ratio} | {ratio_ok} | {below} |"
        )
    both = [
        (p, o)
        for row in rows
        if (p := _top(row, "physical", top, stat)) is not None
        and (o := _top(row, "onehot", top, stat)) is not None
    ]
    if both:
        gap = sum(p.sr - o.sr for p, o in both) / len(both)
        gap_se = math.sqrt(sum(p.se**2 + o.se**2 for p, o in both)) / len(both)
        seeds = f"{k} distillation seeds and " if k > 1 else ""
        ok = "met" if gap >= PHYSICAL_GAIN_GOAL - 1e-9 and gap > gap_se else "missed"
        lines += [
            "",
            f"Physical − one-hot e on {top} bodies, mean over {seeds}{len(both)} robots: "
            f"{100 * gap:+.1f} ± {100 * gap_se:.1f} points "
            f"(goal ≥ +{100 * PHYSICAL_GAIN_GOAL:.0f} and beyond its SE: {ok}).",
        ]
    return lines


def _shared_lines(rows: list[ZeroShotRow], stat: Stat) -> list[str]:
    """The residual policy shared by the random bodies, run on each left-out robot itself."""
    if all(row.shared is None for row in rows):
        return []
    lines = [
        "",
        "The residual policy shared by the random bodies (trained on none of these robots), driving each "
        "robot itself with its physical embedding:",
        "",
        "| robot | base | own specialist | shared residual | − base |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        base, spec, shared = stat(row.base), stat(row.specialist), stat(row.shared)
        diff = "–" if shared is None or base is None else f"{100 * (shared.sr - base.sr):+.1f}"
        lines.append(f"| {row.robot} | {_cell(base)} | {_cell(spec)} | {_cell(shared)} | {diff} |")
    return lines


def estimate_gap(row: ZeroShotRow, scenes: list[str]) -> tuple[float, float, int] | None:
    """Estimated − declared embedding SR (a fraction), its SE and the trials that changed outcome.

    The mean over distillation seeds of each seed's paired difference (same trials); its SE
    combines the seeds' paired SEs as if independent. None unless every seed has both cells.
    """
    declared = row.seeds.get("physical", [])
    if not row.estimated or len(declared) != len(row.estimated):
        return None
    pairs = zip(declared, row.estimated, strict=True)
    diffs = [paired_difference(d.with_suffix(".csv"), e.with_suffix(".csv"), scenes) for d, e in pairs]
    got = [d for d in diffs if d is not None]
    if len(got) != len(diffs):
        return None
    k = len(got)
    return sum(d.diff for d in got) / k, math.sqrt(sum(d.se**2 for d in got)) / k, sum(d.changed for d in got)


def _estimate_lines(rows: list[ZeroShotRow], stat: Stat, scenes: list[str]) -> list[str]:
    """The physical-e generalists on the estimated embedding beside the declared one."""
    if all(not row.estimated for row in rows):
        return []
    k = max(len(row.estimated) for row in rows)
    lines = [
        "",
        f"The physical-e generalists on the body estimator's running estimate of each robot's dynamic "
        f"fields (speed limits, lag, acceleration, delay, noise) instead of the declared ones "
        f"(mean over {k} distillation seeds; the difference paired trial by trial):",
        "",
        f"| robot | declared e | estimated e | estimated − declared | trials changed | "
        f"no more than {100 * ESTIMATE_TOLERANCE:.0f} points below |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        declared = seed_mean(row.seeds.get("physical", []), stat)
        est = seed_mean(row.estimated, stat)
        gap = estimate_gap(row, scenes)
        if gap is None:
            lines.append(f"| {row.robot} | {_cell(declared)} | {_cell(est)} | – | – | – |")
            continue
        diff, se, changed = gap
        ok = "met" if diff >= -ESTIMATE_TOLERANCE - 1e-9 else "missed"
        lines.append(
            f"| {row.robot} | {_cell(declared)} | {_cell(est)} | {100 * diff:+.1f} ± {100 * se:.1f} | {changed} | {ok} |"
        )
    return lines


def write_zero_shot_report(
    out_dir: Path, scenes: list[str], trials: int, counts: list[int], rows: list[ZeroShotRow]
) -> Path:
    """table.md, results.json and curve.png in ``out_dir``; returns the table's path."""
    stat: Stat = functools.cache(lambda path: mean_sr_se(path, scenes))  # each file read once
    kinds = list(KIND_LABELS)
    cols = [(k, n) for k in kinds for n in counts]
    lines = [
        f"### Zero-shot generalists on robots they never saw (mean SR % over {', '.join(scenes)} ± SE)",
        "",
        f"Each generalist: the shipped specialists' datasets without that robot's, plus the first n random "
        f"bodies'; {trials} trials per family (base and specialist: the main evaluation's).",
        "",
        "| robot | base | own specialist | " + " | ".join(f"{KIND_LABELS[k]}, n={n}" for k, n in cols) + " |",
        "|---|---|---|" + "---|" * len(cols),
    ]
    records: list[dict[str, Any]] = []
    for row in rows:
        base, spec = stat(row.base), stat(row.specialist)
        gens = {c: stat(row.generalists.get(c)) for c in cols}
        lines.append(
            f"| {row.robot} | {_cell(base)} | {_cell(spec)} | "
            + " | ".join(_cell(gens[c]) for c in cols)
            + " |"
        )
        for model, v, n in [
            ("base", base, None),
            ("specialist", spec, None),
            ("shared", stat(row.shared), None),
        ] + [(f"generalist-{k}", gens[(k, c)], c) for k, c in cols]:
            if v is not None:
                records.append({"robot": row.robot, "model": model, "bodies": n, "mean_sr": v.sr, "se": v.se})
        for kind, paths in row.seeds.items():
            if len(paths) > 1 and (v := seed_mean(paths, stat)) is not None:
                each = [s.sr for p in paths if (s := stat(p)) is not None]
                records.append(
                    {"robot": row.robot, "model": f"generalist-{kind}-seed-mean", "bodies": max(counts),
                     "mean_sr": v.sr, "se": v.se, "seeds": each}
                )  # fmt: skip
    lines += _seed_lines(rows, stat, max(counts))
    lines += _goal_lines(rows, stat, max(counts))
    lines += _shared_lines(rows, stat)
    lines += _estimate_lines(rows, stat, scenes)
    for row in rows:
        if (gap := estimate_gap(row, scenes)) is not None and (
            v := seed_mean(row.estimated, stat)
        ) is not None:
            records.append(
                {"robot": row.robot, "model": "generalist-physical-estimated-seed-mean", "bodies": max(counts),
                 "mean_sr": v.sr, "se": v.se, "minus_declared": gap[0], "minus_declared_se": gap[1]}
            )  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(
        out_dir / "results.json",
        json.dumps({"scenes": scenes, "trials": trials, "rows": records}, indent=2) + "\n",
    )
    _curve(out_dir / "curve.png", rows, stat, counts)
    return write_atomic(out_dir / "table.md", "\n".join(lines) + "\n")  # last: the stage's done mark


def _curve(path: Path, rows: list[ZeroShotRow], stat: Stat, counts: list[int]) -> None:
    """Mean zero-shot SR against the body count, one line per embedding, every line over one robot set.

    The set: the robots with a result at every point (all robots, if none has them all); the
    base's and the specialists' means are over the same robots (the specialists': those of
    them that have one), and the legend says how many.
    """

    def sr(file: Path | None) -> float | None:
        v = stat(file)
        return None if v is None else v.sr

    points = [(k, n) for k in KIND_LABELS for n in counts]
    common = [r for r in rows if all(sr(r.generalists.get(p)) is not None for p in points)] or rows
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    for kind, style in (("physical", "-o"), ("onehot", "--s")):
        xs, ys = [], []
        for n in counts:
            vals = [v for r in common if (v := sr(r.generalists.get((kind, n)))) is not None]
            if vals:
                xs.append(n)
                ys.append(sum(vals) / len(vals))
        ax.plot(xs, ys, style, label=f"generalist, {KIND_LABELS[kind]}")
    for model, style in (("base", ":"), ("specialist", "-.")):
        vals = [v for r in common if (v := sr(r.base if model == "base" else r.specialist)) is not None]
        if vals:
            ax.axhline(
                sum(vals) / len(vals),
                linestyle=style,
                color="gray",
                label=f"{model} (own robot), {len(vals)} robots",
            )
    ax.set_title(f"left out: {', '.join(r.robot for r in common)}", fontsize=9)
    ax.set_xlabel("random bodies in training (beside the shipped robots left in)")
    ax.set_ylabel("mean SR on the left-out robot")
    ax.set_ylim(0, 1)
    ax.set_xticks(counts)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
