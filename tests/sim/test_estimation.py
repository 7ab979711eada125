"""``compass.sim.estimation``: the fields a robot file leaves out, and the online estimate's embedding."""

from __future__ import annotations

import numpy as np
import pytest

from compass.sim.bodies import FEATURES
from compass.sim.estimation import ESTIMATED, HISTORY, OnlineEstimate, check_fields, unstated

NO_LOCOMOTION = """\
name: cart
kind: wheeled
height: 0.6
footprint: {shape: box, length: 0.6, width: 0.45}
camera: {height: 0.5, forward: 0.1, pitch_deg: 5}
limits: {vx_max: 1.2, vy_max: 0.0, wz_max: 1.2}
"""


def test_unstated_names_the_fields_a_robot_file_leaves_out(tmp_path):
    path = tmp_path / "cart.yaml"
    path.write_text(NO_LOCOMOTION)
    assert unstated(path) == ("lag_tau", "accel_limit", "command_delay_steps", "tracking_noise")
    path.write_text(NO_LOCOMOTION + "locomotion: {lag_tau: 0.2, tracking_noise: 0.03}\n")
    assert unstated(str(path)) == ("accel_limit", "command_delay_steps")
    assert unstated("h1") == ()  # the shipped robots state every field
    with pytest.raises(ValueError, match="cannot estimate height"):
        check_fields(["lag_tau", "height"])


def test_the_online_embedding_is_the_declared_one_until_a_full_window_is_read():
    declared = np.linspace(0.0, 1.0, len(FEATURES), dtype=np.float32)
    online = OnlineEstimate(declared, ["lag_tau", "tracking_noise"], num=3)
    lag, noise = FEATURES.index("lag_tau"), FEATURES.index("tracking_noise")
    for step in range(HISTORY - 1):
        ready = online.push(np.full((2, 3), step, np.float32), np.zeros((2, 3)), np.array([0, 2]))
        assert len(ready) == 0
    np.testing.assert_array_equal(online.embedding(), np.stack([declared] * 3))
    ready = online.push(np.ones((2, 3)), np.full((2, 3), 2.0), np.array([0, 2]))
    assert ready.tolist() == [0, 2]
    window = online.windows(ready)
    assert window.shape == (2, HISTORY, 6)
    assert window[0, 0, 0] == 0.0 and window[0, -1, 0] == 1.0 and window[0, -1, 3] == 2.0  # oldest first
    readings = np.zeros((2, len(ESTIMATED)))
    readings[:, ESTIMATED.index("lag_tau")] = [0.2, 0.8]
    readings[:, ESTIMATED.index("vx_max")] = 0.5  # not a field to estimate: stays declared
    online.add(readings, ready)
    readings[:, ESTIMATED.index("lag_tau")] = [0.4, 1.7]  # clipped to the embedding's [0, 1]
    online.add(readings, ready)
    emb = online.embedding()
    assert emb[0, lag] == pytest.approx(0.3) and emb[2, lag] == pytest.approx(0.9)
    assert emb[0, noise] == 0.0  # the mean reading of tracking noise, 0 here
    np.testing.assert_array_equal(emb[1], declared)  # env 1 never pushed
    others = [i for i in range(len(FEATURES)) if i not in (lag, noise)]
    np.testing.assert_array_equal(emb[:, others], np.stack([declared] * 3)[:, others])
    online.restart(np.array([True, False, False]))
    assert len(online.push(np.ones((1, 3)), np.ones((1, 3)), np.array([0]))) == 0  # the window restarts
    assert online.embedding()[0, lag] == pytest.approx(0.3)  # the readings stay: the body is the same


def test_nothing_to_estimate_keeps_the_declared_embedding():
    declared = np.full(len(FEATURES), 0.5, np.float32)
    online = OnlineEstimate(declared, [])
    for _ in range(HISTORY + 2):
        assert len(online.push(np.ones((1, 3)), np.ones((1, 3)))) == 0
    np.testing.assert_array_equal(online.embedding()[0], declared)
    with pytest.raises(ValueError, match="16 features"):
        OnlineEstimate(np.zeros(3), ["lag_tau"])
