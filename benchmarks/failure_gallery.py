r"""Failed episodes of a policy, drawn top-down on the world and its map (a PNG gallery).

Runs the policy (a run folder, or ``teacher`` / ``follower``) on one scene family as the
benchmark does (the run's camera, the default task behind the collision check, or ``--route``
and ``--collision-check off``) until ``--failures`` episodes have failed (only those whose map
route is blocked, with ``--blocked``), then draws each on the simulator's own map picture
(``compass.sim.viz.drawing.map_background``: what blocks the robot, what the building's map
misses, what it shows where nothing stands), with the route planned at the start (green
dashes), the robot's path (blue line) and the goal; under each, the camera image five control
steps before the end, titled with the failure's cause as the benchmark names it
(``compass.eval.failures``; ``--cause`` draws only failures of one cause). Prints one JSON
line with the episode counts, the outcomes of the failures and the count of each cause.

    python benchmarks/failure_gallery.py --policy runs/standard/rl/h1 --embodiment h1 \
        --scene office --blocked --failures 6 --out docs/img/failures_h1_office.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from compass import threads
from compass.eval.evaluate import closed_loop
from compass.eval.failures import CAUSES, FailureProbe
from compass.policies.closed_loop import policy_setup
from compass.presets import DEFAULT_PRESET, PRESETS, get_preset
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import ROUTE_KINDS, SimCfg
from compass.sim.viz.drawing import map_background, map_legend_handles

OUTCOMES = ("success", "collision", "fall", "time_outs")
LOOK_BACK = 5
"""Control steps before the end of the episode whose camera image is shown."""


def collect(
    env: NavVecEnv, policy, failures: int, blocked_only: bool, max_steps: int, cause: str | None = None
) -> list[dict]:
    """Run until ``failures`` episodes (blocked ones with ``blocked_only``, of ``cause`` if given) failed.

    Every episode's record, its failure named as the benchmark names it (``compass.eval.failures``).
    """
    n = env.num_envs
    paths: list[list[np.ndarray]] = [[] for _ in range(n)]
    images: list[list[np.ndarray]] = [[] for _ in range(n)]
    routes: list[np.ndarray | None] = [None] * n
    episodes: list[dict] = []
    obs, _ = env.reset()
    probe = FailureProbe(env)
    probe.record()
    for _ in range(max_steps):
        for i in range(n):
            if int(env.step_count[i]) == 0:
                route = None if env.planner is None else env.planner.paths[i]
                routes[i] = None if route is None else route.copy()
                if env.planner is None:  # the straight line start -> goal
                    routes[i] = np.stack([env.pose[i, :2].numpy(), env.goal[i, :2].numpy()])
                paths[i], images[i] = [], []
            paths[i].append(env.pose[i, :2].numpy().copy())
            images[i] = [*images[i], obs["rgb"][i].numpy().copy()][-(LOOK_BACK + 1) :]
        blocked, instance, goal = env.map_blocked.clone(), env.instance.clone(), env.goal.clone()
        obs, _, _, _, infos = env.step(policy(obs, env))
        for j, i in enumerate(infos["episode"]["env_ids"].tolist() if "episode" in infos else []):
            why = probe.cause(i, infos, j)
            probe.restart(i)
            episodes.append(
                {
                    "outcome": next(k for k in OUTCOMES if infos[k][i]),
                    "cause": why["cause"],
                    "hit_view": why["hit_view"],
                    "blocked": bool(blocked[i]),
                    "path": np.array(paths[i]),
                    "route": routes[i],
                    "instance": int(instance[i]),
                    "goal": goal[i, :2].numpy().copy(),
                    "image": images[i][0],
                }
            )
        probe.record()
        if len(failed(episodes, blocked_only, cause)) >= failures:
            break
    return episodes


def failed(episodes: list[dict], blocked_only: bool, cause: str | None = None) -> list[dict]:
    """The failed episodes (with ``blocked_only``: those whose map route is blocked; of ``cause``)."""
    return [
        e
        for e in episodes
        if e["outcome"] != "success" and (e["blocked"] or not blocked_only) and cause in (None, e["cause"])
    ]


def draw(env: NavVecEnv, shown: list[dict], out: Path) -> None:
    """The gallery: one column per failed episode (top-down above, camera below)."""
    k = len(shown)
    fig, axes = plt.subplots(2, k, figsize=(3.6 * k, 7.4), squeeze=False, layout="constrained")
    for j, e in enumerate(shown):
        inst = env.instances[e["instance"]]
        h, w = inst.omap.shape
        x0, y0, res = inst.omap.origin[0], inst.omap.origin[1], inst.omap.resolution
        ax = axes[0, j]
        ax.imshow(
            map_background(inst, env),
            origin="lower",
            extent=(x0, x0 + w * res, y0, y0 + h * res),
            interpolation="nearest",
        )
        if e["route"] is not None:
            ax.plot(e["route"][:, 0], e["route"][:, 1], "--", color="tab:green", lw=1.2)
        p = e["path"]
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", lw=1.8)
        ax.plot(p[-1, 0], p[-1, 1], "x", color="k", ms=8)
        ax.plot(*e["goal"], "*", color="tab:green", ms=12)
        pts = np.vstack([p, e["goal"][None]])
        c, r = pts.mean(0), max(2.5, np.ptp(pts, 0).max() / 2 + 1.2)
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_aspect("equal")
        view = f" ({e['hit_view'].replace('_', ' ')})" if e["hit_view"] else ""
        ax.set_title(
            f"{e['cause'].replace('_', ' ')}{view}, map route {'blocked' if e['blocked'] else 'clear'}",
            fontsize=10,
        )
        axes[1, j].imshow(e["image"])
        axes[1, j].set_title(f"camera, {LOOK_BACK} steps before the end", fontsize=9)
        axes[1, j].axis("off")
    keys = [
        *map_legend_handles(env),
        plt.Line2D([], [], ls="--", color="tab:green", label="route at the start"),
        plt.Line2D([], [], color="tab:blue", label="robot's path (x: end)"),
    ]
    fig.legend(handles=keys, loc="lower center", ncol=6, fontsize=9, bbox_to_anchor=(0.5, -0.04))
    check = ", behind the collision check" if env.cfg.collision_check else ""
    fig.suptitle(f"{env.embodiment.name} on {env.cfg.scene}: failed episodes{check}", fontsize=12)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80, bbox_inches="tight")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--policy",
        required=True,
        help="a base, specialist or generalist run folder, 'teacher' or 'follower'",
    )
    parser.add_argument("--embodiment", required=True)
    parser.add_argument("--scene", default="office")
    parser.add_argument("--failures", type=int, default=6)
    parser.add_argument("--blocked", action="store_true", help="only episodes whose map route is blocked")
    parser.add_argument(
        "--route",
        choices=ROUTE_KINDS,
        default=None,
        help="SimCfg.route (default: the one the policy was trained on)",
    )
    parser.add_argument(
        "--cause", default=None, help=f"only failures of this cause: one of {', '.join(CAUSES)}"
    )
    parser.add_argument(
        "--collision-check",
        choices=("on", "off"),
        default="on",
        help="drive behind the simulator's collision check, as the benchmark's default task does (default: on)",
    )
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=4000)
    parser.add_argument("--out", type=Path, default=Path("failures.png"))
    args = parser.parse_args()
    if args.failures < 1:
        parser.error(f"--failures must be >= 1, got {args.failures}")
    if args.cause is not None and args.cause not in CAUSES:
        parser.error(f"--cause: unknown cause '{args.cause}' (known: {', '.join(CAUSES)})")
    threads.configure(None)
    try:
        _, factory, camera, trained_route = policy_setup(args.policy)
    except ValueError as err:  # no such run folder, or not one a policy loads from
        parser.error(f"--policy: {err}")
    cfg = SimCfg(
        num_envs=args.num_envs,
        scene=args.scene,
        embodiment=args.embodiment,
        pool_size=get_preset(args.preset).eval.pool_size,
        camera=camera or get_preset(args.preset).camera,  # a run's own; the preset's for the references
        seed=args.seed,
        route=args.route or trained_route,
        collision_check=args.collision_check == "on",
    )
    env = NavVecEnv(cfg)
    policy = closed_loop(factory(env))
    with torch.no_grad():
        episodes = collect(env, policy, args.failures, args.blocked, args.max_steps, args.cause)
    shown = failed(episodes, args.blocked, args.cause)[: args.failures]
    blocked = [e for e in episodes if e["blocked"]]
    print(
        json.dumps(
            {
                "policy": args.policy,
                "embodiment": args.embodiment,
                "scene": args.scene,
                "collision_check": cfg.collision_check,
                "episodes": len(episodes),
                "blocked": len(blocked),
                "blocked_successes": sum(e["outcome"] == "success" for e in blocked),
                "shown": len(shown),
                "shown_outcomes": {k: sum(e["outcome"] == k for e in shown) for k in OUTCOMES[1:]},
                "causes": {c: sum(e["cause"] == c for e in episodes) for c in CAUSES},
                "out": str(args.out),
            }
        )
    )
    if shown:
        draw(env, shown, args.out)


if __name__ == "__main__":
    main()
