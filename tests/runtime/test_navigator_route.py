"""``Navigator.set_route``: a global planner's path fed to the model as the simulator does.

The model here is a hand-built ONNX graph (no training): it echoes the ``route`` it is fed
as its next ``h`` (S * 4 values) and ``route_mask`` as its next ``z`` (S values), so after
a ``step`` the Navigator's state shows exactly what the model saw.
"""

from __future__ import annotations

import json
import math

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper

from compass.eval.play import NavigatorPolicy
from compass.runtime import Navigator, Status
from compass.runtime.navigator import straight_route
from compass.sim import route as sim_route
from tests.conftest import make_env, write_scene

SEGMENTS, IMAGE = 10, (16, 24)
ACTION = (0.3, 0.0, 0.1)


@pytest.fixture(scope="module")
def echo_model(tmp_path_factory):
    """A base-kind export whose ``h_out`` is the route and ``z_out`` the route mask."""
    s = SEGMENTS
    inputs = [
        helper.make_tensor_value_info("route", TensorProto.FLOAT, ["B", s, 4]),
        helper.make_tensor_value_info("route_mask", TensorProto.BOOL, ["B", s]),
    ]
    outputs = [
        helper.make_tensor_value_info("action", TensorProto.FLOAT, ["B", 3]),
        helper.make_tensor_value_info("h_out", TensorProto.FLOAT, ["B", 4 * s]),
        helper.make_tensor_value_info("z_out", TensorProto.FLOAT, ["B", s]),
    ]
    nodes = [
        helper.make_node(
            "Constant", [], ["flat"], value=helper.make_tensor("f", TensorProto.INT64, [2], [-1, 4 * s])
        ),
        helper.make_node("Reshape", ["route", "flat"], ["h_out"]),
        helper.make_node("Cast", ["route_mask"], ["z_out"], to=TensorProto.FLOAT),
        helper.make_node(
            "Constant", [], ["action"], value=helper.make_tensor("a", TensorProto.FLOAT, [1, 3], ACTION)
        ),
    ]
    graph = helper.make_graph(nodes, "echo_route", inputs, outputs)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    meta = {
        "format": "compass-nav/onnx-1",
        "kind": "base",
        "embodiment": "carter",
        "image": list(IMAGE),
        "deter_dim": 4 * s,
        "stoch_dim": s,
        "route_segments": s,
        "segment_length_m": 1.0,
        "control_hz": 10.0,
    }
    helper.set_model_props(model, {"compass": json.dumps(meta)})
    onnx.checker.check_model(model)
    path = tmp_path_factory.mktemp("echo") / "echo.onnx"
    onnx.save(model, str(path))
    return path


@pytest.fixture
def wall_scene(tmp_path):
    """A wall between start and goal with gaps only at its ends (``tests.conftest.WALL``)."""
    return write_scene(tmp_path / "wall.yaml", [{"center": [6.0, 6.0, 1.0], "size": [0.2, 8.0, 2.0]}])


RGB = np.zeros((*IMAGE, 3), dtype=np.uint8)
START, GOAL = [4.5, 6.0, -math.pi / 2], [7.5, 6.0, 0.0]  # facing the detour (it starts down -y)


def _fed(nav: Navigator) -> tuple[np.ndarray, np.ndarray]:
    """The route and mask the echo model was fed on the last step."""
    return nav.h.reshape(SEGMENTS, 4), nav.z.reshape(SEGMENTS) > 0.5


def test_navigator_route_equals_the_simulators_segments(echo_model, wall_scene):
    env = make_env(wall_scene, render=False, route="planned")
    assert env.planner is not None
    nav = Navigator(echo_model, "carter")
    obs = env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    nav.set_goal(GOAL)
    sent, replans, furthest = None, 0, 0
    commands = [(0.8, 0.0, 0.0)] * 5 + [(0.6, 0.0, 0.3)] * 4 + [(0.8, 0.0, -0.3)] * 5
    for k, command in enumerate(commands):
        if k == 6:  # push the robot off its path: the simulator replans
            env.pose[0, 0] -= 1.0
            obs = env.observe()
        path = env.planner.paths[0]
        assert path is not None
        if path is not sent:
            replans += sent is not None
            nav.set_route(path)
            sent = path
        pose = env.pose[0].numpy()
        route, mask = nav.route_inputs(pose)
        assert nav.progress == int(env.planner.progress[0])
        furthest = max(furthest, nav.progress)
        np.testing.assert_allclose(route, obs["route"][0].numpy(), atol=1e-5)
        np.testing.assert_array_equal(mask, obs["route_mask"][0].numpy())
        obs, *_ = env.step(torch.tensor([command]))
    assert replans >= 1
    assert furthest > 0
    # the route leaves the straight line: it goes around the wall
    assert not np.allclose(route, straight_route(pose, np.array(GOAL), SEGMENTS, 1.0)[0], atol=0.1)
    env.close()


def test_navigator_policy_feeds_the_simulators_route(echo_model, wall_scene):
    """``compass play``'s ``NavigatorPolicy`` sends planner paths; the model sees ``obs["route"]``."""
    env = make_env(wall_scene, route="planned")  # renders the 16 x 24 images the model takes
    policy = NavigatorPolicy(env, echo_model)
    obs = env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    policy.reset(torch.ones(1, dtype=torch.bool))
    paths: list[np.ndarray] = []
    for k in range(8):
        if k == 3:  # off its path: a replan
            env.pose[0, 0] -= 1.0
            obs = env.observe()
        if k == 5:  # a new goal mid-episode: set_goal drops the route, the policy resends it
            obs = env.place([0], env.pose[:1].clone(), torch.tensor([[7.5, 3.0, 0.0]]), instance=0)
        command = policy.act(obs)
        last = policy.last[0]
        assert last is not None and last.ok, last
        route, mask = _fed(policy.navigators[0])
        np.testing.assert_allclose(route, obs["route"][0].numpy(), atol=1e-5)
        np.testing.assert_array_equal(mask, obs["route_mask"][0].numpy())
        sent = policy.sent_paths[0]
        assert sent is not None and sent is env.planner.paths[0]
        if not paths or sent is not paths[-1]:
            paths.append(sent)
        obs, *_ = env.step(command)
    assert len(paths) >= 3  # the first plan, a replan, the new goal's plan
    env.close()


def test_without_a_route_the_model_sees_the_straight_line(echo_model):
    nav = Navigator(echo_model, "carter")
    pose, goal = np.array([1.0, 2.0, 0.4]), np.array([4.5, -1.0, 0.0])
    nav.set_goal(goal)
    assert nav.step(RGB, (0.0, 0.0, 0.0), pose, 0.0).ok
    expected = sim_route.straight_route(pose, goal, SEGMENTS, 1.0)
    for got, want in zip(_fed(nav), expected, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-6)
    # a route, then clear_route: back to the straight line
    nav.set_route([[1.0, 2.0], [1.0, 6.0], [4.5, 6.0], [4.5, -1.0]])
    assert nav.step(RGB, (0.0, 0.0, 0.0), pose, 0.1).ok
    assert not np.allclose(_fed(nav)[0], expected[0], atol=0.1)
    nav.clear_route()
    assert nav.step(RGB, (0.0, 0.0, 0.0), pose, 0.2).ok
    np.testing.assert_allclose(_fed(nav)[0], expected[0], atol=1e-6)
    # a new goal drops the route; (K, 3) poses are accepted (yaw ignored)
    nav.set_route(np.array([[1.0, 2.0, 0.0], [1.0, 6.0, 1.0], [4.5, 6.0, 2.0]]))
    assert nav.path is not None and nav.path.shape == (3, 2)
    nav.set_goal(goal)
    assert nav.path is None
    assert nav.step(RGB, (0.0, 0.0, 0.0), pose, 0.0).ok
    np.testing.assert_allclose(_fed(nav)[0], expected[0], atol=1e-6)


@pytest.mark.parametrize(
    ("route", "words"),
    [
        ([[0.0, 0.0], [np.nan, 1.0]], "NaN"),
        ([], "no poses"),
        (np.zeros((0, 2)), "no poses"),
        (np.zeros((3, 4)), "shape"),
        ([1.0, 2.0], "shape"),
        ("0 0 1 1", "str"),
        (None, "NoneType"),
        ([[0.0, 0.0], [1.0]], "sequence"),
        ([[0.0, 0.0], [2e4, 0.0]], "out of range"),
    ],
)
def test_bad_routes_stop_the_robot_until_a_valid_one(echo_model, route, words):
    nav = Navigator(echo_model, "carter")
    nav.set_goal((3.0, 0.0, 0.0))
    nav.set_route([[0.0, 0.0], [1.0, 1.0], [3.0, 0.0]])
    assert nav.step(RGB, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0).ok
    with pytest.raises(ValueError, match="route") as err:
        nav.set_route(route)
    message = str(err.value)
    assert words in message and "\n" not in message
    assert nav.path is None
    for t in (0.1, 0.2):
        cmd = nav.step(RGB, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), t)
        assert cmd.status is Status.INVALID_INPUT and cmd.is_zero and not cmd.ok
        assert "route" in cmd.reason and words in cmd.reason
    assert np.abs(nav.prev_action).sum() == 0
    nav.set_route([(0.0, 0.0), (3.0, 0.0)])
    cmd = nav.step(RGB, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3)
    assert cmd.ok and np.allclose(cmd.as_array(), ACTION)
    # a new goal also clears the rejected route
    with pytest.raises(ValueError):
        nav.set_route(route)
    nav.set_goal((3.0, 0.0, 0.0))
    assert nav.step(RGB, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.4).ok


def test_the_simulators_batched_straight_route_equals_the_runtimes(open_scene):
    """The env's straight route (the shared rule on a torch batch) equals the runtime's (NumPy, one robot).

    One formula on two libraries, whose float32 cos and sin may differ in the last bit.
    """
    env = make_env(open_scene, n=1)
    g = np.random.default_rng(3)
    pose = np.concatenate([g.uniform(0, 12, (64, 2)), g.uniform(-math.pi, math.pi, (64, 1))], 1)
    goal = np.concatenate([g.uniform(0, 12, (64, 2)), np.zeros((64, 1))], 1)
    goal[0, :2] = pose[0, :2]  # at the goal: an empty route
    goal[1, :2] = pose[1, :2] + [30.0, 0.0]  # farther than the route reaches
    route, mask = env.straight_route(
        torch.tensor(pose, dtype=torch.float32), torch.tensor(goal, dtype=torch.float32)
    )
    for i in range(len(pose)):
        want_route, want_mask = sim_route.straight_route(
            pose[i].astype(np.float32),
            goal[i].astype(np.float32),
            env.cfg.route_segments,
            env.cfg.segment_length,
        )
        np.testing.assert_array_equal(mask[i].numpy(), want_mask)
        np.testing.assert_allclose(route[i].numpy(), want_route, atol=1e-5)
    assert not mask[0].any() and mask[1].all()
    env.close()


def test_the_straight_route_ends_once_the_robot_passes_the_goal_in_the_simulator_and_the_runtime(
    echo_model, open_scene
):
    """A map route empties at its path's end; the straight route empties where the robot passes
    the goal (``passed_end``) and stays empty coming back, in ``NavVecEnv`` and ``Navigator`` alike."""
    env = make_env(open_scene, render=False, route="straight")
    nav = Navigator(echo_model, "carter")
    start, goal = [2.0, 6.0, 0.0], [6.0, 6.0, 0.0]
    env.place([0], torch.tensor([start]), torch.tensor([goal]), instance=0)
    nav.set_goal(goal)
    xs = [2.0, 4.0, 5.8, 6.1, 6.4, 5.9, 5.7]  # up to the goal, 0.1 and 0.4 m past it, back before it
    masks = []
    for k, x in enumerate(xs):
        pose = [x, 6.2, math.pi if k >= 5 else 0.0]  # 0.2 m beside the line; turned round on the way back
        env.pose[0] = torch.tensor(pose)
        sim_mask = env.observe()["route_mask"][0].numpy()
        assert nav.step(RGB, (0.0, 0.0, 0.0), np.array(pose), 0.1 * k).ok
        np.testing.assert_array_equal(_fed(nav)[1], sim_mask)
        masks.append(bool(sim_mask.any()))
    assert masks == [True, True, True, False, False, False, False]
    # a new goal starts a new line from where the robot is
    nav.set_goal((6.0, 9.0, 0.0))
    assert nav.step(RGB, (0.0, 0.0, 0.0), np.array([5.7, 6.2, 0.0]), 1.0).ok
    assert _fed(nav)[1].any()
    env.goal[0] = torch.tensor([6.0, 9.0, 0.0])
    assert env.observe()["route_mask"][0].any()
    # far beside the goal, past its line, the route still leads to it
    env.place([0], torch.tensor([start]), torch.tensor([goal]), instance=0)
    env.pose[0] = torch.tensor([6.5, 8.0, 0.0])
    assert env.observe()["route_mask"][0].any()
