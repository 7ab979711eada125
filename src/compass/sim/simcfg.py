"""The simulator's configuration: ``SimCfg`` (``compass.sim.env.NavVecEnv``) and its camera's ``CameraCfg``.

Light to import (numpy, no torch or numba): presets, the CLI and run metadata read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from compass.interface import CONTROL_HZ, ROUTE_SEGMENTS, SEGMENT_LENGTH_M
from compass.sim.mapping import check_mismatch
from compass.sim.rewards import REWARD_TERMS

DEFAULT_RESOLUTION = 0.05
"""Occupancy-grid cell size, metres (``SimCfg.occupancy_resolution``)."""

NEAR, FAR = 0.1, 20.0
"""Depth clipping range, metres."""


SHARED_EMBODIMENT = "shared"
"""The ``embodiment`` of a run whose one policy is shared by several bodies (``compass.sim.mix``)."""


def body_split_error(num_envs: int, pool_size: int, bodies: int) -> str | None:
    """Why ``num_envs`` envs and ``pool_size`` scenes cannot be split among ``bodies``; None if they can.

    Each body gets its own share of both (``compass.sim.mix.BodyMix``).
    """
    if bodies < 1:
        return "need at least one body"
    if num_envs % bodies or pool_size < bodies:
        return (
            f"num_envs ({num_envs}) must be a multiple of the {bodies} bodies and pool_size "
            f"({pool_size}) at least {bodies} (each body gets its own envs and scenes)"
        )
    return None


@dataclass(frozen=True)
class CameraCfg:
    """Image size and field of view (the paper's camera: 92.7 deg horizontal FOV)."""

    height: int = 64
    width: int = 96
    hfov_deg: float = 92.7

    def __post_init__(self) -> None:
        if self.height < 4 or self.width < 4 or not 10 <= self.hfov_deg <= 170:
            raise ValueError("camera: need height, width >= 4 and hfov_deg in [10, 170]")

    @property
    def focal(self) -> float:
        """Focal length in pixels."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2)

    def intrinsics(self) -> np.ndarray:
        """3x3 pinhole matrix K (OpenCV convention)."""
        f = self.focal
        return np.array([[f, 0, self.width / 2], [0, f, self.height / 2], [0, 0, 1]], np.float32)

    def camera_rays(self) -> np.ndarray:
        """(H*W, 3) ray directions in the camera frame with unit forward (x) component."""
        j, i = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        y = -(j - self.width / 2) / self.focal
        z = -(i - self.height / 2) / self.focal
        return np.stack([np.ones_like(y), y, z], axis=-1).reshape(-1, 3).astype(np.float32)


ROUTE_KINDS = ("replanned", "planned", "oracle", "straight")
"""``SimCfg.route`` values: A* replanned on the building's map plus what the robot has sensed
(the default, Nav2's), A* once on the building's map (the fixed map route), on the true map,
the straight line (the paper's)."""

RouteKind = Literal["replanned", "planned", "oracle", "straight"]


def route_error(kind: object, field: str = "route") -> str | None:
    """Why ``kind`` is not a route kind (a one-line message naming ``field``); None if it is one."""
    if kind in ROUTE_KINDS:
        return None
    return f"{field} must be one of {', '.join(ROUTE_KINDS)}, got '{kind}'"


SCAN_BEAMS, SCAN_RANGE, SCAN_STEP = 16, 1.5, 0.05
"""The ``scan`` observation (``NavVecEnv.costmap_scan``): beams round the robot, their range and
the sample spacing along a beam, metres."""

MAP_ROUTES = ("replanned", "planned")
"""Route kinds whose first route is planned on the building's (stale) map: their tasks are
split into map-clear and map-blocked ones."""


def _default_rewards() -> dict[str, float]:
    return {"progress": 10.0, "goal_reached": 200.0, "collision": -100.0, "fall": -100.0}


@dataclass(frozen=True)
class SimCfg:
    """Configuration of ``NavVecEnv``."""

    num_envs: int = 16
    embodiment: str = "carter"
    """Built-in embodiment name or path to a robot YAML."""
    scene: str = "training_mix"
    """Scene family name, or a path to a scene YAML/JSON or ROS ``map.yaml``."""
    pool_size: int = 8
    """Scene instances in the world; each episode draws one."""
    camera: CameraCfg = field(default_factory=CameraCfg)
    dt: float = 1.0 / CONTROL_HZ
    episode_length: int = 256
    substeps: int = 2
    """Collision checks per control step (avoids tunnelling through thin posts)."""
    goal_min_distance: float = 2.0
    goal_max_distance: float = 5.0
    clearance: float = 0.5
    """Minimum distance from start and goal to any obstacle, metres."""
    start_heading_spread: float | None = None
    """If set, the start yaw is the bearing to the goal +- this (radians), not uniform: an easy
    start (e.g. the trivial scene of the PPO test)."""
    success_radius: float = 0.5
    success_speed: float = 0.1
    success_yaw_rate: float = 0.1
    heading_tolerance: float | None = None
    """If set, success also needs |goal yaw - yaw| below this (radians)."""
    reward_weights: dict[str, float] = field(default_factory=_default_rewards)
    route_segments: int = ROUTE_SEGMENTS
    """Route segments the policy sees (``compass.interface``: exported models and ``Navigator`` use the same)."""
    segment_length: float = SEGMENT_LENGTH_M
    route: RouteKind = "replanned"
    """``replanned`` (default): the rest of an A* path on the building's map (which misses or
    misplaces some movable objects, ``map_mismatch``) plus what the robot has sensed (its depth
    camera within ``sense_range``, its proximity ring), replanned at ``replan_hz`` and when
    something sensed blocks it, as Nav2 does (``compass.sim.replanner``). ``planned``: the
    fixed map route, planned once on the building's map (replanned on that map only when the
    robot strays; ``compass.sim.planner``). ``oracle``: that on the true map. ``straight``: the
    line robot->goal (the paper's simplified route). Paths keep the embodiment's inflated
    clearance."""
    replan_hz: float = 1.0
    """With ``route="replanned"``: periodic replanning rate, Hz (Nav2's default 1 Hz)."""
    sense_range: float = 3.0
    """With ``route="replanned"``: how far the depth camera marks and clears the costmap, m."""
    scan: bool = False
    """With ``route="replanned"``: also observe ``scan``, the costmap ray-cast round the robot
    (``NavVecEnv.costmap_scan``; about 1 % of a 64-env step, 8 % of a one-env step)."""
    collision_check: bool = False
    """Check each command before the robot gets it, and replace one whose rollout collides or
    falls (``compass.sim.safety``: Nav2's collision detection). It checks on what the route
    is planned on: the ``replanned`` route's costmap, the true map for ``oracle``, the
    building's map for ``planned`` and ``straight``."""
    check_horizon: int = 10
    """With ``collision_check``: control steps the check rolls a command ahead (10: 1 s)."""
    recovery: bool = False
    """With ``collision_check``: Nav2's progress checker and BackUp recovery
    (``compass.sim.safety.Recovery``): a robot that has not moved 0.5 m in 5 s backs up for
    1 s, behind the check, then the policy drives again. Off by default (not the benchmark's task)."""
    map_mismatch: float | None = None
    """Share of movable objects the building's map misses or misplaces, in [0, 1]; 0 = the
    true map, None = the family's default (``compass.sim.mapping.MAP_MISMATCH``)."""
    blocked_share: float | None = None
    """Training only, with a map route (``replanned`` or ``planned``): the share of episodes whose first route runs
    into something the map misses (each episode's task is redrawn in its scene instance, up
    to ``blocked_tries`` times, until its route is blocked or clear as drawn; the family mix
    stays). None: tasks as they come (evaluation)."""
    blocked_tries: int = 16
    occupancy_resolution: float = DEFAULT_RESOLUTION
    ray_backend: str = "embree"
    ray_threads: int | None = None
    falls: bool = True
    """False: no robot falls, whatever its gait's limits (a curriculum aid: under a fresh
    policy's random commands, e.g. Stable-Baselines3's initial N(0, 1) actions, a legged robot
    otherwise falls within a few steps and every episode is a fall)."""
    render: bool = True
    """Set False to skip the camera (e.g. a teacher that needs no images)."""
    final_observation: bool = True
    """Put the last observation of each finished episode in ``infos["final_obs"]``."""
    seed: int = 0

    def __post_init__(self) -> None:
        if (why := route_error(self.route)) is not None:
            raise ValueError(why)
        if self.scan and self.route != "replanned":
            raise ValueError(f"scan needs route 'replanned' (its costmap), got route '{self.route}'")
        if not (isinstance(self.check_horizon, int) and self.check_horizon >= 1):
            raise ValueError(
                f"check_horizon must be an integer >= 1 (control steps), got {self.check_horizon}"
            )
        if not (
            isinstance(self.replan_hz, int | float) and math.isfinite(self.replan_hz) and self.replan_hz > 0
        ):
            raise ValueError(f"replan_hz must be a finite number > 0 (Hz), got {self.replan_hz}")
        if not (
            isinstance(self.sense_range, int | float)
            and math.isfinite(self.sense_range)
            and self.sense_range > 0
        ):
            raise ValueError(f"sense_range must be a finite number > 0 (m), got {self.sense_range}")
        if self.num_envs < 1 or self.pool_size < 1 or self.episode_length < 1:
            raise ValueError("num_envs, pool_size and episode_length must be >= 1")
        if not 0 < self.goal_min_distance <= self.goal_max_distance:
            raise ValueError("need 0 < goal_min_distance <= goal_max_distance")
        if self.map_mismatch is not None:
            check_mismatch(self.map_mismatch)
        if self.blocked_share is not None:
            if not 0.0 <= self.blocked_share <= 1.0:
                raise ValueError(f"blocked_share must be in [0, 1], got {self.blocked_share}")
            if self.route not in MAP_ROUTES:
                raise ValueError(
                    "blocked_share needs route 'replanned' or 'planned' (only a map route can be blocked)"
                )
        if self.blocked_tries < 1:
            raise ValueError("blocked_tries must be >= 1")
        if self.start_heading_spread is not None and not 0 <= self.start_heading_spread <= np.pi:
            raise ValueError("start_heading_spread must be in [0, pi] radians")
        unknown = sorted(set(self.reward_weights) - set(REWARD_TERMS))
        if unknown:
            raise ValueError(f"unknown reward term '{unknown[0]}' (known: {', '.join(REWARD_TERMS)})")
        if self.recovery and not self.collision_check:
            raise ValueError("recovery needs collision_check=true (its backing up is checked)")
        if "check_replaced" in self.reward_weights and not self.collision_check:
            raise ValueError("reward term 'check_replaced' needs collision_check=true")
