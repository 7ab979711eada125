"""Gymnasium adapters for ``NavVecEnv``: a single env, a vector env and registered ids.

Importing this module registers ``compass/Nav-<embodiment>-v0`` for every built-in
embodiment::

    import gymnasium
    import compass.sim.gym_env  # noqa: F401  (registers the ids)

    env = gymnasium.make("compass/Nav-h1-v0", camera_height=32, camera_width=48)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    envs = gymnasium.make_vec(
        "compass/Nav-h1-v0", num_envs=8, vectorization_mode="vector_entry_point"
    )

Observations are dicts of numpy arrays (the policy keys of ``compass.sim.env``, plus the
privileged keys with ``privileged=True``); ``route_mask`` comes as int8 0/1
(``MultiBinary``). Actions are (vx m/s, vy m/s, wz rad/s) within the embodiment's limits;
commands outside them are clipped by the simulator. Episodes truncate after
``SimCfg.episode_length`` (256) steps.

Auto-reset: ``NavVecEnv`` resets a finished env inside ``step`` and hands the episode's
last observation over in ``infos["final_obs"]``. ``NavGymEnv`` returns that final
observation with ``terminated``/``truncated``; the next ``reset()`` without a seed returns
the first observation of the episode the simulator already began, and ``reset(seed=...)``
always reseeds. ``NavGymVectorEnv`` follows ``AutoresetMode.SAME_STEP``: the returned
observation is the new episode's first, ``infos["final_obs"]`` (with mask ``_final_obs``)
the old one's last.
"""

from __future__ import annotations

from copy import deepcopy
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from compass.sim.embodiments import Embodiment, builtin_embodiments
from compass.sim.env import POLICY_KEYS, PRIVILEGED_KEYS, NavVecEnv
from compass.sim.semantics import NUM_CLASSES
from compass.sim.simcfg import FAR, NEAR, SimCfg

Obs = dict[str, np.ndarray]
IMAGE_KEYS = ("rgb", "depth", "semantics")
FLAG_KEYS = ("success", "collision", "fall", "time_outs")
"""Per-step boolean infos of ``NavVecEnv.step``, passed on by both adapters."""


def action_space(embodiment: Embodiment) -> spaces.Box:
    """Box of (vx, vy, wz) commands within ``embodiment``'s velocity limits."""
    lim = embodiment.limits
    low = np.array([lim.vx_min, -lim.vy_max, -lim.wz_max], dtype=np.float32)
    return spaces.Box(low, lim.as_array(), dtype=np.float32)


def observation_space(cfg: SimCfg, embodiment: Embodiment, privileged: bool = False) -> spaces.Dict:
    """Observation space of one env of ``NavVecEnv(cfg)``; image keys only if ``cfg.render``.

    ``speed`` is unbounded (tracking noise); route points lie within
    ``route_segments * segment_length`` metres (the bound has 0.01 % slack for rounding).
    """
    h, w, s = cfg.camera.height, cfg.camera.width, cfg.route_segments
    reach = np.float32(s * cfg.segment_length * 1.0001)
    pose_box = spaces.Box(
        np.array([-np.inf, -np.inf, -np.pi], np.float32),
        np.array([np.inf, np.inf, np.pi], np.float32),
    )
    act = action_space(embodiment)
    space: dict[str, spaces.Space[Any]] = {
        "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
        "speed": spaces.Box(-np.inf, np.inf, (3,), np.float32),
        "route": spaces.Box(-reach, reach, (s, 4), np.float32),
        "route_mask": spaces.MultiBinary(s),
        "goal_heading": spaces.Box(-1.0, 1.0, (2,), np.float32),
        "prev_action": spaces.Box(act.low, act.high, dtype=np.float32),
        "depth": spaces.Box(NEAR, FAR, (h, w), np.float32),
        "semantics": spaces.Box(0, NUM_CLASSES - 1, (h, w), np.uint8),
        "pose": pose_box,
        "goal": deepcopy(pose_box),
    }
    keys = POLICY_KEYS + (PRIVILEGED_KEYS if privileged else ())
    return spaces.Dict({k: space[k] for k in keys if cfg.render or k not in IMAGE_KEYS})


def make_sim_cfg(
    sim_cfg: SimCfg | None,
    num_envs: int | None,
    embodiment: str | None,
    scene: str | None,
    camera_height: int | None,
    camera_width: int | None,
    seed: int | None,
) -> SimCfg:
    """``sim_cfg`` (default ``SimCfg()``) with each argument that is not None as its field."""
    cfg = sim_cfg or SimCfg()
    camera = replace(
        cfg.camera,
        height=cfg.camera.height if camera_height is None else camera_height,
        width=cfg.camera.width if camera_width is None else camera_width,
    )
    return replace(
        cfg,
        num_envs=cfg.num_envs if num_envs is None else num_envs,
        embodiment=cfg.embodiment if embodiment is None else embodiment,
        scene=cfg.scene if scene is None else scene,
        seed=cfg.seed if seed is None else seed,
        camera=camera,
    )


def make_sim(
    sim_cfg: SimCfg | None,
    num_envs: int | None,
    embodiment: str | None,
    scene: str | None,
    camera_height: int | None,
    camera_width: int | None,
    seed: int | None,
    privileged: bool,
) -> tuple[NavVecEnv, spaces.Dict, spaces.Box]:
    """The simulator of an adapter (``make_sim_cfg``'s arguments) with one env's spaces."""
    cfg = make_sim_cfg(sim_cfg, num_envs, embodiment, scene, camera_height, camera_width, seed)
    sim = NavVecEnv(cfg)
    return sim, observation_space(cfg, sim.embodiment, privileged), action_space(sim.embodiment)


def obs_to_numpy(obs: dict[str, torch.Tensor], keys: tuple[str, ...], env: int | None = None) -> Obs:
    """Numpy copies of ``obs[keys]``, of all envs or of row ``env``; the mask as int8."""
    out = {}
    for k in keys:
        value = (obs[k] if env is None else obs[k][env]).numpy()
        out[k] = value.astype(np.int8) if k == "route_mask" else value.copy()
    return out


def as_actions(actions: object, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a float32 array of ``shape``, or a ValueError naming them."""
    try:
        a = np.asarray(actions, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise ValueError(f"actions: cannot convert {type(actions).__name__} to floats") from e
    if a.shape != shape:
        raise ValueError(f"actions: expected shape {shape} for (vx, vy, wz), got {a.shape}")
    return a


def _check_options(options: dict[str, Any] | None) -> None:
    if options:
        raise ValueError(f"options: no reset options are supported, got {sorted(options)}")


class NavGymEnv(gymnasium.Env[dict[str, Any], np.ndarray]):
    """One navigation env as a ``gymnasium.Env`` (see the module docstring on auto-reset).

    Arguments that are None keep the value of ``sim_cfg`` (default ``SimCfg()``);
    ``num_envs`` is always 1. Without a seed the first ``reset`` uses ``SimCfg.seed``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        embodiment: str | None = None,
        scene: str | None = None,
        camera_height: int | None = None,
        camera_width: int | None = None,
        privileged: bool = False,
        seed: int | None = None,
        sim_cfg: SimCfg | None = None,
    ):
        self.sim, obs_space, self.action_space = make_sim(
            sim_cfg, 1, embodiment, scene, camera_height, camera_width, seed, privileged
        )
        self.privileged = privileged
        self.observation_space = obs_space
        self._keys = tuple(obs_space.spaces)
        self._next_obs: Obs | None = None
        """First observation of the episode ``NavVecEnv`` started when the last one ended."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Start an episode; without a seed right after an episode's end, the one already begun."""
        _check_options(options)
        super().reset(seed=seed)
        if seed is None and self._next_obs is not None:
            obs, self._next_obs = self._next_obs, None
            return obs, {}
        self._next_obs = None
        return obs_to_numpy(self.sim.reset(seed)[0], self._keys, 0), {}

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        """Apply one (vx, vy, wz) command; after an episode's end, obs is the next first one."""
        obs, rewards, term, trunc, infos = self.sim.step(as_actions(action, (3,))[None])
        terminated, truncated = bool(term[0]), bool(trunc[0])
        info: dict[str, Any] = {k: bool(infos[k][0]) for k in FLAG_KEYS}
        info["is_success"] = info["success"]  # the key Stable-Baselines3 and others read
        info["reward_terms"] = {k: float(v[0]) for k, v in infos["reward_terms"].items()}
        out = obs_to_numpy(obs, self._keys, 0)
        self._next_obs = None
        if terminated or truncated:
            episode = infos["episode"]
            info["episode"] = {k: v[0].item() for k, v in episode.items() if k != "env_ids"}
            info["final_pose"] = infos["final_pose"][0].numpy()
            self._next_obs = out
            out = obs_to_numpy(infos["final_obs"], self._keys, 0)
        return out, float(rewards[0]), terminated, truncated, info

    def close(self) -> None:
        """Release the simulator's ray engine."""
        self.sim.close()


def _scatter(values: np.ndarray, ids: np.ndarray, n: int) -> np.ndarray:
    """(n, ...) zeros with rows ``ids`` set to ``values``."""
    full = np.zeros((n, *values.shape[1:]), dtype=values.dtype)
    full[ids] = values
    return full


def vector_infos(infos: dict[str, Any], n: int, keys: tuple[str, ...]) -> dict[str, Any]:
    """``NavVecEnv.step`` infos in Gymnasium's vector layout (N-long arrays, ``_key`` masks)."""
    out: dict[str, Any] = {k: infos[k].numpy().copy() for k in FLAG_KEYS}
    out["is_success"] = out["success"].copy()  # the key Stable-Baselines3 and others read
    out["reward_terms"] = {k: v.numpy().copy() for k, v in infos["reward_terms"].items()}
    if "episode" in infos:
        ids = infos["episode"]["env_ids"].numpy()
        episode = {k: v for k, v in infos["episode"].items() if k != "env_ids"}
        out["episode"] = {k: _scatter(v.numpy(), ids, n) for k, v in episode.items()}
        out["_episode"] = _scatter(np.ones(len(ids), bool), ids, n)
        out["final_pose"] = _scatter(infos["final_pose"].numpy(), ids, n)
        out["_final_pose"] = out["_episode"].copy()
        final = obs_to_numpy(infos["final_obs"], keys)
        out["final_obs"] = {k: _scatter(v, ids, n) for k, v in final.items()}
        out["_final_obs"] = out["_episode"].copy()
    return out


class NavGymVectorEnv(VectorEnv[Obs, np.ndarray, np.ndarray]):
    """``NavVecEnv`` as a ``gymnasium.vector.VectorEnv`` (same-step auto-reset, numpy in/out).

    Arguments as for ``NavGymEnv``; ``num_envs`` None keeps ``sim_cfg.num_envs``. Infos hold
    the flags ``success``, ``collision``, ``fall``, ``time_outs`` and ``reward_terms``
    (N,) each, and for finished envs ``episode`` and ``final_pose`` with ``_episode`` and
    ``_final_pose`` masks, and ``final_obs`` with ``_final_obs`` (see the module docstring).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int | None = None,
        embodiment: str | None = None,
        scene: str | None = None,
        camera_height: int | None = None,
        camera_width: int | None = None,
        privileged: bool = False,
        seed: int | None = None,
        sim_cfg: SimCfg | None = None,
    ):
        self.sim, obs_space, self.single_action_space = make_sim(
            sim_cfg, num_envs, embodiment, scene, camera_height, camera_width, seed, privileged
        )
        self.num_envs = self.sim.num_envs
        self.privileged = privileged
        self.single_observation_space = obs_space
        self.observation_space = batch_space(obs_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._keys = tuple(obs_space.spaces)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Reset every env (one int seed reseeds all of them, scenes included)."""
        _check_options(options)
        super().reset(seed=seed)
        return obs_to_numpy(self.sim.reset(seed)[0], self._keys), {}

    def step(self, actions: np.ndarray) -> tuple[Obs, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply (N, 3) commands; finished envs are reset in the same step."""
        obs, rewards, term, trunc, infos = self.sim.step(as_actions(actions, (self.num_envs, 3)))
        return (
            obs_to_numpy(obs, self._keys),
            rewards.numpy().copy(),
            term.numpy().copy(),
            trunc.numpy().copy(),
            vector_infos(infos, self.num_envs, self._keys),
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Release the simulator's ray engine (``VectorEnv.close`` calls this)."""
        self.sim.close()


def register_envs() -> list[str]:
    """Register ``compass/Nav-<name>-v0`` for every built-in embodiment (idempotent)."""
    ids = []
    for name in builtin_embodiments():
        env_id = f"compass/Nav-{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point="compass.sim.gym_env:NavGymEnv",
                vector_entry_point="compass.sim.gym_env:NavGymVectorEnv",
                kwargs={"embodiment": name},
            )
        ids.append(env_id)
    return ids


register_envs()
