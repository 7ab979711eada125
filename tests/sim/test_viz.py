"""``compass.sim.viz``: the scripted and random policies, and the simulator pictures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from compass.sim.embodiments import Footprint
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import SimCfg
from compass.sim.viz import footprint_outline, random_policy, record_video, render_view, scripted_policy
from compass.sim.viz.video import _follow_window


def test_scripted_policy_reaches_goal_in_open_scene(open_scene: str) -> None:
    env = NavVecEnv(SimCfg(num_envs=1, pool_size=1, scene=open_scene, embodiment="carter", render=False))
    obs, _ = env.reset()
    reached = False
    for _ in range(150):
        obs, _, terminated, _, infos = env.step(scripted_policy(obs, env))
        assert not bool(infos["collision"][0])
        if bool(infos["success"][0]):
            reached = True
            break
        assert not bool(terminated[0])
    assert reached


@pytest.mark.parametrize("embodiment", ["h1", "spot"])
def test_scripted_policy_does_not_make_legged_robots_fall(open_scene: str, embodiment: str) -> None:
    env = NavVecEnv(SimCfg(num_envs=8, pool_size=1, scene=open_scene, embodiment=embodiment, render=False))
    obs, _ = env.reset()
    successes = 0
    for _ in range(120):
        obs, _, _, _, infos = env.step(scripted_policy(obs, env))
        assert not infos["fall"].any()
        successes += int(infos["success"].sum())
    assert successes >= 8


def test_policies_respect_limits(open_scene: str) -> None:
    env = NavVecEnv(SimCfg(num_envs=4, pool_size=1, scene=open_scene, embodiment="g1", render=False))
    lim = env.embodiment.limits
    low = torch.tensor([lim.vx_min, -lim.vy_max, -lim.wz_max])
    high = torch.tensor([lim.vx_max, lim.vy_max, lim.wz_max])
    generator = torch.Generator().manual_seed(0)
    obs, _ = env.reset()
    for _ in range(20):
        for action in (scripted_policy(obs, env), random_policy(obs, env, generator)):
            assert action.shape == (4, 3)
            assert ((action >= low - 1e-6) & (action <= high + 1e-6)).all()
        obs, *_ = env.step(random_policy(obs, env, generator))


def test_footprint_outline_matches_shape() -> None:
    box = footprint_outline(Footprint("box", length=1.0, width=0.5))
    np.testing.assert_allclose(np.abs(box), [[0.5, 0.25]] * 4)
    circle = footprint_outline(Footprint("circle", radius=0.3))
    np.testing.assert_allclose(np.hypot(circle[:, 0], circle[:, 1]), 0.3)


def test_follow_window_stays_inside_large_maps() -> None:
    extent = (0.0, 24.0, 0.0, 38.0)
    assert _follow_window(np.array([12.0, 19.0]), extent, 10.0) == (7.0, 17.0, 14.0, 24.0)
    assert _follow_window(np.array([0.5, 37.0]), extent, 10.0) == (0.0, 10.0, 28.0, 38.0)
    x0, x1, _, _ = _follow_window(np.array([3.0, 3.0]), (0.0, 6.0, 0.0, 38.0), 10.0)
    assert (x0, x1) == (-2.0, 8.0)


def test_render_view_left_is_left(tmp_path: Path) -> None:
    """A person 45 degrees to the left and a rack 45 degrees to the right land on their sides."""
    scene = tmp_path / "sides.yaml"
    boxes = [
        {"center": [6, 9, 0.9], "size": [0.6, 0.6, 1.8], "class": "person_cart"},
        {"center": [9, 6, 1.0], "size": [0.6, 2.0, 2.0], "class": "rack"},
    ]
    scene.write_text(yaml.safe_dump({"name": "sides", "bounds": [0, 0, 12, 12], "boxes": boxes}))
    env = NavVecEnv(SimCfg(num_envs=1, pool_size=1, scene=str(scene), embodiment="carter"))
    env.reset()
    obs = env.place([0], torch.tensor([[6.0, 6.0, math.pi / 4]]), torch.tensor([[3.0, 3.0, 0.0]]))
    labels = obs["semantics"][0].numpy()
    cols_person = np.nonzero((labels == 7).any(axis=0))[0]
    cols_rack = np.nonzero((labels == 3).any(axis=0))[0]
    assert cols_person.max() < labels.shape[1] / 2 < cols_rack.min()
    image = render_view(env, 0, obs)
    assert image.ndim == 3 and image.shape[2] == 3


def test_record_video_leaves_nothing_on_error(tmp_path: Path, open_scene: str) -> None:
    env = NavVecEnv(SimCfg(num_envs=1, pool_size=1, scene=open_scene, embodiment="carter"))
    calls = 0

    def failing_policy(obs: dict[str, torch.Tensor], env: NavVecEnv) -> torch.Tensor:
        nonlocal calls
        calls += 1
        if calls == 3:
            raise RuntimeError("policy exploded")
        return scripted_policy(obs, env)

    for name in ("run.gif", "run.mp4"):
        calls = 0
        with pytest.raises(RuntimeError, match="exploded"):
            record_video(env, failing_policy, 6, tmp_path / name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["open.yaml"]
