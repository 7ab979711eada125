from __future__ import annotations

import dataclasses

import numpy as np
import torch

from compass.sim.embodiments import Footprint, get_embodiment
from compass.sim.occupancy import (
    footprint_collides,
    occupancy_for,
    segment_blocked,
    traversable,
    traversal_radius,
)
from compass.sim.scenes import load_scene_file
from tests.conftest import make_env, write_scene


def _shelf_corridor(tmp_path):
    # a 1.45 m shelf board spanning the room at y = 6 (bottom at 1.45 m, open below)
    return write_scene(
        tmp_path / "shelf.yaml",
        [{"center": [6.0, 6.0, 1.48], "size": [12.0, 1.2, 0.06], "class": "rack"}],
    )


def test_shelf_blocks_h1_but_not_g1_occupancy(tmp_path):
    scene = load_scene_file(_shelf_corridor(tmp_path))
    point = np.array([[6.0, 6.0]])
    assert occupancy_for(scene, get_embodiment("h1")).is_occupied(point)[0]
    assert not occupancy_for(scene, get_embodiment("g1")).is_occupied(point)[0]
    assert not occupancy_for(scene, get_embodiment("carter")).is_occupied(point)[0]


def test_g1_passes_under_shelf_where_h1_collides(tmp_path):
    path = _shelf_corridor(tmp_path)
    outcomes = {}
    for name in ("g1", "h1"):
        env = make_env(path, embodiment=name, render=False)
        # zero-noise, no-fall locomotion so only the geometry differs
        start = torch.tensor([[6.0, 3.0, np.pi / 2]])
        env.place([0], start, torch.tensor([[6.0, 10.0, 0.0]]), instance=0)
        collided = False
        for _ in range(120):
            _, _, term, _, info = env.step(torch.tensor([[0.5, 0.0, 0.0]]))
            if bool(info["collision"][0]):
                collided = True
                break
            if float(env.pose[0, 1]) > 8.0 or bool(term[0]):
                break
        outcomes[name] = (collided, float(env.pose[0, 1]))
    assert outcomes["h1"][0], outcomes
    assert not outcomes["g1"][0] and outcomes["g1"][1] > 8.0, outcomes


def test_box_footprint_collides_where_inscribed_circle_would_not(tmp_path):
    scene = load_scene_file(
        write_scene(tmp_path / "post.yaml", [{"center": [6.0, 6.0, 1.0], "size": [0.1, 0.1, 2.0]}])
    )
    carter = get_embodiment("carter")  # 0.72 x 0.52 box
    omap = occupancy_for(scene, carter)
    # post 0.33 m ahead of the centre: inside the box (half length 0.36), outside the
    # inscribed circle (r 0.26)
    assert footprint_collides(omap, carter, np.array([5.67, 6.0, 0.0]))
    # rotated 90 degrees, the box's half width 0.26 no longer reaches it
    assert not footprint_collides(omap, carter, np.array([5.55, 6.0, np.pi / 2]))
    # a circle robot of radius 0.22 at the same offset is free
    g1 = get_embodiment("g1")
    assert not footprint_collides(occupancy_for(scene, g1), g1, np.array([5.67, 6.0, 0.0]))


def test_sdf_sign_and_value(tmp_path):
    scene = load_scene_file(
        write_scene(tmp_path / "block.yaml", [{"center": [6.0, 6.0, 0.5], "size": [2.0, 2.0, 1.0]}])
    )
    omap = occupancy_for(scene, get_embodiment("g1"))
    assert omap.distance(np.array([[6.0, 6.0]]))[0] < -0.9
    d = omap.distance(np.array([[8.0, 6.0]]))[0]  # 1 m from the block's face
    assert abs(d - 1.0) < 0.06
    free = traversable(omap, get_embodiment("g1"))
    a, b = np.array([[3.0, 6.0], [3.0, 3.0]]), np.array([[9.0, 6.0], [9.0, 3.0]])
    assert segment_blocked(free, omap, a, b).tolist() == [True, False]


def test_collision_terminates_with_penalty(tmp_path):
    path = write_scene(tmp_path / "wall.yaml", [{"center": [6.0, 6.0, 1.0], "size": [0.2, 12, 2]}])
    env = make_env(path, render=False)
    env.place([0], torch.tensor([[4.5, 6.0, 0.0]]), torch.tensor([[4.0, 9.0, 0.0]]), instance=0)
    for _ in range(30):
        _, rew, term, trunc, info = env.step(torch.tensor([[1.0, 0.0, 0.0]]))
        if term[0]:
            break
    assert bool(info["collision"][0]) and bool(term[0]) and not bool(trunc[0])
    w = env.cfg.reward_weights
    assert float(info["reward_terms"]["collision"][0]) == w["collision"]
    assert float(rew[0]) < w["collision"] / 2
    # the robot stops at the wall, not inside it
    assert float(info["final_pose"][0, 0]) < 5.9 - 0.36 + 0.06


def test_a_robot_wider_than_long_plans_with_its_half_width():
    carter, h1, digit = get_embodiment("carter"), get_embodiment("h1"), get_embodiment("digit")
    fp = carter.footprint  # longer than wide: the mean of its radii, as before
    assert traversal_radius(carter) == 0.5 * (fp.inscribed_radius + fp.circumscribed_radius) + 0.05
    assert traversal_radius(digit) == digit.footprint.radius + 0.05
    assert h1.footprint == Footprint("box", length=0.22, width=0.57)
    # the mean of its radii (0.21 m) would route it through a 0.52 m gap; its width is 0.57 m
    assert traversal_radius(h1, margin=0.0) == 0.285
    narrow = dataclasses.replace(h1, footprint=Footprint("box", length=0.57, width=0.22))
    assert traversal_radius(narrow, margin=0.0) < 0.285
