"""Stable-Baselines3 as a client: its PPO on the batched simulator through ``NavSB3VecEnv``."""

from __future__ import annotations

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from compass.sim.sb3_env import NavSB3VecEnv
from compass.sim.simcfg import CameraCfg, SimCfg

SIM = SimCfg(pool_size=1, scene="office", camera=CameraCfg(48, 64), episode_length=12)


def test_sb3_ppo_runs_on_one_batched_simulator():
    env = NavSB3VecEnv(num_envs=4, embodiment="carter", sim_cfg=SIM, seed=3)
    assert env.sim.num_envs == 4  # one simulator, not one per env
    model = PPO("MultiInputPolicy", VecMonitor(env), n_steps=16, batch_size=32, n_epochs=1, seed=0)
    model.learn(total_timesteps=64)
    assert model.num_timesteps >= 64
    assert len(model.ep_info_buffer) >= 4  # episodes of 12 steps ended and were counted
    env.close()


def test_sb3_conventions_terminal_observation_success_and_time_limit():
    env = NavSB3VecEnv(num_envs=3, embodiment="carter", sim_cfg=SIM, seed=1)
    env.seed(7)
    obs = env.reset()
    assert set(obs) == set(env.observation_space.spaces) and obs["rgb"].shape == (3, 48, 64, 3)
    ended = 0
    for _ in range(SIM.episode_length):
        obs, rewards, dones, infos = env.step(np.zeros((3, 3), np.float32))  # stand still: time-outs
        assert rewards.shape == (3,) and dones.dtype == bool
        assert all("is_success" in i and i["is_success"] == i["success"] for i in infos)
        for i, done in enumerate(dones):
            if done:
                ended += 1
                last = infos[i]["terminal_observation"]
                assert set(last) == set(obs) and infos[i]["TimeLimit.truncated"]
                assert np.all(obs["prev_action"][i] == 0.0)  # the next episode's first
    assert ended == 3
    again = NavSB3VecEnv(num_envs=3, embodiment="carter", sim_cfg=SIM, seed=1)
    env.seed(7)
    again.seed(7)
    assert np.array_equal(env.reset()["route"], again.reset()["route"])  # seed() reseeds the simulator
