"""Low-level controller models: what each robot's gait does to a velocity command.

The legged robots' joint-level locomotion policies cannot run here, so this module models
their effect on the (vx, vy, wz) command, batched over envs, as data-driven parameters
(``LocomotionParams``):

1. clip to the embodiment's velocity limits (Carter has no vy);
2. delay by ``command_delay_steps`` control steps;
3. check the fall conditions against the delayed command: a braking demand
   ``|dv| / max(lag, dt)`` above ``max_brake_decel`` while moving, a sideways demand above
   ``max_lateral_accel``, or turning at speed ``|vx * wz| > max_centripetal``;
4. first-order lag towards the command (time constant ``lag_tau``), then acceleration limits;
5. multiplicative tracking noise;
6. gait oscillation (bob, sway, yaw wobble) that moves the camera, at ``gait_frequency``
   scaled by speed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import torch

from compass.sim.embodiments import Embodiment


class LocomotionModel:
    """Batched velocity-response model of one embodiment for ``num_envs`` envs."""

    def __init__(self, embodiment: Embodiment, num_envs: int, dt: float, generator: torch.Generator):
        self.embodiment = embodiment
        self.params = embodiment.locomotion
        self.num_envs = num_envs
        self.dt = dt
        self.generator = generator
        lim = embodiment.limits
        self.cmd_low = torch.tensor([lim.vx_min, -lim.vy_max, -lim.wz_max])
        self.cmd_high = torch.tensor([lim.vx_max, lim.vy_max, lim.wz_max])
        p = self.params
        self.alpha = 1.0 if p.lag_tau <= 0 else 1.0 - math.exp(-dt / p.lag_tau)
        self.max_step = torch.tensor([p.accel_limit * dt] * 2 + [p.ang_accel_limit * dt])
        self.velocity = torch.zeros(num_envs, 3)
        """Actual body-frame velocity (vx, vy, wz)."""
        self.queue = torch.zeros(num_envs, p.command_delay_steps + 1, 3)
        self.phase = torch.zeros(num_envs)

    def reset(self, env_ids: torch.Tensor) -> None:
        """Zero the state of the given envs (robot standing still, gait phase random)."""
        self.velocity[env_ids] = 0.0
        self.queue[env_ids] = 0.0
        phase = torch.rand(len(env_ids), generator=self.generator) * (2 * math.pi)
        self.phase[env_ids] = phase

    def clip(self, command: torch.Tensor) -> torch.Tensor:
        """Clip commands (N, 3) to the velocity limits."""
        return torch.maximum(torch.minimum(command, self.cmd_high), self.cmd_low)

    def fall_demand(
        self, command: torch.Tensor, velocity: torch.Tensor | None = None, margin: float = 1.0
    ) -> torch.Tensor:
        """Which envs fall when ``command`` (N, 3, already delayed) is applied now.

        ``velocity``: the rows' velocity, if not the envs' own (a rollout's). ``margin``
        scales every fall limit (below 1: a prediction that keeps that share of each limit
        in reserve).
        """
        p = self.params
        v = self.velocity if velocity is None else velocity
        if not p.can_fall:
            return torch.zeros(v.shape[0], dtype=torch.bool)
        lag = max(p.lag_tau, self.dt)
        dv = command - v
        moving = v[:, 0].abs() > 0.2
        braking = moving & (dv[:, 0] * torch.sign(v[:, 0]) < 0)
        brake_demand = torch.where(braking, dv[:, 0].abs() / lag, torch.zeros_like(dv[:, 0]))
        lateral_demand = dv[:, 1].abs() / lag
        centripetal = (v[:, 0] * command[:, 2]).abs()
        return (
            (brake_demand > margin * p.max_brake_decel)
            | (lateral_demand > margin * p.max_lateral_accel)
            | (centripetal > margin * p.max_centripetal)
        )

    def step(self, command: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance one control step; returns (actual velocity (N, 3), fell (N,) bool)."""
        command = self.clip(command)
        self.queue = torch.roll(self.queue, shifts=-1, dims=1)
        self.queue[:, -1] = command
        effective = self.queue[:, 0]
        fell = self.fall_demand(effective)
        target = self.velocity + self.alpha * (effective - self.velocity)
        delta = torch.maximum(torch.minimum(target - self.velocity, self.max_step), -self.max_step)
        velocity = self.velocity + delta
        if self.params.tracking_noise > 0:
            noise = torch.randn(self.num_envs, 3, generator=self.generator)
            scale = self.params.tracking_noise * (velocity.abs() + 0.02 * self.cmd_high)
            velocity = velocity + noise * scale
        self.velocity = velocity
        speed_frac = (velocity[:, 0].abs() + velocity[:, 1].abs()) / float(self.cmd_high[0])
        self.phase = self.phase + 2 * math.pi * self.params.gait_frequency * self.dt * speed_frac.clamp(0, 1)
        return velocity, fell

    def rollout(
        self,
        command: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        steps: int,
        rows: torch.Tensor,
        fall_margin: float = 1.0,
    ) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        """The rows' noise-free response to ``command`` ((velocity (K, 3), rows) -> commands (K, 3)).

        Yields (command, velocity (K, 3), fell (K,)) for each of the next ``steps`` control
        steps, the command given at that step from the velocity before it: the commands
        already queued (``command_delay_steps``) act first, then the lag and the acceleration
        limits as in ``step``. The model's own state is not changed. ``fall_margin``: the
        ``fall_demand`` margin of the prediction (1: the gait's own limits).
        """
        queue, velocity = self.queue[rows].clone(), self.velocity[rows].clone()
        for _ in range(steps):
            given = self.clip(command(velocity, rows))
            queue = torch.cat([queue[:, 1:], given[:, None]], dim=1)
            effective = queue[:, 0]
            fell = self.fall_demand(effective, velocity, fall_margin)
            target = velocity + self.alpha * (effective - velocity)
            velocity = velocity + torch.maximum(
                torch.minimum(target - velocity, self.max_step), -self.max_step
            )
            yield given, velocity, fell

    @property
    def safe_speed_drop(self) -> float:
        """The largest cut of forward speed (m/s) in one command that does not make the robot fall."""
        p = self.params
        if not p.can_fall:
            return math.inf
        return 0.8 * p.max_brake_decel * max(p.lag_tau, self.dt)

    def camera_offset(self) -> torch.Tensor:
        """(N, 3) gait-induced camera offset: (up m, left m, yaw rad)."""
        p = self.params
        s = torch.sin(self.phase)
        active = (self.velocity[:, :2].abs().sum(1) > 0.05).float()
        return torch.stack(
            [
                p.bob_amplitude * torch.sin(2 * self.phase).abs() * active,
                p.sway_amplitude * s * active,
                p.yaw_wobble * s * active,
            ],
            dim=1,
        )


def integrate_pose(pose: torch.Tensor, velocity: torch.Tensor, dt: float) -> torch.Tensor:
    """New poses (N, 3) after moving with body-frame ``velocity`` for ``dt`` (midpoint yaw)."""
    yaw_mid = pose[:, 2] + 0.5 * velocity[:, 2] * dt
    c, s = torch.cos(yaw_mid), torch.sin(yaw_mid)
    dx = (c * velocity[:, 0] - s * velocity[:, 1]) * dt
    dy = (s * velocity[:, 0] + c * velocity[:, 1]) * dt
    yaw = torch.atan2(
        torch.sin(pose[:, 2] + velocity[:, 2] * dt), torch.cos(pose[:, 2] + velocity[:, 2] * dt)
    )
    return torch.stack([pose[:, 0] + dx, pose[:, 1] + dy, yaw], dim=1)
