"""Drawing an episode's task: a start and a goal pose in one scene instance.

``sample_task`` draws a collision-free start and a goal the robot can reach from it (in the
same connected free space, a distance in range away). ``draw_task`` picks the episode's scene
instance and, with ``SimCfg.blocked_share``, redraws the task in that instance until its first
route, planned on the building's map, is blocked or clear as drawn. Both draw from the
``numpy.random.Generator`` they are given, in a fixed order, so a seed fixes every task.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from compass.config import ConfigError
from compass.sim.instances import SceneInstance
from compass.sim.planner import RoutePlanner
from compass.sim.simcfg import SimCfg

START_TRIES = 50
"""Starts drawn before an instance is declared too small or too split for a task."""
GOAL_CANDIDATES = 64
"""Goal candidates drawn round each start; the first reachable one is the goal."""


@dataclass(frozen=True)
class Task:
    """One episode's task, in the scene frame of its instance."""

    instance: int
    """Index of the scene instance in the pool."""
    start: np.ndarray
    """(3,) float64 start pose (x, y, yaw)."""
    goal: np.ndarray
    """(3,) float64 goal pose (x, y, yaw)."""
    map_blocked: bool | None
    """Whether the first route, planned when the task was drawn, runs into something the
    building's map misses; None when it was not planned (it is planned when first observed)."""


def sample_task(
    rng: np.random.Generator,
    inst: SceneInstance,
    distance_range: tuple[float, float],
    heading_spread: float | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A collision-free start pose and a reachable goal pose ``distance_range`` m away (scene frame).

    The start yaw is uniform, or the bearing to the goal +- ``heading_spread`` (radians); the
    goal yaw is uniform. None when ``START_TRIES`` starts found no goal.
    """
    omap = inst.omap
    h, w = omap.shape
    for _ in range(START_TRIES):
        cell = int(inst.valid_cells[rng.integers(inst.valid_cells.size)])
        r, c = divmod(cell, w)
        start = omap.cell_to_world(r, c)
        comp = inst.components[r, c]
        d = rng.uniform(*distance_range, GOAL_CANDIDATES)
        a = rng.uniform(-np.pi, np.pi, GOAL_CANDIDATES)
        cand = start + np.stack([d * np.cos(a), d * np.sin(a)], axis=1)
        gr, gc = omap.world_to_cell(cand)
        inside = (gr >= 0) & (gr < h) & (gc >= 0) & (gc < w)
        ok = np.zeros(GOAL_CANDIDATES, dtype=bool)
        flat = gr[inside] * w + gc[inside]
        ok[inside] = inst.valid_mask[flat] & (inst.components.ravel()[flat] == comp)
        if ok.any():
            k = int(np.argmax(ok))
            goal = omap.cell_to_world(gr[k], gc[k])
            yaws = rng.uniform(-np.pi, np.pi, 2)
            yaw = yaws[0]
            if heading_spread is not None:
                bearing = np.arctan2(goal[1] - start[1], goal[0] - start[0])
                yaw = bearing + yaws[0] / np.pi * heading_spread
            return np.array([*start, yaw]), np.array([*goal, yaws[1]])
    return None


def draw_task(
    rng: np.random.Generator,
    instances: Sequence[SceneInstance],
    cfg: SimCfg,
    distance_range: tuple[float, float],
    *,
    planner: RoutePlanner | None,
    env_id: int,
    robot: str,
) -> Task:
    """Draw env ``env_id``'s next task: its scene instance, then a start and goal in it.

    With ``cfg.blocked_share``, the episode is first drawn to be blocked or clear, and the
    task is redrawn in the same instance (up to ``cfg.blocked_tries`` times) until its first
    route, planned by ``planner`` for ``env_id``, agrees; the planner keeps the last plan.
    ``robot`` names the embodiment in the error raised when an instance holds no task.
    """
    share = cfg.blocked_share
    want = None if share is None else bool(rng.random() < share)
    inst = int(rng.integers(len(instances)))  # tasks are redrawn, the scene is not
    blocked = None
    for _ in range(1 if want is None else cfg.blocked_tries):
        task = sample_task(rng, instances[inst], distance_range, cfg.start_heading_spread)
        if task is None:
            raise ConfigError(
                f"scene '{cfg.scene}' (instance {inst}): found no start with a reachable goal "
                f"{cfg.goal_min_distance:g}-{cfg.goal_max_distance:g} m away in {START_TRIES} tries; "
                f"its free space is too small or too split for {robot}"
            )
        start, goal = task
        if want is None:
            break
        assert planner is not None, "blocked_share needs a route planner"
        blocked = instances[inst].path_blocked(planner.plan(env_id, start, goal, inst))
        if blocked == want:
            break
    return Task(inst, start, goal, blocked)
