"""Teacher demonstrations: recording (resumable) and loading with schema validation.

File layout (HDF5, one row per control step, episodes stored contiguously):

==================  ==================  ================================================
dataset             shape / dtype       meaning
==================  ==================  ================================================
``rgb``             (T, H, W, 3) uint8  camera image
``semantics``       (T, H, W) uint8     semantic labels
``depth``           (T, H, W) float16   z-depth, metres
``speed``           (T, 3) float32      measured (vx, vy, wz)
``route``           (T, 10, 4) float32  route segments in the robot frame (see ``route_kind``)
``route_mask``      (T, 10) bool        valid route segments
``goal_heading``    (T, 2) float32      (cos, sin) of the goal's relative heading
``prev_action``     (T, 3) float32      previously *executed* command
``action``          (T, 3) float32      the teacher's clean command (the label)
``executed``        (T, 3) float32      the command actually executed (label + noise)
``path``            (T, 5, 2) float32   next 5 teacher path points, 0.5 m apart, robot frame
``pose``            (T, 3) float32      (x, y, yaw) in the scene frame
``goal``            (T, 3) float32      goal pose in the scene frame
``episode``         (T,) int32          episode index
``first``           (T,) bool           first step of an episode
``done``            (T,) bool           last step of an episode
``route_kind``      (T,) uint8          0 = straight line, 1 = the simulator's route (A* on the
                                        building's map, ``SimCfg.route``)
``success``         (T,) bool           the episode ended at the goal (same on all its steps)
==================  ==================  ================================================

File attributes: ``schema_version``, ``scene``, ``embodiment``, ``seed``, ``config`` (JSON),
``config_hash``, ``episodes`` (complete episodes written), ``frames``. The episodes are
stored as one segment file each beside the head file (``compass.data.episodes``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from compass import threads
from compass.data.config import RecordCfg
from compass.data.episodes import (
    DatasetError,
    EpisodeBuffers,
    EpisodeWriter,
    field_shape,
    read_validated,
    stack_episode,
)
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg
from compass.teacher.controller import Teacher, TeacherCfg


def _fields(h: int, w: int) -> dict[str, tuple[tuple[int, ...], type]]:
    return {
        "rgb": ((h, w, 3), np.uint8),
        "semantics": ((h, w), np.uint8),
        "depth": ((h, w), np.float16),
        "speed": ((3,), np.float32),
        "route": ((10, 4), np.float32),
        "route_mask": ((10,), np.bool_),
        "goal_heading": ((2,), np.float32),
        "prev_action": ((3,), np.float32),
        "action": ((3,), np.float32),
        "executed": ((3,), np.float32),
        "path": ((5, 2), np.float32),
        "pose": ((3,), np.float32),
        "goal": ((3,), np.float32),
        "episode": ((), np.int32),
        "first": ((), np.bool_),
        "done": ((), np.bool_),
        "route_kind": ((), np.uint8),
        "success": ((), np.bool_),
    }


def record_demos(
    cfg: RecordCfg,
    out: str | Path,
    progress: Callable[[int, int], None] | None = None,
    teacher_cfg: TeacherCfg | None = None,
) -> Path:
    """Drive the teacher and write episodes to ``out`` until it holds ``cfg.episodes``.

    Resumable: an existing file with the same config is continued (a partly written
    episode from a killed run is dropped). Each episode gets action noise with
    probability ``noise_prob`` (the executed command is noisy, the label is clean) and the
    simulator's route (``cfg.route``; on the default replanned route the teacher drives on
    that very planner) instead of the straight one with probability ``planned_route_prob``.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = EpisodeWriter(
        out,
        _fields(cfg.camera_height, cfg.camera_width),
        {
            "scene": cfg.scene,
            "embodiment": cfg.embodiment,
            "seed": cfg.seed,
            "config": json.dumps(asdict(cfg)),
        },
        cfg.config_hash,
    )
    try:
        done_before = writer.episodes
        if done_before >= cfg.episodes:
            return out
        sim = SimCfg(
            num_envs=cfg.num_envs,
            scene=cfg.scene,
            embodiment=cfg.embodiment,
            pool_size=cfg.pool_size,
            camera=CameraCfg(cfg.camera_height, cfg.camera_width),
            seed=cfg.seed + 1000 * done_before,
            final_observation=False,
            blocked_share=cfg.blocked_share,
            route=cfg.route,  # type: ignore[arg-type]
        )
        env = NavVecEnv(sim)
        teacher = Teacher(env, teacher_cfg)
        _run(env, teacher, cfg, writer, progress)
        env.close()
    finally:
        writer.close()
    return out


def _run(
    env: NavVecEnv,
    teacher: Teacher,
    cfg: RecordCfg,
    writer: EpisodeWriter,
    progress: Callable[[int, int], None] | None,
) -> None:
    rng = np.random.default_rng([cfg.seed, writer.episodes])
    n = env.num_envs
    limits = torch.from_numpy(env.embodiment.limits.as_array())
    obs, _ = env.reset()
    buffers = EpisodeBuffers(n)
    noisy = rng.random(n) < cfg.noise_prob
    planned = rng.random(n) < cfg.planned_route_prob
    noise = torch.zeros(n, 3)
    while writer.episodes < cfg.episodes:
        threads.adapt()
        clean = teacher.act()
        path = teacher.path_ahead()
        route, mask = obs["route"], obs["route_mask"]
        if not planned.all():
            s_route, s_mask = env.line_route()
            sel = torch.from_numpy(planned)
            route = torch.where(sel[:, None, None], route, s_route)
            mask = torch.where(sel[:, None], mask, s_mask)
        white = torch.from_numpy(rng.standard_normal((n, 3)).astype(np.float32))
        noise = 0.85 * noise + 0.5 * cfg.noise_std * white * limits
        executed = clean + noise * torch.from_numpy(noisy).float()[:, None]
        executed = env.loco.clip(executed)
        step = {
            "rgb": obs["rgb"].numpy(),
            "semantics": obs["semantics"].numpy(),
            "depth": obs["depth"].numpy().astype(np.float16),
            "speed": obs["speed"].numpy(),
            "route": route.numpy(),
            "route_mask": mask.numpy(),
            "goal_heading": obs["goal_heading"].numpy(),
            "prev_action": obs["prev_action"].numpy(),
            "action": env.loco.clip(clean).numpy(),
            "executed": executed.numpy(),
            "path": path.numpy(),
            "pose": obs["pose"].numpy(),
            "goal": obs["goal"].numpy(),
        }
        obs, _, term, trunc, info = env.step(executed)
        done = (term | trunc).numpy()
        success = info["success"].numpy()
        buffers.append(step)
        for i, rows in buffers.ended(done):
            if (success[i] or cfg.keep_failures) and writer.episodes < cfg.episodes:
                kind = np.uint8(planned[i])
                writer.append(stack_episode(rows, writer.episodes, route_kind=kind, success=bool(success[i])))
                if progress is not None:
                    progress(writer.episodes, cfg.episodes)
            noisy[i] = rng.random() < cfg.noise_prob
            planned[i] = rng.random() < cfg.planned_route_prob
            noise[i] = 0.0


def demo_route(attrs: dict[str, Any]) -> str:
    """The simulator route kind demonstrations were recorded on.

    Files from before route kinds were recorded: ``planned``, the fixed map route.
    """
    config = attrs.get("config")
    return str(json.loads(config).get("route", "planned")) if isinstance(config, str) else "planned"


def load_demos(
    path: str | Path, fields: tuple[str, ...] | None = None, salvage: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a demonstration dataset (or a folder of shards) into memory after validating its schema.

    Returns (arrays, attributes). A folder's ``*.h5`` datasets are read in name order as one
    dataset: episode ids renumbered to follow on, ``episodes`` and ``frames`` summed,
    ``shards`` their number, the other attributes the first file's. Raises ``DatasetError``
    with a one-line message for a missing, damaged or foreign dataset, or one whose fields
    have the wrong shape/dtype; ``salvage``: damaged episodes are left out with a one-line
    warning instead (``compass.data.episodes``).
    """
    path = Path(path)
    if path.is_dir():
        return _load_shards(path, fields, salvage)
    h, w = (field_shape(path, "rgb") or (0, 0))[:2]  # read_validated reports an unreadable file
    return read_validated(path, _fields(h, w), fields, salvage)


def _load_shards(
    folder: Path, fields: tuple[str, ...] | None, salvage: bool
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    files = sorted(folder.glob("*.h5"))
    if not files:
        raise DatasetError(f"{folder}: no demonstration files (*.h5) in this folder")
    parts = [load_demos(f, fields, salvage) for f in files]
    offset, arrays = 0, []
    for part, attrs in parts:
        if "episode" in part:
            part = {**part, "episode": part["episode"] + np.int32(offset)}
        arrays.append(part)
        offset += int(attrs["episodes"])
    shapes = {k: v.shape[1:] for k, v in arrays[0].items()}
    for f, part in zip(files, arrays, strict=True):
        if {k: v.shape[1:] for k, v in part.items()} != shapes:
            raise DatasetError(f"{f}: shapes differ from {files[0].name} (another camera size?)")
    merged = {k: np.concatenate([p[k] for p in arrays]) for k in arrays[0]}
    attrs = dict(parts[0][1])
    attrs["episodes"] = offset
    attrs["frames"] = sum(int(a["frames"]) for _, a in parts)
    attrs["shards"] = len(files)
    return merged, attrs
