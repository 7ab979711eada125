from __future__ import annotations

import math

import numpy as np
import torch

from compass.sim.camera import world_rays, world_rays_reference
from compass.sim.semantics import SemanticClass
from compass.sim.simcfg import CameraCfg
from tests.conftest import make_env, write_scene


def _wall_scene(tmp_path, cls="wall", x=6.0):
    return write_scene(
        tmp_path / "wall.yaml",
        [{"center": [x, 6.0, 1.5], "size": [0.2, 11.0, 3.0], "class": cls}],
    )


def test_wall_at_known_distance_gives_that_depth(tmp_path):
    env = make_env(_wall_scene(tmp_path), camera=CameraCfg(height=32, width=48))
    obs = env.place([0], torch.tensor([[1.0, 6.0, 0.0]]), torch.tensor([[3.0, 6.0, 0.0]]), instance=0)
    depth = obs["depth"][0].numpy()
    # camera 0.10 m ahead of the base; the wall's face is at x = 5.9
    expected = 5.9 - (1.0 + env.embodiment.camera.forward)
    centre = depth[14:18, 20:28]
    assert np.allclose(centre, expected, atol=0.02), centre
    # z-depth of a flat wall facing the camera is the same across the image row at camera height
    row = depth[16, :]
    assert np.allclose(row, expected, atol=0.03)
    assert obs["semantics"][0, 16, 24] == SemanticClass.WALL
    # the lower half sees the floor at a known distance: ray at pixel row i hits z=0
    cam = CameraCfg(height=32, width=48)
    i = 31
    z_dir = -((i + 0.5) - cam.height / 2) / cam.focal
    floor_depth = env.embodiment.camera.height / -z_dir
    assert obs["semantics"][0, i, 24] == SemanticClass.FLOOR
    assert abs(depth[i, 24] - floor_depth) < 0.02


def test_box_of_known_class_gives_that_label(tmp_path):
    env = make_env(_wall_scene(tmp_path, cls="person_cart", x=4.0))
    obs = env.place([0], torch.tensor([[1.0, 6.0, 0.0]]), torch.tensor([[2.5, 6.0, 0.0]]), instance=0)
    assert obs["semantics"][0, 8, 12] == SemanticClass.PERSON_CART
    # turning 180 degrees looks at the enclosing wall instead
    obs = env.place([0], torch.tensor([[1.0, 6.0, math.pi]]), torch.tensor([[2.5, 6.0, 0.0]]), instance=0)
    assert obs["semantics"][0, 8, 12] == SemanticClass.WALL
    assert abs(float(obs["depth"][0, 8, 12]) - (1.0 - 0.1)) < 0.05


def test_image_types_and_ranges(open_scene):
    env = make_env(open_scene, n=2)
    obs, _ = env.reset()
    assert obs["rgb"].dtype == torch.uint8 and obs["rgb"].shape == (2, 16, 24, 3)
    assert obs["depth"].dtype == torch.float32
    assert float(obs["depth"].min()) >= 0.1 and float(obs["depth"].max()) <= 20.0
    assert obs["semantics"].dtype == torch.uint8 and int(obs["semantics"].max()) < len(SemanticClass)


def test_compiled_kernels_match_numpy_reference(tmp_path):
    env = make_env(_wall_scene(tmp_path), n=3, camera=CameraCfg(height=24, width=32))
    env.reset()
    pos, yaw, pitch = env.camera_poses()
    o1, d1 = world_rays(env._cam_rays, pos, yaw, pitch)
    o2, d2 = world_rays_reference(env._cam_rays, pos, yaw, pitch)
    assert np.allclose(o1, o2) and np.allclose(d1, d2, atol=1e-5)
    assert env.engine is not None
    hits = env.engine.cast(o1, d1, 20.0)
    rgb, depth, label = env.shader.shade(hits, o1, d1, env.appearance, 24 * 32)
    env_index = np.repeat(np.arange(3), 24 * 32)
    rgb2, depth2, label2 = env.shader.shade_reference(hits, o1, d1, env.appearance, env_index)
    assert np.array_equal(label, label2)
    assert np.allclose(depth, depth2)
    assert np.abs(rgb.astype(int) - rgb2.astype(int)).max() <= 2
