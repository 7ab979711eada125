"""Two simple policies for views and videos: a goal seeker on the route, and smoothed noise.

``Policy`` is what the viewer and the video recorder drive: ``policy(obs, env) -> commands``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from compass.sim.env import NavVecEnv

Obs = dict[str, torch.Tensor]
"""A batch of observations by name, as ``NavVecEnv.step`` returns them."""
Policy = Callable[[Obs, NavVecEnv], torch.Tensor]
"""``policy(obs, env) -> (N, 3)`` commands (vx, vy, wz)."""


def _route_targets(obs: Obs) -> tuple[torch.Tensor, torch.Tensor]:
    """Robot-frame aim point (end of the first segment) and goal (end of the last one)."""
    route, mask = obs["route"], obs["route_mask"]
    rows = torch.arange(route.shape[0])
    last = (mask.sum(dim=1) - 1).clamp_min(0)
    goal = route[rows, last, 2:4] * mask.any(dim=1, keepdim=True)
    return route[:, 0, 2:4], goal


def scripted_policy(obs: Obs, env: NavVecEnv) -> torch.Tensor:
    """Goal seeker on the robot-frame route: turn toward it, drive, slow down, stop.

    Forward speed falls off with heading error (zero beyond 60 degrees) and near the goal,
    where the profile leaves room for the embodiment's lag and delay. For robots that can
    fall, braking and turning at speed stay within half their fall thresholds.
    """
    lim, loco, dt = env.embodiment.limits, env.embodiment.locomotion, env.cfg.dt
    aim, goal = _route_targets(obs)
    dist = torch.linalg.norm(goal, dim=1)
    heading_error = torch.atan2(aim[:, 1], aim[:, 0])
    measured_vx = obs["speed"][:, 0]
    response = loco.lag_tau + (loco.command_delay_steps + 1) * dt

    room = (dist - 0.3 * env.cfg.success_radius).clamp_min(0.0)
    decel = 0.5 * min(loco.accel_limit, loco.max_brake_decel)
    speed = torch.minimum(torch.sqrt(2 * decel * room), room / (response + 0.5))
    alignment = ((torch.cos(heading_error) - 0.5) / 0.5).clamp(0.0, 1.0)
    arrived = dist < 0.6 * env.cfg.success_radius
    vx = torch.where(arrived, 0.0, speed * alignment).clamp(max=lim.vx_max)
    wz = torch.where(arrived, 0.0, heading_error / (response + 0.2))
    wz = wz.clamp(-lim.wz_max, lim.wz_max)
    if loco.can_fall:
        turn_cap = 0.5 * loco.max_centripetal / torch.maximum(measured_vx.abs(), vx).clamp_min(1e-3)
        wz = torch.maximum(torch.minimum(wz, turn_cap), -turn_cap)
        vx = torch.maximum(vx, measured_vx - 0.5 * loco.max_brake_decel * max(loco.lag_tau, dt))
    vx = vx.clamp(lim.vx_min, lim.vx_max)
    return torch.stack([vx, torch.zeros_like(vx), wz], dim=1)


def random_policy(obs: Obs, env: NavVecEnv, generator: torch.Generator) -> torch.Tensor:
    """Smoothed random commands: each step moves 20% of the way to a uniform draw."""
    lim = env.embodiment.limits
    low = torch.tensor([lim.vx_min, -lim.vy_max, -lim.wz_max])
    high = torch.tensor([lim.vx_max, lim.vy_max, lim.wz_max])
    draw = low + (high - low) * torch.rand(obs["prev_action"].shape, generator=generator)
    command = 0.8 * obs["prev_action"] + 0.2 * draw
    return torch.maximum(torch.minimum(command, high), low)
