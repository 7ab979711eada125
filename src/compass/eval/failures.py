"""Why a trial failed: every failed episode of an evaluation gets a cause.

``FailureProbe`` watches an evaluation batch (each env's recent poses) and, when an episode
fails, names its cause:

- a collision, by what was hit: ``collision_mapped`` (a structure or an object where the
  building's map has it), ``collision_unmapped`` (a movable object the map misses) or
  ``collision_displaced`` (a movable object the map draws elsewhere); with where the hit
  point was for the camera at impact (``in_view``; ``below_view``: under the image's lower
  edge at that distance; ``beside``: outside the horizontal field of view; ``behind``), the
  class of the object, the robot's speed and turn rate at impact and the footprint's part
  that touched (``front``, ``side``, ``rear``);
- ``fall``;
- a time-out over its last ``PROGRESS_WINDOW_S`` seconds: ``stalled`` (it moved under
  ``PROGRESS_RADIUS_M``: what the progress checker of ``SimCfg.recovery`` would back up
  from), ``oscillating`` (it moved, but ended within that of where it was),
  ``lost_route`` (it ended further from the goal than it was) or ``too_slow`` (it was still
  closing in).

The per-trial CSV and the result JSON keep the causes (``compass.eval.evaluate``); trials
written before causes existed read as ``unknown``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from compass.sim.env import NavVecEnv
from compass.sim.locomotion import integrate_pose
from compass.sim.safety import PROGRESS_RADIUS_M, PROGRESS_WINDOW_S
from compass.sim.semantics import SemanticClass

COLLISIONS = ("collision_mapped", "collision_unmapped", "collision_displaced")
TIMEOUTS = ("stalled", "oscillating", "lost_route", "too_slow")
CAUSES = (*COLLISIONS, "fall", *TIMEOUTS)
"""Every cause a failed trial can get (``unknown``: a trial recorded before causes)."""
VIEWS = ("in_view", "below_view", "beside", "behind")


class FailureProbe:
    """Recent poses of an evaluation batch, and the cause of each failed episode."""

    def __init__(self, env: NavVecEnv):
        self.env = env
        self.window = max(2, int(round(PROGRESS_WINDOW_S / env.cfg.dt)))
        self.poses = np.zeros((env.num_envs, self.window, 3))
        self.filled = np.zeros(env.num_envs, dtype=np.int64)
        self.goal_distance = np.zeros((env.num_envs, self.window))
        self.instances = env.instance.numpy().copy()
        """Each env's scene instance as of the last ``record`` (an ended episode's)."""

    def record(self) -> None:
        """Note every env's pose, goal distance and instance after a step.

        Call ``cause`` for the episodes a step ended first, then ``restart`` them, then this.
        """
        env = self.env
        self.instances = env.instance.numpy().copy()
        k = self.filled % self.window
        rows = np.arange(env.num_envs)
        self.poses[rows, k] = env.pose.numpy()
        self.goal_distance[rows, k] = env.distance.numpy()
        self.filled += 1

    def restart(self, i: int) -> None:
        """Env ``i`` starts an episode: forget its poses."""
        self.filled[i] = 0

    def cause(self, i: int, info: dict[str, Any], j: int) -> dict[str, Any]:
        """The failure fields of env ``i``'s finished episode (row ``j`` of ``info["episode"]``)."""
        out: dict[str, Any] = {
            "cause": "",
            "hit_view": "",
            "hit_class": "",
            "contact": "",
            "impact_speed": None,
            "impact_turn_rate": None,
        }
        if bool(info["success"][i]):
            return out
        if bool(info["fall"][i]):
            out["cause"] = "fall"
        elif bool(info["collision"][i]):
            out.update(self._collision(i, info["final_pose"][j], info["final_velocity"][j]))
        else:
            out["cause"] = self._timeout(i, float(info["final_distance"][j]))
        return out

    def _timeout(self, i: int, end_distance: float) -> str:
        """Stalled, oscillating, lost the route or too slow, from the last ``PROGRESS_WINDOW_S`` seconds."""
        n = int(min(self.filled[i], self.window))
        if n < 2:
            return "stalled"
        order = (np.arange(n) + (self.filled[i] - n)) % self.window
        poses = self.poses[i, order, :2]
        travelled = float(np.linalg.norm(np.diff(poses, axis=0), axis=1).sum())
        net = float(np.linalg.norm(poses[-1] - poses[0]))
        if travelled < PROGRESS_RADIUS_M:
            return "stalled"
        if net < PROGRESS_RADIUS_M:
            return "oscillating"
        return "lost_route" if end_distance > float(self.goal_distance[i, order[0]]) else "too_slow"

    def _collision(self, i: int, pose: torch.Tensor, velocity: torch.Tensor) -> dict[str, Any]:
        """What env ``i`` hit moving from ``pose`` at ``velocity``, and where it was for the camera."""
        env = self.env
        inst = env.instances[int(self.instances[i])]
        dt = env.cfg.dt / env.cfg.substeps
        ahead = integrate_pose(pose[None].float(), velocity[None].float(), 2 * dt)[0].numpy()
        pts = env.pool.footprint.numpy()
        c, s = math.cos(ahead[2]), math.sin(ahead[2])
        world = ahead[:2] + pts @ np.array([[c, s], [-s, c]], dtype=np.float64)
        hit = inst.omap.is_occupied(world)
        contact = world[hit].mean(0) if hit.any() else world[np.argmin(inst.omap.distance(world))]
        p = pose.numpy().astype(np.float64)
        local = contact - p[:2]
        bearing = math.atan2(local[1], local[0]) - p[2]
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        part = "front" if abs(bearing) < math.pi / 4 else "rear" if abs(bearing) > 3 * math.pi / 4 else "side"
        box = _box_at(inst.scene, contact, env.embodiment.height)
        cause, klass, top = "collision_mapped", "", env.embodiment.height
        if box is not None:
            scene = inst.scene
            obj = int(scene.object_ids[box])
            klass = SemanticClass(int(scene.classes[box])).name.lower()
            top = float(scene.centers[box, 2] + 0.5 * scene.sizes[box, 2])
            if obj >= 0 and obj in set(inst.unmapped.tolist()):
                cause = "collision_displaced" if obj in set(inst.displaced.tolist()) else "collision_unmapped"
        return {
            "cause": cause,
            "hit_view": self._view(p, contact, top),
            "hit_class": klass,
            "contact": part,
            "impact_speed": round(float(torch.linalg.norm(velocity[:2])), 3),
            "impact_turn_rate": round(float(velocity[2]), 3),
        }

    def _view(self, pose: np.ndarray, point: np.ndarray, top: float) -> str:
        """Where ``point`` (an obstacle whose top is at ``top`` m) was for the camera at ``pose``."""
        env = self.env
        mount, cam = env.embodiment.camera, env.cfg.camera
        xy = pose[:2] + mount.forward * np.array([math.cos(pose[2]), math.sin(pose[2])])
        d = point - xy
        bearing = (math.atan2(d[1], d[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi
        if abs(bearing) > 3 * math.pi / 4:
            return "behind"
        if abs(bearing) > math.radians(cam.hfov_deg) / 2:
            return "beside"
        vfov = 2 * math.atan(0.5 * cam.height / cam.focal)
        low = mount.height - float(np.linalg.norm(d)) * math.tan(math.radians(mount.pitch_deg) + vfov / 2)
        return "below_view" if top < low else "in_view"


def _box_at(scene: Any, xy: np.ndarray, height: float, margin: float = 0.08) -> int | None:
    """Index of the box of ``scene`` nearest ``xy`` that holds it, or None.

    A box holds the point when it contains it (grown by ``margin``) and rises into the robot's height.
    """
    c = scene.centers[:, :2].astype(np.float64)
    d = xy[None] - c
    cy, sy = np.cos(scene.yaws), np.sin(scene.yaws)
    lx = cy * d[:, 0] + sy * d[:, 1]
    ly = -sy * d[:, 0] + cy * d[:, 1]
    half = 0.5 * scene.sizes[:, :2] + margin
    z = scene.z_ranges
    inside = (np.abs(lx) <= half[:, 0]) & (np.abs(ly) <= half[:, 1]) & (z[:, 0] < height) & (z[:, 1] > 0.02)
    if not inside.any():
        return None
    idx = np.flatnonzero(inside)
    return int(idx[np.argmin(np.hypot(lx[idx], ly[idx]))])
