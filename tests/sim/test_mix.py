"""``compass.sim.mix.BodyMix``: several robots in one batch, rows in body order."""

from __future__ import annotations

import pytest
import torch

from compass.config import ConfigError
from compass.sim.embodiments import get_embodiment
from compass.sim.env import NavVecEnv
from compass.sim.mix import BodyMix
from compass.sim.simcfg import SimCfg
from tests.conftest import TINY_CAMERA


def _cfg(scene: str, n: int = 4, pool: int = 2) -> SimCfg:
    return SimCfg(num_envs=n, scene=scene, pool_size=pool, camera=TINY_CAMERA, seed=3)


def test_each_body_is_its_own_batch_and_rows_follow_body_order(open_scene):
    """Rows 0-1 are carter's env (seed 3), rows 2-3 spot's (seed 4): the same as each run alone."""
    bodies = [get_embodiment("carter"), get_embodiment("spot")]
    mix = BodyMix(_cfg(open_scene), bodies)
    alone = [
        NavVecEnv(SimCfg(num_envs=2, scene=open_scene, pool_size=1, camera=TINY_CAMERA, seed=3 + i), b)
        for i, b in enumerate(bodies)
    ]
    assert mix.body_index.tolist() == [0, 0, 1, 1]
    assert [e.embodiment.name for e in mix.envs] == ["carter", "spot"]
    obs, _ = mix.reset()
    ref = [e.reset()[0] for e in alone]
    for key in ("rgb", "pose", "goal", "route"):
        assert torch.equal(obs[key], torch.cat([r[key] for r in ref])), key
    command = torch.tensor([[0.6, 0.0, 0.2], [0.3, 0.0, -0.4], [0.6, 0.5, 0.2], [0.3, -0.5, -0.4]])
    for _ in range(3):
        obs, rewards, term, trunc, infos = mix.step(command)
        steps = [e.step(c) for e, c in zip(alone, command.split(2), strict=True)]
        assert torch.equal(obs["pose"], torch.cat([s[0]["pose"] for s in steps]))
        assert torch.equal(
            obs["speed"], torch.cat([s[0]["speed"] for s in steps])
        )  # spot moves sideways, carter cannot
        assert torch.equal(rewards, torch.cat([s[1] for s in steps]))
        assert torch.equal(infos["success"], torch.cat([s[4]["success"] for s in steps]))
    assert obs["speed"][0, 1] == 0.0 and obs["speed"][2, 1] != 0.0
    mix.close()
    for e in alone:
        e.close()


def test_finished_episodes_name_their_rows_in_the_whole_batch(open_scene):
    """An episode of body 1's env 0 ends as ``env_ids`` 2 (body 1 starts at row 2)."""
    mix = BodyMix(_cfg(open_scene), [get_embodiment("carter"), get_embodiment("h1")])
    mix.reset()
    mix.goal_distance_range = (2.0, 2.5)
    assert all(e.goal_distance_range == (2.0, 2.5) for e in mix.envs)
    for e in mix.envs:
        e.step_count[:] = e.cfg.episode_length - 1  # every episode times out on the next step
    _, _, _, trunc, infos = mix.step(torch.zeros(4, 3))
    assert trunc.all()
    assert infos["episode"]["env_ids"].tolist() == [0, 1, 2, 3]
    assert infos["episode"]["route_blocked"].dtype == torch.bool
    assert infos["final_pose"].shape == (4, 3) and infos["final_obs"]["pose"].shape == (4, 3)
    assert mix.step_count.tolist() == [0, 0, 0, 0]


def test_only_the_bodies_whose_episodes_end_report_them(open_scene):
    """Body 1's two envs end, body 0's do not: ``env_ids`` 2 and 3, two final poses, the rest running."""
    mix = BodyMix(_cfg(open_scene), [get_embodiment("carter"), get_embodiment("h1")])
    mix.reset()
    second = mix.envs[1]
    second.step_count[:] = second.cfg.episode_length - 1
    _, _, _, trunc, infos = mix.step(torch.zeros(4, 3))
    assert trunc.tolist() == [False, False, True, True]
    assert infos["episode"]["env_ids"].tolist() == [2, 3]
    assert infos["final_pose"].shape == (2, 3) and infos["final_obs"]["rgb"].shape[0] == 2
    assert mix.step_count.tolist() == [1, 1, 0, 0]


def test_a_mix_refuses_batches_it_cannot_split(open_scene):
    bodies = [get_embodiment("carter"), get_embodiment("h1"), get_embodiment("g1")]
    with pytest.raises(ConfigError, match="multiple of the 3 bodies"):
        BodyMix(_cfg(open_scene, n=4, pool=3), bodies)
    with pytest.raises(ConfigError, match="pool_size"):
        BodyMix(_cfg(open_scene, n=3, pool=2), bodies)
    with pytest.raises(ConfigError, match="at least one body"):
        BodyMix(_cfg(open_scene), [])
