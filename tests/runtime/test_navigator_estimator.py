"""``Navigator(..., estimator=...)``: a generalist's embedding from the body estimator, as in the evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from compass.runtime import Navigator, Status
from compass.sim.bodies import FEATURES
from compass.sim.estimation import ESTIMATED, HISTORY, OnlineEstimate
from compass.train.body_estimator import save_estimator, train_estimator
from compass.train.config import EstimatorCfg


@pytest.fixture(scope="module")
def estimator(tmp_path_factory):
    cfg = EstimatorCfg(bodies=6, drives=4, steps=20, hidden=(32,))
    model = train_estimator(cfg)
    return model, save_estimator(model, cfg, tmp_path_factory.mktemp("est") / "est")


def test_navigator_fills_the_estimated_fields_in_as_the_evaluation_does(tiny_onnx, estimator):
    model, folder = estimator
    nav = Navigator(tiny_onnx["generalist"], "h1", estimator=folder / "estimator.onnx", estimate=["lag_tau"])
    mirror = OnlineEstimate(nav.info.embedding, ["lag_tau"])  # what GeneralistPolicy keeps per env
    nav.set_goal((4.0, 1.0, 0.0))
    rgb = np.full((32, 48, 3), 128, dtype=np.uint8)
    sent = np.zeros((1, 3), np.float32)
    for i in range(HISTORY + 5):
        speed = np.array([0.02 * i, 0.0, 0.01 * (i % 3)], np.float32)
        cmd = nav.step(rgb, speed, np.array([0.05 * i, 0.0, 0.0]), 0.1 * i)
        assert cmd.status is Status.OK
        ready = mirror.push(sent, speed[None])
        if len(ready):
            with torch.no_grad():
                mirror.add(model(torch.from_numpy(mirror.windows(ready))).numpy(), ready)
        sent = nav.last_action.copy()
        if i == HISTORY - 2:
            assert nav.estimated == {}  # not 3 s yet: the declared embedding
    np.testing.assert_allclose(nav.online.embedding(), mirror.embedding(), atol=1e-5)
    lag = FEATURES.index("lag_tau")
    others = [j for j in range(len(FEATURES)) if j != lag]
    np.testing.assert_array_equal(nav.online.embedding()[0, others], np.asarray(nav.info.embedding)[others])
    assert set(nav.estimated) == {"lag_tau"} and 0.0 <= nav.estimated["lag_tau"] <= 0.6
    nav.set_goal((0.0, 3.0, 0.0))  # a new goal keeps the window (the robot drove on)
    assert nav.online.filled[0] >= HISTORY
    assert nav.step(rgb, np.zeros(3), np.zeros(3), 10.0).ok  # the first step after a goal has no gap check
    assert nav.step(rgb, np.zeros(3), np.zeros(3), 16.0).status is Status.STALE
    assert nav.online.filled[0] == 0 and "lag_tau" in nav.estimated  # the window restarts, readings stay


def test_navigator_refuses_an_estimator_it_cannot_use(tiny_onnx, estimator, tmp_path):
    _, folder = estimator
    with pytest.raises(ValueError, match="only a physical-embedding generalist"):
        Navigator(tiny_onnx["specialist"], "h1", estimator=folder / "estimator.onnx")
    with pytest.raises(FileNotFoundError, match="compass train estimator"):
        Navigator(tiny_onnx["generalist"], "h1", estimator=tmp_path / "none.onnx")
    with pytest.raises(ValueError, match="not a body estimator"):
        Navigator(tiny_onnx["generalist"], "h1", estimator=tiny_onnx["base"])
    with pytest.raises(ValueError, match="cannot estimate"):
        Navigator(tiny_onnx["generalist"], "h1", estimator=folder / "estimator.onnx", estimate=["height"])
    nav = Navigator(tiny_onnx["generalist"], "h1", estimator=folder / "estimator.onnx")
    assert nav.online is not None and nav.online.fields == ()  # h1 states every field: nothing to estimate
    assert set(ESTIMATED) >= set(nav.online.fields)
