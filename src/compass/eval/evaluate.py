"""Closed-loop evaluation: success rate (SR) and weighted travel time (WTT) per scene.

A policy sees only what a robot has (``POLICY_KEYS``: camera, speed, route, goal heading,
previous action); privileged observations are removed before it is called. WTT follows
the authors: (sum of travel times of successful trials) / SR, which equals trials x the
mean travel time of the successes; it is stored scaled to 640 trials (the paper's count)
as ``wtt`` so that cells with different trial counts compare, with ``mean_success_time``
beside it.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from compass import threads
from compass.eval.config import TASK_DRAW
from compass.eval.failures import FailureProbe
from compass.files import atomic_output
from compass.policies.closed_loop import Policy
from compass.progress import progress_bar
from compass.sim.env import POLICY_KEYS, SENSOR_KEYS, NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg

PAPER_TRIALS = 640


def cell_label(embodiment: str, scene: str) -> str:
    """The progress label of an evaluation cell: ``eval h1/office``, file names for paths."""
    return f"eval {Path(embodiment).stem}/{Path(scene).name}"


def _takes_ids(policy: Policy) -> bool:
    return "ids" in inspect.signature(policy.act).parameters


class PolicyView(Mapping[str, torch.Tensor]):
    """Read-only view of an observation dict that only exposes ``POLICY_KEYS`` (+ ``sensors``).

    ``sensors``: the ``SENSOR_KEYS`` the policy declares it reads (``sensors_of``), e.g.
    ``("depth",)`` for a specialist whose actor sees the depth image.
    """

    def __init__(self, obs: Mapping[str, torch.Tensor], sensors: Sequence[str] = ()):
        self._obs = obs
        self._keys = (*POLICY_KEYS, *sensors)

    def __getitem__(self, key: str) -> torch.Tensor:
        if key not in self._keys:
            raise KeyError(f"'{key}' is privileged: a deployed policy cannot read it")
        return self._obs[key]

    def __iter__(self) -> Iterator[str]:
        return iter(k for k in self._keys if k in self._obs)

    def __len__(self) -> int:
        return sum(1 for k in self._keys if k in self._obs)


def sensors_of(policy: object) -> tuple[str, ...]:
    """The sensor keys beyond ``POLICY_KEYS`` that ``policy`` reads (its ``sensors``, default none).

    Checked once per policy here, not on every step's ``PolicyView``.
    """
    sensors = tuple(getattr(policy, "sensors", ()))
    unknown = set(sensors) - set(SENSOR_KEYS)
    if unknown:
        raise KeyError(f"{sorted(unknown)}: not sensors a robot can have (those are {SENSOR_KEYS})")
    return sensors


@dataclass
class SceneResult:
    """One cell of the results table."""

    scene: str
    trials: int
    sr: float
    wtt: float | None
    mean_success_time: float | None
    collision_rate: float
    fall_rate: float
    timeout_rate: float
    route_blocked_rate: float | None = None
    """Share of trials whose straight start->goal line is blocked (the goal needs a detour)."""
    sr_route_clear: float | None = None
    """SR on the trials whose straight line is clear (None: no such trial)."""
    sr_route_blocked: float | None = None
    """SR on the trials whose straight line is blocked (None: no such trial)."""
    map_blocked_rate: float | None = None
    """Share of trials whose first route, planned on the building's map, runs into something
    the map misses (None: the route was not planned on that map)."""
    sr_map_clear: float | None = None
    """SR on the trials whose map route is clear."""
    sr_map_blocked: float | None = None
    """SR on the trials whose map route runs into an unmapped obstacle."""
    route: str = "planned"
    """The route the policy saw (``SimCfg.route``)."""
    collision_check: bool = False
    """Whether the robot was driven behind the simulator's collision check (``SimCfg.collision_check``)."""
    checks_replaced: float | None = None
    """With the collision check: mean commands per trial that it replaced."""
    recoveries: float | None = None
    """With ``SimCfg.recovery``: mean backing-up recoveries per trial."""
    replans: float | None = None
    """With the replanned route: mean replans per trial (plans after the first)."""
    route_flips: float | None = None
    """With the replanned route: mean replans per trial whose new path left the old one."""
    causes: dict[str, float] | None = None
    """Share of the trials per failure cause (``compass.eval.failures.CAUSES``), those > 0."""
    task_draw: str = TASK_DRAW
    """How this cell's tasks were drawn (``TASK_DRAW``); cells of older versions have none, and
    their trials are not paired with any other's."""


def weighted_travel_time(
    success_times: list[float], trials: int, scale_to: int = PAPER_TRIALS
) -> float | None:
    """WTT = sum(success travel times) / SR, scaled from ``trials`` to ``scale_to`` trials."""
    if not success_times:
        return None
    sr = len(success_times) / trials
    return float(sum(success_times) / sr * scale_to / trials)


def evaluate_scene(
    make_policy: Callable[[NavVecEnv], Policy],
    embodiment: str,
    scene: str,
    trials: int,
    num_envs: int = 16,
    seed: int = 0,
    camera: CameraCfg | None = None,
    pool_size: int = 8,
    show_progress: bool = True,
    episode_length: int | None = None,
    route: str = "replanned",
    map_mismatch: float | None = None,
    goal_distance: tuple[float, float] | None = None,
    collision_check: bool = False,
    recovery: bool = False,
) -> tuple[SceneResult, list[dict[str, Any]]]:
    """Run ``trials`` episodes on a batch of ``num_envs`` envs.

    Env i counts its first ``trials // num_envs`` episodes (one more for the first
    ``trials % num_envs`` envs), whatever their outcome, so short episodes are not favoured;
    as each env draws its tasks from its own stream (``NavVecEnv.task_rngs``), trial
    ``k * n + i`` (env i's k-th) is the same task for every policy on the same cell, and two
    policies' per-trial outcomes pair (``benchmarks/paired_sr.py``). An env that has run its
    trials is parked (frozen, not rendered, and skipped by a policy whose ``act`` takes
    ``ids``), so the end of the batch costs only the envs still running.
    ``episode_length`` (control steps) overrides the simulator's time-out (256 steps, 25.6 s);
    ``route`` is the simulator's route (``SimCfg.route``: ``replanned`` on the building's map
    plus what the robot senses, the default task; ``planned`` once on that map; ``oracle``; or
    the paper's ``straight`` line) and ``map_mismatch`` the share of movable objects that map
    misses (None: the family's default). ``goal_distance`` overrides the simulator's range of
    start-goal distances, m (a small scene whose every task must take one turn).
    ``collision_check``: the robot is driven behind the simulator's collision check
    (``SimCfg.collision_check``); ``recovery``: with Nav2's progress checker and backing-up
    recovery too (``SimCfg.recovery``).
    """
    n = min(num_envs, trials)
    cfg = SimCfg(
        num_envs=n,
        scene=scene,
        embodiment=embodiment,
        pool_size=pool_size,
        camera=camera or CameraCfg(),
        seed=seed,
        final_observation=False,
        route=route,  # type: ignore[arg-type]
        map_mismatch=map_mismatch,
        collision_check=collision_check,
        recovery=recovery,
    )
    if episode_length is not None:
        cfg = replace(cfg, episode_length=episode_length)
    if goal_distance is not None:
        cfg = replace(cfg, goal_min_distance=goal_distance[0], goal_max_distance=goal_distance[1])
    env = NavVecEnv(cfg)
    policy = make_policy(env)
    takes_ids = _takes_ids(policy)
    sensors = sensors_of(policy)
    if "scan" in sensors:
        env.enable_scan()
    quota = [trials // n + (i < trials % n) for i in range(n)]
    """Episodes env i counts: its first ones, whatever their outcome (``NavVecEnv.task_rngs``
    fixes env i's k-th task, so trial k * n + i is the same task for every policy)."""
    ran = [0] * n
    counting = torch.ones(n, dtype=torch.bool)
    records: list[dict[str, Any]] = []
    obs, _ = env.reset()
    probe = FailureProbe(env)
    probe.record()
    policy.reset(torch.ones(n, dtype=torch.bool))
    bar = progress_bar(show=show_progress, total=trials, desc=cell_label(embodiment, scene), leave=False)
    while counting.any():
        threads.adapt()
        view = PolicyView(obs, sensors)
        with torch.no_grad():
            if takes_ids and not counting.all():
                actions = policy.act(view, ids=torch.nonzero(counting).flatten())  # type: ignore[call-arg]
            else:
                actions = policy.act(view)
        obs, _, term, trunc, info = env.step(actions)
        done = term | trunc
        if done.any():
            ep = info["episode"]
            finished = torch.zeros(n, dtype=torch.bool)
            for j, i in enumerate(ep["env_ids"].tolist()):
                if not counting[i]:
                    continue
                records.append(
                    {
                        "scene": scene,
                        "embodiment": embodiment,
                        "trial": ran[i] * n + i,
                        "success": bool(info["success"][i]),
                        "collision": bool(info["collision"][i]),
                        "fall": bool(info["fall"][i]),
                        "timeout": bool(info["time_outs"][i]),
                        "travel_time": float(ep["travel_time"][j]),
                        "return": float(ep["return"][j]),
                        "route_blocked": bool(ep["route_blocked"][j]),
                        "map_blocked": bool(ep["map_blocked"][j]),
                        "replans": int(ep["replans"][j]) if "replans" in ep else None,
                        "route_flips": int(ep["route_flips"][j]) if "route_flips" in ep else None,
                        "checks_replaced": int(ep["checks_replaced"][j]) if "checks_replaced" in ep else None,
                        **({"recoveries": int(ep["recoveries"][j])} if "recoveries" in ep else {}),
                        **probe.cause(i, info, j),
                    }
                )
                bar.update(1)
                ran[i] += 1
                if ran[i] >= quota[i]:
                    finished[i] = True
            if finished.any():
                counting &= ~finished
                env.park(finished)
            policy.reset(done)
            for i in torch.nonzero(done).flatten().tolist():
                probe.restart(i)
        probe.record()
    bar.close()
    env.close()
    records.sort(key=lambda r: r["trial"])
    k = len(records)
    times = [r["travel_time"] for r in records if r["success"]]
    result = SceneResult(
        scene=scene,
        trials=k,
        sr=len(times) / k,
        wtt=weighted_travel_time(times, k),
        mean_success_time=float(np.mean(times)) if times else None,
        collision_rate=sum(r["collision"] for r in records) / k,
        fall_rate=sum(r["fall"] for r in records) / k,
        timeout_rate=sum(r["timeout"] for r in records) / k,
        **_route_split(records),
        route=route,
        collision_check=collision_check,
        checks_replaced=_mean([r["checks_replaced"] for r in records]) if collision_check else None,
        recoveries=_mean([r["recoveries"] for r in records]) if recovery else None,
        replans=_mean([r["replans"] for r in records]),
        route_flips=_mean([r["route_flips"] for r in records]),
        causes=cause_shares(records),
        task_draw=TASK_DRAW,
    )
    return result, records


def cause_shares(records: list[dict[str, Any]]) -> dict[str, float]:
    """Share of ``records`` per failure cause (failed trials only; ``unknown``: no cause recorded)."""
    failed = [r.get("cause") or "unknown" for r in records if not r["success"]]
    return {c: failed.count(c) / len(records) for c in sorted(set(failed))} if records else {}


def _mean(values: list[Any]) -> float | None:
    """Mean of ``values``; None if any is None (not measured for this route kind) or none."""
    if not values or any(v is None for v in values):
        return None
    return float(np.mean(values))


def _route_split(records: list[dict[str, Any]]) -> dict[str, float | None]:
    """Shares of blocked straight lines / map routes, and the SR on clear and blocked ones.

    The map split (``map_blocked_rate``, ``sr_map_clear``, ``sr_map_blocked``) is by whether the
    building's map route runs into something the map misses, whatever route the policy saw
    (None for trials recorded before it was flagged for every route kind).
    """
    out: dict[str, float | None] = {}
    for key, prefix in (("route_blocked", "route"), ("map_blocked", "map")):
        flags = [r.get(key) for r in records]
        if not records or any(f is None for f in flags):
            out.update(
                {f"{prefix}_blocked_rate": None, f"sr_{prefix}_clear": None, f"sr_{prefix}_blocked": None}
            )
            continue
        blocked = [r["success"] for r, f in zip(records, flags, strict=True) if f]
        clear = [r["success"] for r, f in zip(records, flags, strict=True) if not f]
        out[f"{prefix}_blocked_rate"] = len(blocked) / len(records)
        out[f"sr_{prefix}_clear"] = float(np.mean(clear)) if clear else None
        out[f"sr_{prefix}_blocked"] = float(np.mean(blocked)) if blocked else None
    return out


def evaluate(
    make_policy: Callable[[NavVecEnv], Policy],
    policy_name: str,
    embodiment: str,
    scenes: list[str],
    trials: int,
    out: str | Path | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Evaluate on several scene families; optionally write the JSON result file."""
    results, all_records = [], []
    for scene in scenes:
        res, recs = evaluate_scene(make_policy, embodiment, scene, trials, **kwargs)
        results.append(asdict(res))
        all_records += recs
    report = {"policy": policy_name, "embodiment": embodiment, "results": results}
    if out is not None:
        write_report(report, all_records, Path(out))
    report["records"] = all_records
    return report


def write_report(report: dict[str, Any], records: list[dict[str, Any]], out: Path) -> None:
    """The JSON report (``policy``, ``embodiment``, ``results``) atomically, and its per-trial CSV."""
    with atomic_output(out) as tmp:
        tmp.write_text(json.dumps(report, indent=1))
    write_trials_csv(records, out.with_suffix(".csv"))


def closed_loop(policy: Policy) -> Callable[[Mapping[str, torch.Tensor], NavVecEnv], torch.Tensor]:
    """A reset/act policy as the ``(obs, env) -> commands`` callable that videos use.

    Envs whose episode just started (step count 0) get their recurrent state reset first,
    and the policy sees only the robot-side observations, as in ``evaluate``.
    """

    def act(obs: Mapping[str, torch.Tensor], env: NavVecEnv) -> torch.Tensor:
        fresh = env.step_count == 0
        if fresh.any():
            policy.reset(fresh)
        with torch.no_grad():
            return policy.act(PolicyView(obs, sensors))

    sensors = sensors_of(policy)
    return act


def write_trials_csv(records: list[dict[str, Any]], path: Path) -> None:
    """Per-trial rows (scene, trial, success, collision, fall, timeout, travel time, return, route blocked), atomically."""
    import csv

    if not records:
        return
    with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)


def _pct(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{100 * value:.{digits}f}%"


def format_table(report: Mapping[str, Any]) -> str:
    """A small Markdown table of one evaluation report."""
    lines = [
        f"policy {report['policy']} on {report['embodiment']}",
        "| scene | route | trials | SR | WTT (640) | mean t_s | coll | fall | timeout | line blocked | SR clear / blocked "
        "| map route blocked | SR clear / blocked |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["results"]:
        wtt = "–" if r["wtt"] is None else f"{r['wtt']:.0f}"
        mt = "–" if r["mean_success_time"] is None else f"{r['mean_success_time']:.1f}"
        rates = " | ".join(f"{100 * r[k]:.0f}%" for k in ("collision_rate", "fall_rate", "timeout_rate"))
        split = " / ".join(_pct(r.get(k)) for k in ("sr_route_clear", "sr_route_blocked"))
        msplit = " / ".join(_pct(r.get(k)) for k in ("sr_map_clear", "sr_map_blocked"))
        lines.append(
            f"| {r['scene']} | {r.get('route', 'straight')} | {r['trials']} | {100 * r['sr']:.1f}% | {wtt} | {mt} "
            f"| {rates} | {_pct(r.get('route_blocked_rate'), 0)} | {split} "
            f"| {_pct(r.get('map_blocked_rate'), 0)} | {msplit} |"
        )
    return "\n".join(lines)
