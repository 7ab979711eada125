"""``compass.runtime.navigator``: the ONNX Runtime ``Navigator``'s contract on a robot.

Every input is checked; garbage stops the robot with a reason and never raises.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from compass.runtime import Navigator, Status


def _valid(t: float = 0.0):
    rgb = np.full((32, 48, 3), 128, dtype=np.uint8)
    return rgb, np.array([0.2, 0.0, 0.1]), np.array([1.0, 1.0, 0.3]), t


def test_navigator_contract(tiny_onnx, tmp_path):
    nav = Navigator(tiny_onnx["specialist"], "h1")
    cmd = nav.step(*_valid(0.0))
    assert cmd.status is Status.NO_GOAL and cmd.is_zero
    nav.set_goal((4.0, 2.0, 0.0))
    cmd = nav.step(*_valid(0.1))
    assert cmd.ok and not cmd.is_zero
    assert nav.embodiment.limits.vx_min <= cmd.vx <= nav.embodiment.limits.vx_max
    assert np.abs(nav.h).sum() > 0
    assert nav.step(*_valid(0.1)).status is Status.INVALID_INPUT  # same stamp again
    assert nav.step(*_valid(0.05)).status is Status.INVALID_INPUT  # out of order
    rgb, speed, pose, _ = _valid()
    assert "NaN" in nav.step(rgb, [np.nan, 0, 0], pose, 0.2).reason
    assert "shape" in nav.step(rgb[:, :10], speed, pose, 0.2).reason
    assert nav.step(rgb.astype(np.float32), speed, pose, 0.2).status is Status.INVALID_INPUT  # 128.0 > 1
    assert nav.step(rgb.astype(np.float32) / 255.0, speed, pose, 0.2).ok
    stale = nav.step(*_valid(5.0))  # 4.8 s gap: the world model's memory is stale
    assert stale.status is Status.STALE and stale.is_zero and np.abs(nav.h).sum() == 0
    assert nav.step(*_valid(5.1)).ok
    nav.set_goal((0.0, 0.0, 1.0))  # a new goal resets the recurrent state
    assert np.abs(nav.h).sum() == 0 and np.abs(nav.prev_action).sum() == 0
    with pytest.raises(ValueError, match="goal"):
        nav.set_goal((np.inf, 0.0, 0.0))
    assert nav.step(*_valid(6.0)).status is Status.NO_GOAL


def test_navigator_clock_and_tolerance(tiny_onnx):
    now = [10.0]
    nav = Navigator(tiny_onnx["base"], "h1", clock=lambda: now[0], max_age_s=0.3, goal_tolerance=0.5)
    nav.set_goal((3.0, 0.0, 0.0))
    assert nav.step(*_valid(9.9)).ok
    now[0] = 11.0
    old = nav.step(*_valid(10.0))
    assert old.status is Status.STALE and "old" in old.reason
    rgb, speed, _, _ = _valid()
    gap = nav.step(rgb, speed, np.array([2.8, 0.1, 0.0]), 10.9)  # 1 s after the last accepted step
    assert gap.status is Status.STALE and "since the previous step" in gap.reason
    near = nav.step(rgb, speed, np.array([2.8, 0.1, 0.0]), 10.95)
    assert near.status is Status.GOAL_REACHED and near.is_zero


def test_navigator_construction_errors(tiny_onnx, tmp_path):
    with pytest.raises(FileNotFoundError):
        Navigator(tmp_path / "none.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="cannot load"):
        Navigator(junk)
    with pytest.raises(ValueError, match="exported for 'h1'"):
        Navigator(tiny_onnx["specialist"], "g1")
    assert Navigator(tiny_onnx["base"], "spot").embodiment.name == "spot"  # the base tiny_runs on any robot


def test_runtime_needs_no_pytorch(tiny_onnx):
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["torch"] = None  # any import of torch now fails
        import numpy as np
        from compass.runtime import Navigator
        nav = Navigator({str(tiny_onnx["generalist"])!r}, "h1")
        nav.set_goal((3.0, 1.0, 0.0))
        cmd = nav.step(np.zeros((32, 48, 3), np.uint8), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        assert cmd.ok, cmd
        print("ok", cmd.vx)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("ok")


GARBAGE = st.one_of(
    st.none(),
    st.text(max_size=5),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5).filter(lambda v: len(v) != 3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.complex_numbers(),
)
BAD_FLOAT = st.sampled_from([math.nan, math.inf, -math.inf, 1e6, -1e9])
BAD_VECTOR = st.one_of(
    GARBAGE,
    st.lists(st.floats(-1, 1), min_size=0, max_size=2),
    st.lists(st.floats(-1, 1), min_size=4, max_size=6),
    st.tuples(BAD_FLOAT, st.floats(-1, 1), st.floats(-1, 1)),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), BAD_FLOAT),
    hnp.arrays(np.float64, st.sampled_from([(3, 1), (1, 3), (2,), (0,)]), elements=st.floats(-1, 1)),
)
BAD_IMAGE = st.one_of(
    GARBAGE,
    hnp.arrays(np.uint8, st.sampled_from([(48, 32, 3), (32, 48), (32, 48, 4), (1, 32, 48, 3), (0,)])),
    hnp.arrays(st.sampled_from([np.int32, np.int64, np.bool_, np.uint16]), (32, 48, 3)),
    hnp.arrays(np.float32, (32, 48, 3), elements=st.sampled_from([math.nan, math.inf, -0.5, 2.0, 255.0])),
)
BAD_STAMP = st.one_of(
    st.none(),
    st.text(max_size=3),
    st.booleans(),
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.floats(-1e6, 1.0),  # not after the previous step's stamp (1.0)
    st.complex_numbers(),
    st.lists(st.floats(), max_size=2),
)


@pytest.fixture(scope="module")
def fuzz_nav(tiny_onnx):
    return Navigator(tiny_onnx["generalist"], "h1")


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["rgb", "speed", "pose", "stamp"]), data=st.data())
def test_fuzz_navigator_never_raises_and_never_moves_on_garbage(fuzz_nav, which, data):
    nav = fuzz_nav
    nav.set_goal((3.0, -1.0, 0.5))
    assert nav.step(*_valid(1.0)).ok  # a good step first, so the robot was moving
    rgb, speed, pose, _ = _valid()
    stamp = 1.1
    if which == "rgb":
        rgb = data.draw(BAD_IMAGE)
    elif which == "speed":
        speed = data.draw(BAD_VECTOR)
    elif which == "pose":
        pose = data.draw(BAD_VECTOR)
    else:
        stamp = data.draw(BAD_STAMP)
    cmd = nav.step(rgb, speed, pose, stamp)
    assert cmd.is_zero and not cmd.ok and cmd.reason
    assert cmd.status in (Status.INVALID_INPUT, Status.STALE)
    assert np.abs(nav.prev_action).sum() == 0  # the stop is what the model sees as the last command


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rgb=hnp.arrays(np.uint8, (32, 48, 3)),
    speed=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    pose=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10)),
    dt=st.floats(0.01, 0.5),
)
def test_fuzz_valid_inputs_give_commands_within_limits(fuzz_nav, rgb, speed, pose, dt):
    nav = fuzz_nav
    nav.set_goal((3.0, -1.0, 0.5))
    first = nav.step(rgb, speed, pose, 0.0)
    second = nav.step(rgb, speed, pose, dt)
    lim = nav.embodiment.limits
    for cmd in (first, second):
        assert cmd.ok, cmd.reason
        assert lim.vx_min - 1e-6 <= cmd.vx <= lim.vx_max + 1e-6
        assert abs(cmd.vy) <= lim.vy_max + 1e-6 and abs(cmd.wz) <= lim.wz_max + 1e-6


def test_navigator_refuses_a_stamp_far_in_the_future_without_making_it_the_reference(tiny_onnx):
    nav = Navigator(tiny_onnx["specialist"], "h1")
    nav.set_goal((4.0, 2.0, 0.0))
    rgb, speed, pose, _ = _valid()
    assert nav.step(rgb, speed, pose, 0.1).ok
    glitch = nav.step(rgb, speed, pose, 0.2e9)  # nanoseconds sent as seconds
    assert glitch.status is Status.INVALID_INPUT and glitch.is_zero and "max_jump_s" in glitch.reason
    assert nav.step(rgb, speed, pose, 0.2).ok  # the next good stamp tiny_runs: no reset() needed
    # a real pause: the first stamp after it is refused, the one that follows confirms it
    assert nav.step(rgb, speed, pose, 300.0).status is Status.INVALID_INPUT
    assert nav.step(rgb, speed, pose, 300.1).status is Status.STALE  # state reset, new reference
    assert nav.step(rgb, speed, pose, 300.2).ok
