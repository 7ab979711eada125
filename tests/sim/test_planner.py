"""``compass.sim.planner.RoutePlanner`` on hand-made occupancy grids, and height-aware routes.

The grids are 4 x 4 m rooms of 0.1 m cells (origin (0, 0)) with a one-cell border wall; a
start and goal at cell centres on row 10 (y = 1.05) are 2 m apart.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from compass.sim.occupancy import OccupancyMap, signed_distance
from compass.sim.planner import RoutePlanner
from tests.conftest import make_env, write_scene

RES = 0.1
START, GOAL = np.array([1.05, 1.05, 0.0]), np.array([3.05, 1.05, 0.0])
INFLATION = 0.2


def _room(wall: bool = False, sealed_goal: bool = False) -> OccupancyMap:
    """The 40 x 40-cell room; ``wall``: x 1.9-2.1 from the floor up to y = 3.0 (a 0.9 m gap above
    it, below the top border at y = 3.9); ``sealed_goal``: a closed 1.1 m box round ``GOAL``."""
    occ = np.zeros((40, 40), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    if wall:
        occ[:30, 19:21] = True
    if sealed_goal:
        occ[5:16, 25:36] = True
        occ[7:14, 27:34] = False
    return OccupancyMap(occ, signed_distance(occ, RES), (0.0, 0.0), RES)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def test_an_open_room_gives_the_straight_line_cut_into_route_segments():
    planner = RoutePlanner(1, INFLATION)
    planner.set_maps([_room()])
    path = planner.plan(0, START, GOAL, instance=0)
    # 20 cells along row 10, both ends included: 21 points 0.1 m apart on y = 1.05
    assert path.shape == (21, 2) and _length(path) == pytest.approx(2.0)
    np.testing.assert_allclose(path[:, 1], 1.05)
    np.testing.assert_allclose(path[:, 0], 1.05 + 0.1 * np.arange(21))
    assert planner.plans == 1 and planner.plan_failures == 0 and not planner.failed[0]
    # facing +x: two 1 m segments straight ahead, the other eight masked out
    route, mask = planner.route(START[None], segments=10, seg_length=1.0)
    assert mask[0].tolist() == [True, True] + [False] * 8
    np.testing.assert_allclose(route[0, :2], [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 2.0, 0.0]], atol=1e-6)
    assert not route[0, 2:].any()


def test_the_path_goes_round_a_wall_through_the_middle_of_the_gap():
    planner = RoutePlanner(2, INFLATION)
    planner.set_maps([_room(), _room(wall=True)])
    planner.plan(0, START, GOAL, instance=0)
    path = planner.plan(1, START, GOAL, instance=1)  # env 1 plans on instance 1's map
    assert _length(planner.paths[0]) == pytest.approx(2.0)  # env 0's open room is untouched
    omap = _room(wall=True)
    assert float(omap.distance(path).min()) >= INFLATION  # never within the inflation of a wall
    # over the wall's end: the costs rise towards obstacles, so the cheapest way is the gap's
    # middle line, y = (3.0 + 3.9) / 2 = 3.45
    assert float(path[:, 1].max()) == pytest.approx(3.45, abs=RES)
    # no shorter than the two straight legs via the gap's middle above the wall, (2.0, 3.45):
    # 2 * sqrt(0.95^2 + 2.4^2) = 5.16 m; within 20 % of that (it keeps off the wall's side too)
    assert 5.16 <= _length(path) <= 5.16 * 1.2
    np.testing.assert_allclose(path[[0, -1]], [START[:2], GOAL[:2]])


def test_no_path_falls_back_to_the_straight_line_and_sets_failed():
    planner = RoutePlanner(1, INFLATION)
    planner.set_maps([_room(sealed_goal=True)])
    path = planner.plan(0, np.array([1.05, 2.55, 0.0]), GOAL, instance=0)
    np.testing.assert_allclose(path, [[1.05, 2.55], GOAL[:2]])
    assert planner.failed[0] and planner.plan_failures == 1 and planner.plans == 1
    # a path given from elsewhere, or a plan that succeeds, clears the flag
    planner.set_path(0, np.array([[1.05, 2.55], [1.05, 1.05]]))
    assert not planner.failed[0]
    planner.plan(0, GOAL, GOAL + [0.0, 0.1, 0.0], instance=0)  # inside the box: reachable
    assert not planner.failed[0] and planner.plan_failures == 1 and planner.plans == 2


def test_update_replans_for_a_new_episode_a_new_goal_or_a_robot_off_its_path():
    planner = RoutePlanner(1, INFLATION, replan_deviation=0.6)
    planner.set_maps([_room()])
    instance = np.array([0])

    def update(x: float, y: float, goal: np.ndarray = GOAL, fresh: bool = False) -> list[int]:
        return planner.update(np.array([[x, y, 0.0]]), goal[None], instance, np.array([fresh]))

    assert update(*START[:2], fresh=True) == [0] and planner.plans == 1
    first = planner.paths[0]
    # along the path: no new plan; progress is the nearest point, 1.55 = 1.05 + 5 * 0.1
    assert update(1.55, 1.05) == [] and planner.progress[0] == 5 and planner.paths[0] is first
    # backwards (0.3 m, within the deviation): progress never moves back
    assert update(1.25, 1.05) == [] and planner.progress[0] == 5
    # 0.95 m beside the path's rest: strayed, a new path from where the robot is
    assert update(2.05, 2.0) == [0] and planner.plans == 2 and planner.progress[0] == 0
    np.testing.assert_allclose(planner.paths[0][0], [2.05, 2.0])
    # a new goal, and a fresh episode with the same goal, both plan again
    other = np.array([1.05, 3.05, 0.0])
    assert update(2.05, 2.0, goal=other) == [0] and planner.plans == 3
    np.testing.assert_allclose(planner.paths[0][-1], other[:2])
    # the same goal in float32 (2e-8 m off) is not a new goal; 1 mm off is
    assert update(2.05, 2.0, goal=other.astype(np.float32)) == [] and planner.plans == 3
    assert planner.needs_plan(0, other + [0.0, 1e-3, 0.0], fresh=False)
    assert update(2.05, 2.0, goal=other, fresh=True) == [0] and planner.plans == 4
    # new maps forget every path
    planner.set_maps([_room()])
    assert planner.paths == [None] and planner.needs_plan(0, other, fresh=False)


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
