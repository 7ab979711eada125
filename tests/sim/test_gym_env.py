from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from compass.sim.embodiments import builtin_embodiments
from compass.sim.env import POLICY_KEYS, PRIVILEGED_KEYS
from compass.sim.gym_env import NavGymEnv, NavGymVectorEnv, register_envs
from compass.sim.simcfg import CameraCfg, SimCfg

SMALL = {"camera_height": 16, "camera_width": 24}
POOL = SimCfg(pool_size=2)
"""A small scene pool keeps the seeded resets (which rebuild the scenes) quick."""


def make(name: str, **kw: object) -> gymnasium.Env:
    return gymnasium.make(f"compass/Nav-{name}-v0", sim_cfg=POOL, **SMALL, **kw)


def test_register_is_idempotent() -> None:
    ids = [f"compass/Nav-{n}-v0" for n in builtin_embodiments()]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn "Overriding environment"
        assert register_envs() == ids
    assert all(i in gymnasium.registry for i in ids)


@pytest.mark.parametrize("name", builtin_embodiments())
def test_make_every_embodiment(name: str) -> None:
    env = make(name)
    obs, info = env.reset(seed=1)
    assert set(obs) == set(POLICY_KEYS)
    assert obs["rgb"].shape == (16, 24, 3) and obs["rgb"].dtype == np.uint8
    assert obs in env.observation_space and info == {}
    lim = env.unwrapped.sim.embodiment.limits
    box = env.action_space
    assert box.dtype == np.float32
    np.testing.assert_allclose(box.low, [lim.vx_min, -lim.vy_max, -lim.wz_max])
    np.testing.assert_allclose(box.high, [lim.vx_max, lim.vy_max, lim.wz_max])
    env.close()


@pytest.mark.parametrize("name", ["carter", "h1"])
@pytest.mark.parametrize("privileged", [False, True])
def test_check_env(name: str, privileged: bool) -> None:
    env = make(name, privileged=privileged)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_random_steps_stay_in_space() -> None:
    env = make("spot", privileged=True)
    obs, _ = env.reset(seed=3)
    assert set(obs) == set(POLICY_KEYS + PRIVILEGED_KEYS)
    env.action_space.seed(3)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs in env.observation_space
        assert isinstance(reward, float)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        assert all(isinstance(info[k], bool) for k in ("success", "collision", "fall"))
        assert info["is_success"] == info["success"]
        if terminated or truncated:
            assert info["final_pose"].shape == (3,)
            assert isinstance(info["episode"]["length"], int)
            # the final observation ends at the final pose; reset() gives the new episode
            assert np.allclose(obs["pose"], info["final_pose"])
            first, _ = env.reset()
            assert first in env.observation_space
            assert np.all(first["prev_action"] == 0.0)
    env.close()


def test_terminal_step_then_reset() -> None:
    env = NavGymEnv(embodiment="carter", sim_cfg=SimCfg(pool_size=1, camera=CameraCfg(16, 24)))
    env.reset(seed=0)
    for _ in range(300):  # full speed ahead ends in a collision or a time-out
        obs, _, terminated, truncated, info = env.step(env.action_space.high)
        if terminated or truncated:
            break
    assert terminated or truncated
    assert terminated == (info["success"] or info["collision"] or info["fall"])
    assert np.array_equal(obs["prev_action"], env.action_space.high)  # the final observation
    first, _ = env.reset()  # the episode the simulator already began
    assert np.all(first["prev_action"] == 0.0)
    assert np.array_equal(first["route"], env.sim.observe()["route"][0].numpy())
    second, _ = env.reset()  # mid-episode: a new task
    assert second in env.observation_space
    env.close()


def test_seeded_reset_is_reproducible_after_other_seeds() -> None:
    env = make("h1", privileged=True)
    a, _ = env.reset(seed=0)
    env.reset(seed=5)
    b, _ = env.reset(seed=0)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    env.close()


@pytest.mark.parametrize("action", [np.zeros(2), np.zeros((1, 3)), np.array([0.0, np.nan, 0.0]), "fast"])
def test_bad_action_raises(action: object) -> None:
    env = make("g1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(action)
    env.close()


def test_unknown_reset_options_raise() -> None:
    env = make("g1")
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"difficulty": 3})
    env.close()


def check_vector(envs: gymnasium.vector.VectorEnv, n: int) -> None:
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, _ = envs.reset(seed=0)
    assert obs in envs.observation_space
    envs.action_space.seed(0)
    for _ in range(10):
        actions = envs.action_space.sample()
        assert actions.shape == (n, 3)
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        assert obs in envs.observation_space
        assert obs["rgb"].shape == (n, 16, 24, 3) and obs["route"].shape == (n, 10, 4)
        assert obs["route_mask"].shape == (n, 10)
        for flags in (terminated, truncated, infos["success"], infos["collision"]):
            assert isinstance(flags, np.ndarray) and flags.shape == (n,) and flags.dtype == bool
        assert isinstance(rewards, np.ndarray) and rewards.shape == (n,)
        if "episode" in infos:
            mask = infos["_episode"]
            assert np.array_equal(mask, terminated | truncated)
            assert infos["final_pose"].shape == (n, 3)
            assert infos["episode"]["return"].shape == (n,)
        for i in range(n):
            assert {k: v[i] for k, v in obs.items()} in envs.single_observation_space
    with pytest.raises(ValueError, match="actions"):
        envs.step(np.zeros((n + 1, 3)))
    envs.close()


def test_vector_adapter() -> None:
    envs = NavGymVectorEnv(4, embodiment="h1", privileged=True, sim_cfg=POOL, **SMALL)
    assert envs.single_action_space.shape == (3,)
    assert envs.action_space.shape == (4, 3)
    assert set(envs.single_observation_space.spaces) == set(POLICY_KEYS + PRIVILEGED_KEYS)
    check_vector(envs, 4)


def test_vector_carter_collides_and_autoresets() -> None:
    envs = NavGymVectorEnv(4, embodiment="carter", sim_cfg=SimCfg(pool_size=1), **SMALL)
    envs.reset(seed=0)
    seen = np.zeros(4, bool)
    for _ in range(300):
        _, _, terminated, truncated, infos = envs.step(np.tile(envs.single_action_space.high, (4, 1)))
        done = terminated | truncated
        if done.any():
            assert np.array_equal(infos["_final_pose"], done)
            assert np.all(infos["episode"]["length"][done] > 0)
            assert np.all(infos["episode"]["length"][~done] == 0)
        seen |= done
        if seen.all():
            break
    assert seen.all()
    envs.close()


def test_make_vec() -> None:
    envs = gymnasium.make_vec(
        "compass/Nav-h1-v0",
        num_envs=4,
        vectorization_mode="vector_entry_point",
        sim_cfg=POOL,
        **SMALL,
    )
    assert isinstance(envs, NavGymVectorEnv) and envs.num_envs == 4
    check_vector(envs, 4)
