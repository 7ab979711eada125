"""Specialist rollouts for distillation: p_hat, the specialist's Gaussian, outcome flags.

HDF5 layout (one row per control step, episodes contiguous; see ``compass.data.episodes``):
``p_hat`` (T, P+2) float32, ``action`` (T, 3) the specialist's deterministic command
(base + residual mean, m/s and rad/s), ``action_std`` (T, 3) its std, ``episode`` (T,) int32,
``done`` (T,) bool, ``success`` and ``fall`` (T,) bool (the episode's outcome, on all its
rows). Attributes: ``embodiment``, ``scene``, ``seed``, ``specialist``, ``base``, ``config``.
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
from compass.config import ConfigError
from compass.data.config import SpecialistRecordCfg
from compass.data.episodes import (
    EpisodeBuffers,
    EpisodeWriter,
    Fields,
    field_shape,
    read_validated,
    stack_episode,
)
from compass.policies.closed_loop import SpecialistPolicy
from compass.policies.loading import load_specialist
from compass.sim.embodiments import same_robot
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import SimCfg


def specialist_fields(p_hat_dim: int) -> Fields:
    """The dataset spec for a given p_hat size."""
    return {
        "p_hat": ((p_hat_dim,), np.float32),
        "action": ((3,), np.float32),
        "action_std": ((3,), np.float32),
        "episode": ((), np.int32),
        "done": ((), np.bool_),
        "success": ((), np.bool_),
        "fall": ((), np.bool_),
    }


def record_specialist(
    run_dir: str | Path,
    out: str | Path,
    cfg: SpecialistRecordCfg,
    progress: Callable[[int, int], None] | None = None,
    embodiment: str | None = None,
) -> Path:
    """Roll out a specialist (deterministic mean) and write its episodes (resumable).

    A residual policy shared by several bodies records the robot ``embodiment`` (a name or a
    YAML path: the dataset's ``embodiment``); a specialist records its own robot.
    """
    spec = load_specialist(run_dir)
    if spec.cfg.shared and embodiment is None:
        raise ConfigError(
            f"{run_dir}: this residual policy is shared by several bodies: name the one to record"
        )
    if not spec.cfg.shared and embodiment is not None and not same_robot(embodiment, spec.cfg.embodiment):
        raise ConfigError(
            f"{run_dir}: this specialist was trained for '{spec.cfg.embodiment}', not '{embodiment}'"
        )
    robot = embodiment if spec.cfg.shared and embodiment is not None else spec.cfg.embodiment
    if (extra := spec.cfg.extra_input) is not None:
        raise ConfigError(
            f"{run_dir}: this specialist's actor also sees {extra}, which a generalist does not: "
            "its dataset would teach commands from an input the student never gets"
        )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    p_dim = spec.base.cfg.policy_dim + 2
    writer = EpisodeWriter(
        out,
        specialist_fields(p_dim),
        {
            "embodiment": robot,
            "scene": cfg.scene,
            "seed": cfg.seed,
            "specialist": str(Path(run_dir).resolve()),
            "config": json.dumps(asdict(cfg)),
        },
        cfg.config_hash,
    )
    try:
        if writer.episodes >= cfg.episodes:
            return out
        sim = SimCfg(
            num_envs=cfg.num_envs,
            scene=cfg.scene,
            embodiment=robot,
            pool_size=cfg.pool_size,
            camera=spec.camera,
            seed=cfg.seed + 1000 * writer.episodes,
            final_observation=False,
            route=spec.cfg.route,  # type: ignore[arg-type]
            collision_check=spec.cfg.collision_check,
        )
        env = NavVecEnv(sim)
        policy = SpecialistPolicy(spec, env.num_envs, embodiment=env.embodiment)
        buffers = EpisodeBuffers(env.num_envs)
        with torch.inference_mode():
            obs, _ = env.reset()
            policy.reset(torch.ones(env.num_envs, dtype=torch.bool))
            while writer.episodes < cfg.episodes:
                threads.adapt()
                action, p_hat, std = policy.act_recorded(obs)
                step = {"p_hat": p_hat.numpy(), "action": action.numpy(), "action_std": std.numpy()}
                obs, _, term, trunc, info = env.step(action)
                dones = term | trunc
                policy.reset(dones)
                buffers.append(step)
                for i, rows in buffers.ended(dones):
                    if writer.episodes < cfg.episodes:
                        success, fall = bool(info["success"][i]), bool(info["fall"][i])
                        writer.append(stack_episode(rows, writer.episodes, success=success, fall=fall))
                        if progress is not None:
                            progress(writer.episodes, cfg.episodes)
        env.close()
    finally:
        writer.close()
    return out


def load_specialist_data(
    path: str | Path, names: tuple[str, ...] | None = None, salvage: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read and validate one specialist dataset (only the arrays ``names``, default all).

    ``salvage``: damaged episodes are left out with a one-line warning instead of refused.
    """
    path = Path(path)
    p_dim = (field_shape(path, "p_hat") or (0,))[0]
    return read_validated(path, specialist_fields(p_dim), names, salvage)
