"""NavVecEnv: N point-to-point navigation envs stepped together at 10 Hz.

Every env runs one embodiment in one of a pool of scene instances that share one ray-cast
world (``compass.sim.instances``). ``step`` takes (N, 3) commands (vx m/s, vy m/s, wz rad/s),
applies them through the embodiment's locomotion model, checks collision and falls, computes
rewards, resets finished envs automatically with a new task each (``compass.sim.tasks``) and
renders every camera in one ray-engine call. ``compass.sim.simcfg.SimCfg`` configures it.
(A little over 400 lines: the step loop of reset, step, observe and render stays in one class.)

Observations (a dict of torch tensors, N first):

=================  ==================  =====================================================
key                shape / dtype       meaning
=================  ==================  =====================================================
``rgb``            (N, H, W, 3) uint8  camera image
``speed``          (N, 3) float32      measured body velocity (vx, vy, wz)
``route``          (N, 10, 4) float32  route to the goal in 1 m segments, robot frame,
                                       (start xy, end xy), zero-padded: an A* path
                                       replanned on the building's map plus what the
                                       robot has sensed (default), planned once on that
                                       map, on the true map, or the straight line
                                       (``SimCfg.route``)
``route_mask``     (N, 10) bool        which route segments are real
``goal_heading``   (N, 2) float32      (cos, sin) of goal yaw minus robot yaw
``prev_action``    (N, 3) float32      last (clipped) command
``depth``          (N, H, W) float32   sensor: z-depth in metres, 0.1-20 (an RGB-D camera's;
                                       only policies that declare it may read it)
``scan``           (N, 16) float32     sensor, with ``SimCfg.scan`` only: metres from the
                                       centre to the first cell the robot's costmap holds
                                       occupied along 16 beams round it (beam 0 ahead,
                                       counter-clockwise), up to 1.5 m (``costmap_scan``;
                                       only policies that declare it may read it)
``semantics``      (N, H, W) uint8     privileged: ``SemanticClass`` labels
``pose``           (N, 3) float32      privileged: (x, y, yaw) in the scene frame
``goal``           (N, 3) float32      privileged: goal (x, y, yaw) in the scene frame
=================  ==================  =====================================================
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch

from compass.config import ConfigError
from compass.sim.camera import Appearance, Shader, world_rays
from compass.sim.embodiments import Embodiment, get_embodiment
from compass.sim.instances import SceneInstance, make_pool
from compass.sim.locomotion import LocomotionModel, integrate_pose
from compass.sim.occupancy import traversal_radius
from compass.sim.planner import RoutePlanner
from compass.sim.raycast import RayEngine, World, make_ray_engine
from compass.sim.replanner import ReplanCfg, ReplanningPlanner, Sensing
from compass.sim.rewards import REWARD_TERMS, StepState
from compass.sim.route import passed_end, straight_route
from compass.sim.safety import Recovery, check_commands
from compass.sim.simcfg import MAP_ROUTES, SimCfg
from compass.sim.tasks import draw_task

POLICY_KEYS = ("rgb", "speed", "route", "route_mask", "goal_heading", "prev_action")
"""Observations a real robot has; policies may read only these."""
PRIVILEGED_KEYS = ("depth", "semantics", "pose", "goal")
"""Observations a policy may not read unless declared (critics, teachers, tests read them)."""
SENSOR_KEYS = ("depth", "scan")
"""Keys a robot does have with the right sensor or stack (an RGB-D camera; the costmap Nav2
plans the route on): a policy that lists one in its ``sensors`` (e.g. a specialist whose
actor sees depth) may read it."""


def task_streams(seed: int, num_envs: int) -> list[np.random.Generator]:
    """Each env's generator of episode tasks and looks, from the env's seed and its index."""
    return [np.random.default_rng([seed, i]) for i in range(num_envs)]


class NavVecEnv:
    """Batched point-to-point navigation (see the module docstring for observations)."""

    def __init__(self, cfg: SimCfg, embodiment: Embodiment | None = None):
        self.cfg = cfg
        self.embodiment = embodiment or get_embodiment(cfg.embodiment)
        self.num_envs = cfg.num_envs
        self.goal_distance_range = (cfg.goal_min_distance, cfg.goal_max_distance)
        """Range of start-goal distances; a curriculum may change it between episodes."""
        self.rng = np.random.default_rng(cfg.seed)
        self.task_rngs = task_streams(cfg.seed, cfg.num_envs)
        """One generator per env for its episodes' tasks and looks: env i's k-th episode is the
        same whatever the others do (evaluations pair trials across policies on it)."""
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.loco = LocomotionModel(self.embodiment, self.num_envs, cfg.dt, self.generator)
        n = self.num_envs
        self.pose = torch.zeros(n, 3)
        self.goal = torch.zeros(n, 3)
        self.instance = torch.zeros(n, dtype=torch.long)
        self.prev_action = torch.zeros(n, 3)
        self.step_count = torch.zeros(n, dtype=torch.long)
        self.distance = torch.zeros(n)
        self.episode_return = torch.zeros(n)
        self.checks_replaced = torch.zeros(n, dtype=torch.long)
        """With ``SimCfg.collision_check``: steps of each episode whose command the check replaced."""
        self.recovery = Recovery(n, cfg.dt) if cfg.recovery else None
        """With ``SimCfg.recovery``: the progress checker and its backing up."""
        self.term_sums = {k: torch.zeros(n) for k in cfg.reward_weights}
        self.parked = torch.zeros(n, dtype=torch.bool)
        """Frozen envs (see ``park``); ``reset`` releases them."""
        self.route_blocked = torch.zeros(n, dtype=torch.bool)
        """Whether each episode's straight start->goal line is blocked (the goal needs a detour)."""
        self.map_blocked = torch.zeros(n, dtype=torch.bool)
        """With a map route (``replanned``, ``planned``): whether the episode's first route,
        planned on the building's map, runs into something the map misses (the camera must
        find the way round)."""
        self.line_start = torch.zeros(n, 2)
        """With the straight route: where each env's line to its goal started (its pose when the goal came)."""
        self.line_goal = torch.full((n, 2), math.nan)
        """The goal each ``line_start`` belongs to (NaN: not yet observed)."""
        self.line_ended = torch.zeros(n, dtype=torch.bool)
        """Whether each env's straight route has ended (``passed_end``, latched until the goal changes)."""
        self.planner: RoutePlanner | None = None
        """The A* route planner unless ``cfg.route`` is ``straight`` (a ``ReplanningPlanner`` for
        ``replanned``)."""
        self._preplanned = torch.zeros(n, dtype=torch.bool)
        """Fresh episodes whose first route is planned (when the task was drawn or first observed)."""
        if cfg.route in ("planned", "oracle"):
            self.planner = RoutePlanner(n, traversal_radius(self.embodiment))
        self.timing = {
            "ray_s": 0.0,
            "step_s": 0.0,
            "render_s": 0.0,
            "plan_s": 0.0,
            "scan_s": 0.0,
            "check_s": 0.0,
        }
        self._cam_rays = cfg.camera.camera_rays()
        self.engine: RayEngine | None = None
        self._last_depth: torch.Tensor | None = None
        self.observe_scan = cfg.scan
        """Whether observations hold ``scan`` (``SimCfg.scan``; an evaluation turns it on for a
        policy that declares the sensor)."""
        self.build_pool(cfg.seed)

    # ------------------------------------------------------------------ scene pool
    def build_pool(self, seed: int) -> None:
        """(Re)generate the scene instances and the ray-cast world (the expensive part)."""
        self.pool = make_pool(self.cfg, self.embodiment, seed)
        if self.engine is not None:
            self.engine.close()
        self.engine = (
            make_ray_engine(self.world, self.cfg.ray_backend, self.cfg.ray_threads)
            if self.cfg.render
            else None
        )
        self.shader = Shader(self.world, self.cfg.camera)
        self.appearance = Appearance.sample(self.rng, self.num_envs)
        if self.cfg.route not in MAP_ROUTES:  # the stale-map route, only to flag map-blocked tasks
            self._map_probe = RoutePlanner(self.num_envs, traversal_radius(self.embodiment))
            self._map_probe.set_maps([inst.map for inst in self.instances])
        self._map_grids: torch.Tensor | None = None
        if self.cfg.collision_check and self.cfg.route in ("planned", "straight"):
            self._map_grids = torch.ones_like(self.pool.occupied)
            for k, inst in enumerate(self.instances):
                h, w = inst.map.shape
                self._map_grids[k, :h, :w] = torch.from_numpy(inst.map.occupied)
        if self.cfg.route == "replanned":
            self.planner = self.make_replanner()
            self.planner.set_maps(
                [inst.map for inst in self.instances], [inst.omap for inst in self.instances]
            )
        elif self.planner is not None:
            oracle = self.cfg.route == "oracle"
            self.planner.set_maps([inst.omap if oracle else inst.map for inst in self.instances])

    def make_replanner(self, inflation: float | None = None) -> ReplanningPlanner:
        """A replanning route planner for this pool (``SimCfg.route = "replanned"``).

        The teacher builds its own with it on the other route kinds; ``inflation`` defaults to the env's.
        """
        emb = self.embodiment
        return ReplanningPlanner(
            self.num_envs,
            traversal_radius(emb) if inflation is None else inflation,
            self.grid_shape,
            self._cam_rays,
            self.cfg.camera.width,
            self.cfg.camera.hfov_deg,
            (max(emb.ground_clearance, 0.03), emb.height),
            emb.footprint.circumscribed_radius,
            ReplanCfg(replan_hz=self.cfg.replan_hz, sense_range=self.cfg.sense_range),
        )

    @property
    def instances(self) -> list[SceneInstance]:
        """The pool's scene instances (``self.instance`` indexes them)."""
        return self.pool.instances

    @property
    def world(self) -> World:
        """The ray-cast world holding every instance of the pool."""
        return self.pool.world

    # ------------------------------------------------------------------ episodes
    def _reset_envs(self, env_ids: torch.Tensor) -> None:
        if env_ids.numel() == 0:
            return
        ids = env_ids.tolist()
        self.map_blocked[env_ids] = False
        self._preplanned[env_ids] = False
        self.line_goal[env_ids] = math.nan
        looks = []
        for i in ids:
            rng = self.task_rngs[i]
            task = draw_task(
                rng,
                self.instances,
                self.cfg,
                self.goal_distance_range,
                planner=self.planner,
                env_id=i,
                robot=self.embodiment.name,
            )
            if task.map_blocked is not None:  # planned when drawn
                self.map_blocked[i] = task.map_blocked
                self._preplanned[i] = True
            self.instance[i] = task.instance
            self.pose[i] = torch.from_numpy(task.start).float()
            self.goal[i] = torch.from_numpy(task.goal).float()
            self.route_blocked[i] = self.instances[task.instance].line_blocked(task.start, task.goal)
            looks.append(Appearance.sample(rng, 1))
        self.loco.reset(env_ids)
        self.prev_action[env_ids] = 0.0
        self.step_count[env_ids] = 0
        self.checks_replaced[env_ids] = 0
        self.episode_return[env_ids] = 0.0
        for v in self.term_sums.values():
            v[env_ids] = 0.0
        self.distance[env_ids] = torch.linalg.norm(self.goal[env_ids, :2] - self.pose[env_ids, :2], dim=1)
        for i, look in zip(ids, looks, strict=True):
            self.appearance.assign(np.asarray([i]), look)

    def reset(self, seed: int | None = None) -> tuple[dict[str, torch.Tensor], dict]:
        """Reset every env; with a seed, the whole env (scenes included) is reseeded."""
        if seed is not None:
            self.task_rngs = task_streams(seed, self.num_envs)
        if seed is not None and seed != self.pool.seed:
            self.rng = np.random.default_rng(seed)
            self.generator.manual_seed(seed)
            self.build_pool(seed)
        elif seed is not None:
            self.rng = np.random.default_rng(seed)
            self.generator.manual_seed(seed)
            self.appearance = Appearance.sample(self.rng, self.num_envs)
        self.parked[:] = False
        self._reset_envs(torch.arange(self.num_envs))
        obs = self.observe()
        return obs, {}

    def park(self, mask: torch.Tensor) -> None:
        """Freeze the envs where ``mask`` (N,) is True until the next ``reset``.

        A parked env holds its pose, never ends an episode (so it draws no new tasks and
        the others' task sequence does not depend on it) and is not rendered (its images
        are zeros). Evaluation parks envs that have run their last counted trial, so the
        end of a batch costs only the envs still running.
        """
        self.parked |= mask.to(torch.bool)

    def place(
        self,
        env_ids: torch.Tensor | list[int],
        pose: torch.Tensor,
        goal: torch.Tensor,
        instance: int | None = None,
    ) -> dict[str, torch.Tensor]:
        """Start new episodes at given poses (K, 3) and goals (K, 3); returns fresh observations.

        For tests, teachers and scripted evaluations that need a known start and goal.
        """
        ids = torch.as_tensor(env_ids, dtype=torch.long)
        self._reset_envs(ids)
        self._preplanned[ids] = False  # the placed task is planned when observed
        self.map_blocked[ids] = False
        if instance is not None:
            self.instance[ids] = instance
        self.pose[ids] = torch.as_tensor(pose, dtype=torch.float32).reshape(-1, 3)
        self.goal[ids] = torch.as_tensor(goal, dtype=torch.float32).reshape(-1, 3)
        self.distance[ids] = torch.linalg.norm(self.goal[ids, :2] - self.pose[ids, :2], dim=1)
        for i in ids.tolist():
            inst = self.instances[int(self.instance[i])]
            self.route_blocked[i] = inst.line_blocked(self.pose[i].numpy(), self.goal[i].numpy())
        return self.observe()

    # ------------------------------------------------------------------ physics
    @property
    def grid_shape(self) -> tuple[int, int]:
        """(H, W) of the stacked occupancy grids (the largest instance's grid)."""
        h, w = self.pool.occupied.shape[1:]
        return int(h), int(w)

    def collides(
        self,
        pose: torch.Tensor,
        instance: torch.Tensor,
        grids: torch.Tensor | None = None,
        grid_rows: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(N,) whether footprints at ``pose`` (N, 3) overlap obstacles of their instance.

        ``grids`` (N, H, W) checks against one occupancy grid per row instead of the true
        world (e.g. a teacher's believed map), in the frame of each row's instance; with
        ``grid_rows`` (N,), row i checks against ``grids[grid_rows[i]]``.
        """
        return self.pool.collides(pose, instance, grids, grid_rows)

    def check_commands(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``SimCfg.collision_check``: (commands, replaced) after the check.

        It checks on what the route is planned on: the replanning route's costmap, the true
        map for ``oracle``, and the building's map for the routes that sense nothing. A
        rollout collides where its footprint covers more occupied cells than it does now, so
        a robot whose footprint already touches a marked cell (a depth hit rounded to the
        grid) may still move off it.
        """
        instance = self.instance
        grids: torch.Tensor | None = None
        by_row = True
        if isinstance(self.planner, ReplanningPlanner):
            grids = self.planner.costmap.grids
        elif self._map_grids is not None:
            grids, by_row = self._map_grids, False  # one building map per instance

        def overlap(pose: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
            grid_rows = None if grids is None else (rows if by_row else instance[rows])
            return self.pool.blocked_points(pose, instance[rows], grids, grid_rows).sum(dim=1)

        active = torch.nonzero(~self.parked).flatten()  # a parked env's command moves nothing
        chosen, replaced = actions.clone(), torch.zeros(self.num_envs, dtype=torch.bool)
        if active.numel() == 0:
            return chosen, replaced
        now = torch.zeros(self.num_envs, dtype=torch.long)
        now[active] = overlap(self.pose[active], active)

        def collides(pose: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
            return overlap(pose, rows) > now[rows]

        cfg = self.cfg
        chosen[active], replaced[active] = check_commands(
            self.loco, self.pose, actions, collides, cfg.check_horizon, cfg.substeps, active
        )
        return chosen, replaced

    def clearance(self, pose: torch.Tensor, instance: torch.Tensor) -> torch.Tensor:
        """(N,) distance (m) from the footprint at ``pose`` to the nearest obstacle (0 outside the map).

        Needs the SDF grids, which are kept only when the ``proximity`` reward term is on.
        """
        return self.pool.clearance(pose, instance)

    def _validate_actions(self, actions: torch.Tensor | np.ndarray) -> torch.Tensor:
        a = torch.as_tensor(actions, dtype=torch.float32)
        if a.shape != (self.num_envs, 3):
            raise ValueError(
                f"actions: expected shape ({self.num_envs}, 3) for (vx, vy, wz), got {tuple(a.shape)}"
            )
        if not torch.isfinite(a).all():
            bad = torch.nonzero(~torch.isfinite(a))[0].tolist()
            raise ValueError(
                f"actions: non-finite value at env {bad[0]}, component {'vx vy wz'.split()[bad[1]]}"
            )
        return a

    def step(
        self, actions: torch.Tensor | np.ndarray
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Apply commands (N, 3); returns obs, rewards, terminated, truncated, infos."""
        t0 = time.perf_counter()
        actions = self._validate_actions(actions)
        cfg = self.cfg
        replaced = None
        if self.recovery is not None:
            actions = self.recovery.commands(actions, self.pose, self.step_count, ~self.parked)
        if cfg.collision_check:
            t_check = time.perf_counter()
            actions, replaced = self.check_commands(actions)
            self.checks_replaced += replaced.long()
            self.timing["check_s"] += time.perf_counter() - t_check
        velocity, fell = self.loco.step(actions)
        if not self.cfg.falls:
            fell = torch.zeros_like(fell)
        collided = torch.zeros(self.num_envs, dtype=torch.bool)
        pose = self.pose
        sub_dt = cfg.dt / cfg.substeps
        for _ in range(cfg.substeps):
            new_pose = integrate_pose(pose, velocity, sub_dt)
            hit = self.collides(new_pose, self.instance)
            pose = torch.where((collided | hit)[:, None], pose, new_pose)
            collided |= hit
        parked = self.parked
        if parked.any():
            pose = torch.where(parked[:, None], self.pose, pose)
            collided &= ~parked
            fell = fell & ~parked
        self.pose = pose
        self.prev_action = self.loco.clip(actions)
        self.step_count += 1
        prev_distance = self.distance
        self.distance = torch.linalg.norm(self.goal[:, :2] - self.pose[:, :2], dim=1)
        reached = (
            (self.distance < cfg.success_radius)
            & (torch.linalg.norm(velocity[:, :2], dim=1) < cfg.success_speed)
            & (velocity[:, 2].abs() < cfg.success_yaw_rate)
            & ~collided
            & ~fell
            & ~parked
        )
        if cfg.heading_tolerance is not None:
            err = torch.atan2(
                torch.sin(self.goal[:, 2] - self.pose[:, 2]),
                torch.cos(self.goal[:, 2] - self.pose[:, 2]),
            )
            reached &= err.abs() < cfg.heading_tolerance
        clearance = self.clearance(self.pose, self.instance) if self.pool.sdf is not None else None
        state = StepState(
            prev_distance, self.distance, reached, collided, fell & ~collided, clearance, replaced
        )
        rewards = torch.zeros(self.num_envs)
        terms = {}
        for name, weight in cfg.reward_weights.items():
            value = weight * REWARD_TERMS[name](state)
            terms[name] = value
            self.term_sums[name] += value
            rewards += value
        self.episode_return += rewards
        terminated = reached | collided | fell
        truncated = (self.step_count >= cfg.episode_length) & ~terminated & ~parked
        done = terminated | truncated
        infos: dict = {
            "reward_terms": terms,
            "success": reached,
            "collision": collided,
            "fall": fell & ~collided,
            "time_outs": truncated,
        }
        done_ids = torch.nonzero(done).flatten()
        if done_ids.numel():
            infos["episode"] = {
                "env_ids": done_ids,
                "return": self.episode_return[done_ids].clone(),
                "length": self.step_count[done_ids].clone(),
                "travel_time": self.step_count[done_ids].float() * cfg.dt,
                "route_blocked": self.route_blocked[done_ids].clone(),
                "map_blocked": self.map_blocked[done_ids].clone(),
                **{f"reward/{k}": v[done_ids].clone() for k, v in self.term_sums.items()},
            }
            if cfg.collision_check:
                infos["episode"]["checks_replaced"] = self.checks_replaced[done_ids].clone()
            if self.recovery is not None:
                infos["episode"]["recoveries"] = self.recovery.count[done_ids].clone()
            if isinstance(self.planner, ReplanningPlanner):
                ids_np = done_ids.numpy()
                infos["episode"]["replans"] = torch.from_numpy(self.planner.replans[ids_np].copy())
                infos["episode"]["route_flips"] = torch.from_numpy(self.planner.flips[ids_np].copy())
            infos["final_pose"] = self.pose[done_ids].clone()
            infos["final_velocity"] = self.loco.velocity[done_ids].clone()
            infos["final_distance"] = self.distance[done_ids].clone()
            if self.cfg.final_observation:
                infos["final_obs"] = self.observe(done_ids)
        self._reset_envs(done_ids)
        self.timing["step_s"] += time.perf_counter() - t0
        obs = self.observe()
        return obs, rewards, terminated, truncated, infos

    # ------------------------------------------------------------------ observations
    def straight_route(self, pose: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Straight-line route in the robot frame: (K, S, 4) segments and (K, S) mask.

        ``compass.sim.route.straight_route`` on the batch, without its end (``line_route``
        adds the end: what observations and the runtime's fallback use).
        """
        return straight_route(pose, goal, self.cfg.route_segments, self.cfg.segment_length)

    def line_route(self, env_ids: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """The straight route of all envs (or ``env_ids``), with its end.

        Empty once the robot has passed the goal (``compass.sim.route.passed_end``, latched until
        the goal changes), as a map route empties at its path's end. The runtime's straight-line
        fallback keeps the same latch.
        """
        ids = slice(None) if env_ids is None else env_ids
        pose, goal = self.pose[ids], self.goal[ids]
        new = ~(goal[:, :2] == self.line_goal[ids]).all(1)  # a new goal: its line starts here
        start = torch.where(new[:, None], pose[:, :2], self.line_start[ids])
        ended = (self.line_ended[ids] & ~new) | passed_end(pose, start, goal)
        self.line_start[ids], self.line_goal[ids], self.line_ended[ids] = start, goal[:, :2], ended
        return straight_route(pose, goal, self.cfg.route_segments, self.cfg.segment_length, ended)

    def camera_poses(self, env_ids: torch.Tensor | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World camera positions (K, 3), yaws (K,) and pitches (K,) including gait motion."""
        ids = slice(None) if env_ids is None else env_ids
        mount = self.embodiment.camera
        off = self.loco.camera_offset()[ids]
        pose = self.pose[ids]
        yaw = pose[:, 2]
        c, s = torch.cos(yaw), torch.sin(yaw)
        x = pose[:, 0] + c * mount.forward - s * off[:, 1]
        y = pose[:, 1] + s * mount.forward + c * off[:, 1]
        offsets = torch.from_numpy(self.world.offsets)[self.instance[ids]]
        pos = torch.cat([torch.stack([x, y], 1) + offsets, (mount.height + off[:, 0])[:, None]], 1)
        pitch = np.full(pose.shape[0], math.radians(mount.pitch_deg), dtype=np.float32)
        return pos.numpy(), (yaw + off[:, 2]).numpy(), pitch

    def _render(self, env_ids: torch.Tensor | None) -> dict[str, torch.Tensor]:
        if self.engine is None:
            return {}
        cam = self.cfg.camera
        hh, ww = cam.height, cam.width
        t0 = time.perf_counter()
        pos, yaw, pitch = self.camera_poses(env_ids)
        origins, dirs = world_rays(self._cam_rays, pos, yaw, pitch)
        t1 = time.perf_counter()
        hits = self.engine.cast(origins, dirs, 20.0)
        t2 = time.perf_counter()
        appearance = self.appearance if env_ids is None else self.appearance.subset(env_ids.numpy())
        rgb, depth, label = self.shader.shade(hits, origins, dirs, appearance, hh * ww)
        self.timing["ray_s"] += t2 - t1
        self.timing["render_s"] += time.perf_counter() - t0
        k = pos.shape[0]
        return {
            "rgb": torch.from_numpy(rgb.reshape(k, hh, ww, 3)),
            "depth": torch.from_numpy(depth.reshape(k, hh, ww)),
            "semantics": torch.from_numpy(label.reshape(k, hh, ww)),
        }

    def observe(self, env_ids: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Observations of all envs, or of ``env_ids`` only (see the module docstring)."""
        ids = slice(None) if env_ids is None else env_ids
        pose, goal = self.pose[ids], self.goal[ids]
        if env_ids is None and self.parked.any():
            images = self._render_unparked()
        else:
            images = self._render(env_ids)
        if env_ids is None:
            self._last_depth = images.get("depth")
            self._update_plans()
        if self.planner is not None:
            ids_np = None if env_ids is None else env_ids.numpy()
            r, m = self.planner.route(
                self.pose.numpy().astype(np.float64), self.cfg.route_segments, self.cfg.segment_length, ids_np
            )
            route, mask = torch.from_numpy(r), torch.from_numpy(m)
        else:
            route, mask = self.line_route(env_ids)
        rel = goal[:, 2] - pose[:, 2]
        t0 = time.perf_counter()
        scan = {"scan": self.costmap_scan(env_ids)} if self.observe_scan else {}  # the rows of ``pose``
        self.timing["scan_s"] += time.perf_counter() - t0
        return {
            **scan,
            "speed": self.loco.velocity[ids].clone(),
            "route": route,
            "route_mask": mask,
            "goal_heading": torch.stack([torch.cos(rel), torch.sin(rel)], 1),
            "prev_action": self.prev_action[ids].clone(),
            "pose": pose.clone(),
            "goal": goal.clone(),
            **images,
        }

    def costmap_scan(self, env_ids: torch.Tensor | None = None) -> torch.Tensor:
        """(N, ``simcfg.SCAN_BEAMS``) metres to the first cell each robot's costmap holds occupied, per beam.

        The costmap is the replanning route's (the building's map plus what the robot sensed,
        ``compass.sim.costmap.Costmap.scan``): what Nav2 plans on, ray-cast as a laser scan would be.
        """
        assert isinstance(self.planner, ReplanningPlanner), "the scan reads the replanning route's costmap"
        ids = torch.arange(self.num_envs) if env_ids is None else env_ids
        return self.planner.costmap.scan(self.pose[ids], ids)

    def enable_scan(self) -> None:
        """Observe ``scan`` from now on (an evaluation of a policy that declares the sensor)."""
        if not isinstance(self.planner, ReplanningPlanner):
            raise ConfigError(
                f"this policy reads the costmap scan, which only the replanned route has, not '{self.cfg.route}'"
            )
        self.observe_scan = True

    def _update_plans(self) -> None:
        """Plan fresh episodes on the map, then replan where needed; flag blocked map routes.

        A fresh episode's first route is planned on its map (the building's, or the true one
        for ``oracle``), and ``map_blocked`` says whether the building's map route runs into
        something that map misses (for every route kind: the benchmark splits by it). With
        ``replanned`` the planner then senses (the last depth images, the proximity ring) and
        replans on what it believes.
        """
        t0 = time.perf_counter()
        pose = self.pose.numpy().astype(np.float64)
        goal = self.goal.numpy().astype(np.float64)
        instance = self.instance.numpy()
        start = self.step_count == 0
        fresh = (start & ~self._preplanned).numpy()
        self._preplanned = start.clone()  # observing again before a step plans nothing more
        for i in np.nonzero(fresh)[0]:
            k = int(instance[i])
            path = None if self.planner is None else self.planner.plan(int(i), pose[i], goal[i], k)
            if self.cfg.route not in MAP_ROUTES:
                path = self._map_probe.plan(int(i), pose[i], goal[i], k)
            assert path is not None
            self.map_blocked[i] = self.instances[k].path_blocked(path)
        none = np.zeros(self.num_envs, dtype=bool)
        if isinstance(self.planner, ReplanningPlanner):
            active = (~self.parked).numpy()
            self.planner.update(pose, goal, instance, none, self.step_count.numpy(), active, self.sensing)
        elif self.planner is not None:
            self.planner.update(pose, goal, instance, none)
        self.timing["plan_s"] += time.perf_counter() - t0

    @property
    def sensing(self) -> Sensing | None:
        """The last observation's depth images, cameras in each env's instance frame.

        What a replanning planner senses; None when the env does not render.
        """
        depth = self._last_depth
        if depth is None:
            return None
        pos, yaw, pitch = self.camera_poses()
        offsets = self.world.offsets[self.instance.numpy()]
        xyz = pos.astype(np.float64).copy()
        xyz[:, :2] -= offsets
        return Sensing(depth.numpy().reshape(self.num_envs, -1), xyz, yaw, pitch)

    def _render_unparked(self) -> dict[str, torch.Tensor]:
        """Images of every env, rendering only the unparked ones (parked ones are zeros)."""
        active = torch.nonzero(~self.parked).flatten()
        out = {}
        for key, value in self._render(active).items():  # an empty ``active`` renders nothing
            full = torch.zeros((self.num_envs, *value.shape[1:]), dtype=value.dtype)
            full[active] = value
            out[key] = full
        return out

    def close(self) -> None:
        """Release the ray engine's threads."""
        if self.engine is not None:
            self.engine.close()
