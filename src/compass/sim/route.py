"""Routes as the policy sees them: a path cut into robot-frame segments (NumPy only).

One home for the rule that turns a route (a polyline of (x, y) poses, e.g. an A* path or a
``nav_msgs/Path`` from a global planner) into the model's ``route`` / ``route_mask``
inputs. The simulator's ``RoutePlanner`` and the deployment runtime's ``Navigator`` both
call ``path_segments``, so a policy sees the same route on a robot as in training. No
PyTorch here: the runtime imports this module.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

PROGRESS_WINDOW = 60
"""Path points searched ahead of the current progress for the robot's nearest point."""


def resample(points: np.ndarray, spacing: float, keep_end: bool = False) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (the first point included)."""
    if len(points) < 2:
        return points.copy()
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    stations = np.arange(0.0, arc[-1] + 1e-9, spacing)
    if keep_end and arc[-1] - stations[-1] > 1e-6:
        stations = np.append(stations, arc[-1])
    return np.stack([np.interp(stations, arc, points[:, 0]), np.interp(stations, arc, points[:, 1])], 1)


def to_robot_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points (K, 2) in the frame of ``pose`` = (x, y, yaw)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = points - pose[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)


def advance(path: np.ndarray, progress: int, xy: np.ndarray) -> int:
    """Index of the path point nearest ``xy`` at or after ``progress`` (never moves backwards)."""
    window = path[progress : progress + PROGRESS_WINDOW]
    return progress + int(np.argmin(np.linalg.norm(window - xy[:2], axis=1)))


def path_segments(
    path: np.ndarray, progress: int, pose: np.ndarray, segments: int, segment_length: float
) -> tuple[np.ndarray, np.ndarray]:
    """The rest of ``path`` (K, 2) after point ``progress`` as (S, 4) robot-frame segments and (S,) mask.

    Like the straight route: segments of ``segment_length`` from the robot along the path
    (the last one shorter), zero-padded; a path longer than ``segments`` is cut.
    """
    pose = np.asarray(pose, dtype=np.float64)
    route = np.zeros((segments, 4), dtype=np.float32)
    mask = np.zeros(segments, dtype=bool)
    pts = np.concatenate([pose[None, :2], np.asarray(path, dtype=np.float64)[progress + 1 :]])
    local = to_robot_frame(resample(pts, segment_length, keep_end=True), pose)
    k = min(segments, len(local) - 1)
    route[:k, :2], route[:k, 2:] = local[:k], local[1 : k + 1]
    mask[:k] = True
    return route, mask


END_RADIUS_M = 0.5
"""A straight route ends only once the robot has passed its goal within this distance of it: the
simulator's default success radius (``SimCfg.success_radius``), so the route ends only where
stopping counts. A constant, not the env's radius, so that the runtime (which knows no success
radius) ends it at the same place."""


def passed_end(pose: Any, start: Any, goal: Any) -> Any:
    """Whether a straight route from ``start`` has ended at ``pose``: the robot has passed the goal.

    Passed = the robot's projection on the start -> goal line is at or beyond the goal, within
    ``END_RADIUS_M`` of it: where a path's progress (``advance``) reaches its last point and
    ``path_segments`` empties, so the two route kinds end alike (a policy trained on map routes
    stops there, instead of circling a goal the straight line keeps pointing back to). Callers
    latch it until the goal changes, as progress never moves backwards. NumPy or torch, batched.
    """
    xp = _array_module(pose)
    pose, start, goal = (xp.asarray(a, dtype=xp.float32) for a in (pose, start, goal))
    dx, dy = goal[..., 0] - start[..., 0], goal[..., 1] - start[..., 1]
    rx, ry = pose[..., 0] - goal[..., 0], pose[..., 1] - goal[..., 1]
    return (dx * rx + dy * ry >= 0) & (rx * rx + ry * ry <= END_RADIUS_M**2)


def straight_route(
    pose: Any, goal: Any, segments: int, segment_length: float, ended: Any = None
) -> tuple[Any, Any]:
    """Straight route to ``goal`` in the robot frame: (..., S, 4) float32 segments and (..., S) mask.

    ``pose`` (..., 3) = (x, y, yaw) and ``goal`` (..., >= 2) are NumPy arrays (the runtime: one
    robot) or torch tensors (the simulator: a batch); the one formula runs on either library,
    so the simulator's straight route and the runtime's fallback are the same rule. Segments
    of ``segment_length`` along the line (the last one shorter), zero where past the goal;
    all zero where ``ended`` (..., bool: the route has ended, ``passed_end`` latched).
    """
    xp = _array_module(pose)
    pose, goal = xp.asarray(pose, dtype=xp.float32), xp.asarray(goal, dtype=xp.float32)
    dx, dy = goal[..., 0] - pose[..., 0], goal[..., 1] - pose[..., 1]
    c, s = xp.cos(pose[..., 2]), xp.sin(pose[..., 2])
    local = xp.stack([c * dx + s * dy, -s * dx + c * dy], -1)
    if xp is np:
        length = np.linalg.norm(local, axis=-1, keepdims=True)
    else:
        length = xp.linalg.norm(local, dim=-1, keepdim=True)
    direction = local / xp.maximum(length, xp.asarray(1e-6, dtype=xp.float32))
    k = xp.arange(segments, dtype=xp.float32)
    a = xp.minimum(k * segment_length, length)
    b = xp.minimum((k + 1) * segment_length, length)
    mask = (k * segment_length) < length
    if ended is not None:
        mask = mask & ~xp.asarray(ended)[..., None]
    route = xp.concatenate(
        [direction[..., None, :] * a[..., None], direction[..., None, :] * b[..., None]], -1
    )
    return route * mask[..., None], mask


def _array_module(x: Any) -> Any:
    """NumPy, or torch for a tensor (imported only by whoever made the tensor: no torch here)."""
    module = type(x).__module__.split(".")[0]
    return sys.modules["torch"] if module == "torch" else np
