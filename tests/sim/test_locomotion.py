from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from compass.sim.embodiments import get_embodiment
from compass.sim.locomotion import LocomotionModel, integrate_pose


def _model(name: str, **overrides) -> LocomotionModel:
    emb = get_embodiment(name)
    loco = dataclasses.replace(emb.locomotion, tracking_noise=0.0, **overrides)
    emb = dataclasses.replace(emb, locomotion=loco)
    m = LocomotionModel(emb, 1, 0.1, torch.Generator().manual_seed(0))
    m.reset(torch.arange(1))
    return m


@pytest.mark.parametrize("name", ["h1", "g1", "spot", "digit"])
def test_step_command_settles_with_configured_lag(name):
    m = _model(name, accel_limit=100.0, ang_accel_limit=100.0)
    p = m.params
    cmd = torch.tensor([[0.4, 0.0, 0.0]])
    speeds = [float(m.step(cmd)[0][0, 0]) for _ in range(40)]
    delay = p.command_delay_steps
    alpha = 1 - math.exp(-0.1 / p.lag_tau)
    for k in (2, 5, 10):
        expected = 0.4 * (1 - (1 - alpha) ** (k + 1 - delay))
        assert abs(speeds[k] - expected) < 1e-4, (k, speeds[k], expected)
    assert abs(speeds[-1] - 0.4) < 1e-3
    # time to 63 % of the step is about the lag (plus the delay)
    k63 = next(i for i, v in enumerate(speeds) if v >= 0.632 * 0.4)
    assert abs((k63 + 1 - delay) * 0.1 - p.lag_tau) <= 0.1


def test_acceleration_limit_caps_velocity_change():
    m = _model("h1", lag_tau=0.0, command_delay_steps=0)
    v, _ = m.step(torch.tensor([[1.0, 0.0, 0.0]]))
    assert abs(float(v[0, 0]) - m.params.accel_limit * 0.1) < 1e-6


def test_too_hard_stop_makes_humanoid_fall_and_gentle_stop_does_not():
    for name in ("h1", "g1", "digit"):
        m = _model(name)
        cruise = torch.tensor([[m.embodiment.limits.vx_max, 0.0, 0.0]])
        for _ in range(40):
            _, fell = m.step(cruise)
            assert not fell.any()
        fell_any = False
        for _ in range(4):
            _, fell = m.step(torch.zeros(1, 3))
            fell_any |= bool(fell[0])
        assert fell_any, name
        # the same robot decelerating in small steps stays up
        m = _model(name)
        for _ in range(40):
            m.step(cruise)
        v = float(m.velocity[0, 0])
        for _ in range(60):
            v = max(0.0, v - 0.05)
            _, fell = m.step(torch.tensor([[v, 0.0, 0.0]]))
            assert not fell.any(), name


def test_turning_at_speed_makes_h1_fall_but_carter_never_falls():
    h1 = _model("h1")
    for _ in range(40):
        h1.step(torch.tensor([[1.0, 0.0, 0.0]]))
    fell_any = False
    for _ in range(1 + h1.params.command_delay_steps):
        _, fell = h1.step(torch.tensor([[1.0, 0.0, 1.0]]))
        fell_any |= bool(fell[0])
    assert fell_any
    carter = _model("carter")
    for _ in range(20):
        carter.step(torch.tensor([[2.0, 0.0, 0.0]]))
    _, fell = carter.step(torch.tensor([[-0.5, 0.0, 1.5]]))
    assert not fell.any()


def test_carter_has_no_lateral_motion_and_limits_clip():
    m = _model("carter")
    for _ in range(10):
        v, _ = m.step(torch.tensor([[5.0, 1.0, 9.0]]))
    assert float(v[0, 1]) == 0.0
    assert abs(float(v[0, 0]) - 2.0) < 1e-3 and abs(float(v[0, 2]) - 1.5) < 1e-3


def test_integrate_pose_arc():
    pose = torch.zeros(1, 3)
    for _ in range(200):
        pose = integrate_pose(pose, torch.tensor([[1.0, 0.0, math.pi / 10]]), 0.1)
    # a full circle (pi/10 rad/s for 20 s) brings the robot back
    assert torch.allclose(pose[0, :2], torch.zeros(2), atol=1e-3)


def test_gait_moves_camera_only_when_walking():
    m = _model("h1")
    assert torch.all(m.camera_offset() == 0)
    for _ in range(20):
        m.step(torch.tensor([[0.8, 0.0, 0.0]]))
    offs = []
    for _ in range(10):
        m.step(torch.tensor([[0.8, 0.0, 0.0]]))
        offs.append(m.camera_offset())
    offs_t = torch.cat(offs)
    assert offs_t[:, 1].abs().max() > 0.5 * m.params.sway_amplitude
    assert offs_t[:, 0].max() <= m.params.bob_amplitude + 1e-6
