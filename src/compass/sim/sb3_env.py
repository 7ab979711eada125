"""A Stable-Baselines3 ``VecEnv`` over the batched simulator: no glue, one simulator for all envs.

``DummyVecEnv`` over ``NavGymEnv`` would build one whole simulator (scenes, ray engine) per
env and step them one by one; ``NavSB3VecEnv`` steps one ``NavVecEnv`` of ``num_envs``::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from compass.sim.sb3_env import NavSB3VecEnv

    env = VecMonitor(NavSB3VecEnv(num_envs=8, embodiment="h1", camera_height=32, camera_width=48))
    PPO("MultiInputPolicy", env, n_steps=64).learn(2048)

Observations and actions are those of ``compass.sim.gym_env`` (dicts of numpy arrays; the
image is uint8 HWC, which SB3's ``MultiInputPolicy`` transposes itself). SB3's conventions:
``infos[i]["is_success"]``, ``"terminal_observation"`` (the finished episode's last
observation; the returned one is the next episode's first) and ``"TimeLimit.truncated"``.
``seed(s)`` reseeds the whole simulator at the next ``reset`` (env ``i`` is not seeded on
its own: they share scenes and one random stream). Needs the ``sb3`` extra
(``pip install -e '.[sb3]'``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from compass.sim.gym_env import FLAG_KEYS, as_actions, make_sim, obs_to_numpy
from compass.sim.simcfg import SimCfg


class NavSB3VecEnv(VecEnv):
    """``num_envs`` navigation envs in one ``NavVecEnv``, as an SB3 ``VecEnv``.

    Arguments that are None keep the value of ``sim_cfg`` (default ``SimCfg()``).
    """

    render_mode: str | None = None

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
        self.sim, obs_space, act_space = make_sim(
            sim_cfg, num_envs, embodiment, scene, camera_height, camera_width, seed, privileged
        )
        self._keys = tuple(obs_space.spaces)
        self._actions: np.ndarray | None = None
        super().__init__(self.sim.num_envs, obs_space, act_space)

    # ------------------------------------------------------------------ the VecEnv API
    def reset(self) -> VecEnvObs:
        """Start an episode in every env (reseeding the simulator if ``seed`` was called)."""
        seed = self._seeds[0]
        obs, _ = self.sim.reset(seed)
        self._reset_seeds()
        self._reset_options()
        return obs_to_numpy(obs, self._keys)

    def step_async(self, actions: np.ndarray) -> None:
        """Hold (num_envs, 3) commands (vx, vy, wz) for ``step_wait``."""
        self._actions = as_actions(actions, (self.num_envs, 3))

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env; finished ones restart (SB3's auto-reset)."""
        if self._actions is None:
            raise RuntimeError("step_wait called without step_async")
        obs, rewards, term, trunc, infos = self.sim.step(self._actions)
        self._actions = None
        flags = {k: infos[k].numpy() for k in FLAG_KEYS}
        terms = {k: v.numpy() for k, v in infos["reward_terms"].items()}
        info_list: list[dict[str, Any]] = [
            {
                "is_success": bool(flags["success"][i]),
                **{k: bool(flags[k][i]) for k in FLAG_KEYS},
                "reward_terms": {k: float(v[i]) for k, v in terms.items()},
            }
            for i in range(self.num_envs)
        ]
        done = (term | trunc).numpy()
        if "episode" in infos:
            final = obs_to_numpy(infos["final_obs"], self._keys)
            for row, i in enumerate(infos["episode"]["env_ids"].tolist()):
                info_list[i]["terminal_observation"] = {k: v[row] for k, v in final.items()}
                info_list[i]["TimeLimit.truncated"] = bool(trunc[i]) and not bool(term[i])
        return obs_to_numpy(obs, self._keys), rewards.numpy().astype(np.float32), done, info_list

    def close(self) -> None:
        """Release the simulator's ray engine."""
        self.sim.close()

    # ------------------------------------------------------------------ attributes
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of this adapter, once per env asked for (the envs share it)."""
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the adapter (the envs share one)."""
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the simulator once per env asked for."""
        method = getattr(self.sim, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """No env is a Gymnasium wrapper here."""
        return [False for _ in self._indices(indices)]
