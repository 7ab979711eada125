"""The building's map versus the world: unmapped objects, the teacher's costmap, height-aware routes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from compass.cli import main
from compass.sim.mapping import planner_scene
from compass.sim.scenes import make_scene
from compass.teacher.controller import Teacher
from tests.conftest import make_env, write_scene


def _corridor(tmp_path: Path, obstacle: bool = True) -> str:
    """A 2.4 m wide corridor along x (walls at y = 4.8 and 7.2) with a 0.4 m bin in its middle."""
    boxes = [
        {"center": [6.0, 4.7, 1.0], "size": [12.0, 0.2, 2.0], "class": "wall"},
        {"center": [6.0, 7.3, 1.0], "size": [12.0, 0.2, 2.0], "class": "wall"},
    ]
    if obstacle:
        boxes.append({"center": [6.0, 6.0, 0.3], "size": [0.4, 0.4, 0.6], "class": "low_obstacle"})
    return write_scene(tmp_path / "corridor.yaml", boxes)


def _arrives(env, teacher: Teacher) -> bool:
    """Drive env 0's episode with the teacher: whether it reaches the goal without a collision."""
    for _ in range(env.cfg.episode_length):
        _, _, term, trunc, info = env.step(teacher.act())
        if bool(term[0] | trunc[0]):
            return bool(info["success"][0]) and not bool(info["collision"][0])
    return False


def test_an_unmapped_box_blocks_the_robot_but_is_absent_from_the_planners_grid(tmp_path):
    env = make_env(_corridor(tmp_path), render=False, map_mismatch=1.0)
    inst = env.instances[0]
    assert inst.unmapped.size == 1  # the bin is the scene's only movable object
    box = np.array([[6.0, 6.0]])
    assert inst.omap.is_occupied(box)[0] and not inst.map.is_occupied(box)[0]
    assert bool(env.collides(torch.tensor([[6.0, 6.0, 0.0]]), torch.tensor([0]))[0])
    # the route planned on the map runs straight through the bin; the world blocks it
    env.place([0], torch.tensor([[2.0, 6.0, 0.0]]), torch.tensor([[10.0, 6.0, 0.0]]), instance=0)
    path = env.planner.paths[0]
    assert np.abs(path[:, 1] - 6.0).max() < 0.1
    assert bool(env.map_blocked[0])
    oracle = make_env(_corridor(tmp_path), render=False, map_mismatch=1.0, route="oracle")
    oracle.place([0], torch.tensor([[2.0, 6.0, 0.0]]), torch.tensor([[10.0, 6.0, 0.0]]), instance=0)
    assert np.abs(oracle.planner.paths[0][:, 1] - 6.0).max() > 0.3  # the true map goes round it


def test_the_teacher_detours_round_an_unmapped_box_it_sees(tmp_path):
    env = make_env(_corridor(tmp_path), render=False, map_mismatch=1.0)
    teacher = Teacher(env)
    env.place([0], torch.tensor([[2.0, 6.0, 0.0]]), torch.tensor([[10.0, 6.0, 0.0]]), instance=0)
    teacher.update_plans()
    # the teacher took the env's first plan (A* ran once for it) and planned again only
    # because its camera shows the bin on that path
    assert env.planner.plans == 1 and teacher.planner.plans == teacher.replans[0] == 1
    assert np.abs(teacher.paths[0][:, 1] - 6.0).max() > 0.3
    assert _arrives(env, teacher)
    assert teacher.replans[0] >= 1  # the camera showed the bin on the path


def test_the_teacher_recovers_when_its_map_shows_no_way_through(tmp_path):
    """A map object drawn across the corridor (it stood there once) leaves no path on the map."""
    from compass.sim.occupancy import OccupancyMap, signed_distance

    env = make_env(_corridor(tmp_path, obstacle=False), render=False)
    inst = env.instances[0]
    stale = inst.omap.occupied.copy()
    xy = inst.omap.cell_to_world(*np.indices(stale.shape))
    stale |= (np.abs(xy[..., 0] - 6.0) < 0.3) & (xy[..., 1] > 4.8) & (xy[..., 1] < 7.2)  # across it
    inst.map = OccupancyMap(stale, signed_distance(stale, inst.omap.resolution), inst.omap.origin,
                            inst.omap.resolution)  # fmt: skip
    env.planner.set_maps([inst.map])
    teacher = Teacher(env)
    env.place([0], torch.tensor([[2.0, 6.0, 0.0]]), torch.tensor([[10.0, 6.0, 0.0]]), instance=0)
    teacher.update_plans()
    assert teacher.planner.plan_failures >= 1 and teacher.recovering[0]  # no path on the map
    assert _arrives(env, teacher)  # the camera showed the corridor open; it planned through it


def test_map_mismatch_is_deterministic_by_seed_and_zero_gives_the_true_map():
    def maps(seed: int, mismatch: float) -> list[tuple[np.ndarray, np.ndarray]]:
        scene = make_scene("warehouse_multi_rack", np.random.default_rng(seed))
        mapped, unmapped = planner_scene(scene, mismatch, np.random.default_rng([seed, 1]))
        return [(mapped.centers, unmapped)]

    (c1, u1), (c2, u2) = maps(3, 0.5)[0], maps(3, 0.5)[0]
    assert np.array_equal(c1, c2) and np.array_equal(u1, u2) and u1.size > 0
    (c3, u3) = maps(4, 0.5)[0]
    assert not (c3.shape == c1.shape and np.array_equal(c3, c1))
    scene = make_scene("office", np.random.default_rng(0))
    same, none = planner_scene(scene, 0.0, np.random.default_rng(0))
    assert same is scene and none.size == 0
    env = make_env("office", render=False, map_mismatch=0.0)
    assert all(inst.map is inst.omap and inst.unmapped.size == 0 for inst in env.instances)
    env = make_env("office", render=False, map_mismatch=1.0, seed=5)
    again = make_env("office", render=False, map_mismatch=1.0, seed=5)
    assert np.array_equal(env.instances[0].map.occupied, again.instances[0].map.occupied)
    assert not np.array_equal(env.instances[0].map.occupied, env.instances[0].omap.occupied)


def test_a_g1_route_goes_under_a_shelf_that_an_h1_route_goes_round(tmp_path):
    # a shelf board at 1.45-1.5 m across the room between start and goal, open at its ends
    scene = write_scene(
        tmp_path / "shelf.yaml", [{"center": [6.0, 6.0, 1.475], "size": [0.6, 8.0, 0.05], "class": "rack"}]
    )
    lengths = {}
    for robot in ("g1", "h1"):
        env = make_env(scene, embodiment=robot, render=False)
        env.place([0], torch.tensor([[3.0, 6.0, 0.0]]), torch.tensor([[9.0, 6.0, 0.0]]), instance=0)
        path = env.planner.paths[0]
        lengths[robot] = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert lengths["g1"] < 6.3  # straight under the shelf
    assert lengths["h1"] > 8.0  # round one of its ends


@pytest.mark.parametrize("value", ["1.5", "-0.1", "nan", "lots"])
def test_a_map_mismatch_outside_0_1_is_refused_in_one_line(value, tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["eval", "--policy", "teacher", "--trials", "2", "--map-mismatch", value, "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "map-mismatch" in err[0]
    assert not out.exists()
    with pytest.raises(ValueError, match="map_mismatch"):
        make_env(_corridor(tmp_path), render=False, map_mismatch=1.5)


def test_blocked_share_redraws_tasks_until_their_map_route_is_blocked_or_clear():
    def blocked(share: float | None) -> tuple[float, int]:
        env = make_env(
            "warehouse_multi_rack",
            embodiment="h1",
            n=16,
            render=False,
            pool_size=2,
            seed=2,
            blocked_share=share,
        )
        rates = []
        for _ in range(3):
            env.reset()
            rates.append(float(env.map_blocked.float().mean()))
            # the first route was planned when the task was drawn: observing plans nothing more
            plans = env.planner.plans
            env.observe()
            assert env.planner.plans == plans
            for i in range(env.num_envs):  # the flag is the first route's, as without the share
                inst = env.instances[int(env.instance[i])]
                assert inst.path_blocked(env.planner.paths[i]) == bool(env.map_blocked[i])
        return float(np.mean(rates)), env.planner.plans

    natural, _ = blocked(None)
    assert blocked(0.0)[0] == 0.0
    assert blocked(1.0)[0] > max(0.8, natural + 0.3)


def test_blocked_share_is_refused_outside_0_1_or_without_a_map_route():
    with pytest.raises(ValueError, match="blocked_share"):
        make_env("office", render=False, blocked_share=1.5)
    with pytest.raises(ValueError, match="blocked_share"):
        make_env("office", render=False, blocked_share=0.5, route="straight")
