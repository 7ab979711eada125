"""A collision check between the policy and the gait: Nav2's collision detection, on the costmap.

Nav2 robots do not send a controller's command to the base unchecked: regulated pure
pursuit's ``use_collision_detection`` projects the command ahead on the costmap and stops
the robot short of a predicted collision, and the ``collision_monitor`` node slows or
stops it from the robot's own sensors. ``check_commands`` (``SimCfg.collision_check``) is
that layer here. Each step it rolls the robot's own velocity response
(``LocomotionModel.rollout``: delay, lag and acceleration limits, without noise) forward for
``horizon`` control steps under the command, on what the route is planned on (on the
default task the costmap: the building's map plus what the depth camera and the proximity
ring sensed). A command whose rollout covers more occupied cells than the robot does now,
or whose braking or turning demand exceeds ``FALL_MARGIN`` of a fall limit, is replaced by the first safe one
of: half its speed, turning in place either way, backing up slowly, a quarter of its speed,
turning in place slowly either way, braking along its arc as hard as the gait allows
without a fall. With none safe, the robot brakes. The teacher's own filter
(``Teacher.safety_filter``) is the same loop, ``first_safe``, with a simpler robot model.

It sees only what the planner believes, so an object not sensed yet, a misplaced one the
camera has not cleared, and the gait's tracking noise still cause collisions.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import torch

from compass.sim.locomotion import LocomotionModel, integrate_pose

Collides = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(poses (K, 3), rows (K,)) -> (K,) whether the footprints at those poses hit what row believes."""

BACKUP_SPEED = 0.2
"""m/s of the backing-up fallback."""
TURN_RATE = 0.8
"""rad/s of the turn-in-place fallbacks."""
SLOW_TURN_RATE = 0.3
"""rad/s of the slow turn-in-place fallbacks (a smaller sweep within the horizon, for tight spots)."""
FALL_MARGIN = 0.85
"""Share of each fall limit a checked rollout may use: the rest is kept for the gait's tracking
noise, which the noise-free rollout does not see (without it G1's specialist, at 8 % noise,
fell on 9 % of its office trials behind the check; with it 2 %). The braking fallback uses
0.8 of the braking limit (``LocomotionModel.safe_speed_drop``), so it stays safe."""

Plan = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""A candidate: (the rows' velocities (K, 3) at a step, the rows (K,)) -> the commands (K, 3) given then."""

Rollout = Callable[[Plan, int, torch.Tensor], Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]]
"""(plan, steps, rows) -> (command, velocity (K, 3), fell (K,)) each step (``LocomotionModel.rollout``)."""


def _held(command: torch.Tensor) -> Plan:
    """The plan that gives ``command`` (N, 3) at every step."""
    return lambda _velocity, rows: command[rows]


def candidates(command: torch.Tensor, speed_drop: float | None) -> list[Plan]:
    """The command (N, 3), then the fallbacks, in order of preference.

    Half its speed; turning in place either way; backing up slowly. With ``speed_drop``
    (m/s), for the tight spots where those sweep too far within the horizon, then a quarter
    of its speed and turning in place slowly either way, and last braking along its arc as
    hard as the gait allows without a fall (``speed_drop`` m/s less each step), which is
    also what a row gets when nothing is safe. Without it (the teacher's own filter), the
    first five, and a stop when nothing is safe.
    """
    v, w = command[:, 0:1], command[:, 2:3]
    zero = torch.zeros_like(v)
    turn = torch.where(w.abs() > 0.05, w.sign(), torch.ones_like(w))
    held = [
        command,
        torch.cat([0.5 * v, command[:, 1:2], w], 1),
        torch.cat([zero, zero, TURN_RATE * turn], 1),
        torch.cat([zero, zero, -TURN_RATE * turn], 1),
        torch.cat([zero - BACKUP_SPEED, zero, zero], 1),
    ]
    if speed_drop is not None:
        held += [
            torch.cat([0.25 * v, command[:, 1:2], w], 1),
            torch.cat([zero, zero, SLOW_TURN_RATE * turn], 1),
            torch.cat([zero, zero, -SLOW_TURN_RATE * turn], 1),
        ]
    plans: list[Plan] = [_held(c) for c in held]
    if speed_drop is None:
        return plans
    curvature = torch.where(v.abs() > 0.05, w / v.abs().clamp_min(0.05), zero)

    def brake(velocity: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        speed = velocity[:, 0:1]
        vx = torch.sign(speed) * (speed.abs() - speed_drop).clamp_min(0.0)
        return torch.cat([vx, torch.zeros_like(vx), curvature[rows] * vx.abs()], 1)

    return [*plans, brake]


def first_safe(
    rollout: Rollout,
    pose: torch.Tensor,
    plans: list[Plan],
    collides: Collides,
    horizon: int,
    substeps: int,
    dt: float,
    fallback: int | None,
    rows: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(commands (K, 3), replaced (K,) bool): each row's first plan whose rollout is safe.

    Safe: no collision on what the row believes and no fall within ``horizon`` steps. A row
    with no safe plan gets the first command of plan ``fallback`` (None: a stop). The first
    step is checked at the simulator's ``substeps``, the rest once a step. Every row rolls
    out the first plan; the rows it leaves unsafe roll out all the others in one batch.
    ``rows`` (K,): check only these of the N poses (default: all), in their order.
    """
    every = torch.arange(pose.shape[0]) if rows is None else rows
    hit, first = _rollout_hits(rollout, pose, plans[0], every, collides, horizon, substeps, dt)
    chosen = torch.where(hit[:, None], torch.zeros_like(first), first)
    where_open = torch.nonzero(hit).flatten()  # positions in ``every``
    m, rest = where_open.numel(), plans[1:]
    if m == 0 or not rest:
        return chosen, hit
    k = len(rest)

    def batch(velocity: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
        return torch.cat(
            [plan(velocity[j * m : (j + 1) * m], ids[j * m : (j + 1) * m]) for j, plan in enumerate(rest)]
        )

    ids = every[where_open].repeat(k)  # plan j + 1 on the block j * m ... (j + 1) * m
    hits, firsts = _rollout_hits(rollout, pose, batch, ids, collides, horizon, substeps, dt)
    safe = ~hits.view(k, m)
    firsts = firsts.view(k, m, 3)
    found = safe.any(dim=0)
    pick = safe.to(torch.uint8).argmax(dim=0)  # the first safe plan of each open row
    columns = torch.arange(m)
    chosen[where_open[found]] = firsts[pick[found], columns[found]]
    if fallback == 0:
        chosen[where_open[~found]] = first[where_open[~found]]
    elif fallback is not None:
        chosen[where_open[~found]] = firsts[fallback - 1, columns[~found]]
    return chosen, hit


def _rollout_hits(
    rollout: Rollout,
    pose: torch.Tensor,
    plan: Plan,
    rows: torch.Tensor,
    collides: Collides,
    horizon: int,
    substeps: int,
    dt: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(hit (K,), first command (K, 3)) of ``plan``'s rollout for ``rows`` (repeats allowed).

    The poses of the whole rollout are looked up in one ``collides`` call.
    """
    p = pose[rows]
    hit = torch.zeros(rows.numel(), dtype=torch.bool)
    first: torch.Tensor | None = None
    poses = []
    for step, (given, velocity, fell) in enumerate(rollout(plan, horizon, rows)):
        first = given if first is None else first
        hit |= fell
        parts = substeps if step == 0 else 1
        for _ in range(parts):
            p = integrate_pose(p, velocity, dt / parts)
            poses.append(p)
    assert first is not None
    hit |= collides(torch.cat(poses), rows.repeat(len(poses))).view(len(poses), -1).any(dim=0)
    return hit, first


PROGRESS_RADIUS_M = 0.5
"""``Recovery``: how far a robot must move (Nav2's progress checker, ``required_movement_radius``)..."""
PROGRESS_WINDOW_S = 5.0
"""... within this long, or it backs up. Nav2's ``movement_time_allowance`` is 10 s; the benchmark's
episodes last 25.6 s. The failure probe's ``stalled`` uses the same two numbers
(``compass.eval.failures``)."""
RECOVERY_BACKUP_STEPS = 10
"""Control steps of the backing-up recovery, at ``BACKUP_SPEED`` (1 s: 0.2 m), behind the check."""


class Recovery:
    """Nav2's progress checker and BackUp recovery behaviour, per env (``SimCfg.recovery``).

    A robot that has not moved ``PROGRESS_RADIUS_M`` from where it was within
    ``PROGRESS_WINDOW_S`` is stuck (a policy asking for what the collision check refuses, at
    a wall or a door's edge): for ``RECOVERY_BACKUP_STEPS`` its command is to back up slowly,
    then the policy drives again and a fresh window starts. The commands still pass the
    collision check, so backing up into something is refused as any command is.
    """

    def __init__(self, num_envs: int, dt: float):
        self.window = max(1, int(round(PROGRESS_WINDOW_S / dt)))
        self.anchor = torch.zeros(num_envs, 2)
        """Where each robot was when its window started."""
        self.since = torch.zeros(num_envs, dtype=torch.long)
        """The episode step its window started at."""
        self.left = torch.zeros(num_envs, dtype=torch.long)
        """Control steps of backing up still to come."""
        self.count = torch.zeros(num_envs, dtype=torch.long)
        """Recoveries in each env's episode so far."""
        self.backup = torch.tensor([-BACKUP_SPEED, 0.0, 0.0])

    def commands(
        self, command: torch.Tensor, pose: torch.Tensor, step: torch.Tensor, active: torch.Tensor
    ) -> torch.Tensor:
        """The commands (N, 3) to give: ``command``, or backing up for a robot that is stuck.

        ``pose`` (N, 3) and ``step`` (N,) (steps of its episode so far: 0 starts one) before
        this control step; ``active`` (N,) bool: the envs that move (not parked).
        """
        fresh = step == 0
        self.left[fresh] = 0
        self.count[fresh] = 0
        moved = fresh | (torch.linalg.norm(pose[:, :2] - self.anchor, dim=1) >= PROGRESS_RADIUS_M)
        stuck = active & ~moved & (self.left == 0) & (step - self.since >= self.window)
        self.left[stuck] = RECOVERY_BACKUP_STEPS
        self.count[stuck] += 1
        again = moved | stuck  # a fresh window: from here, or once the backing up is over
        self.anchor[again] = pose[again, :2]
        self.since[again] = step[again] + torch.where(stuck[again], RECOVERY_BACKUP_STEPS, 0)
        backing = active & (self.left > 0)
        out = command.clone()
        out[backing] = self.backup
        self.left[backing] -= 1
        return out


def check_commands(
    loco: LocomotionModel,
    pose: torch.Tensor,
    command: torch.Tensor,
    collides: Collides,
    horizon: int,
    substeps: int,
    rows: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """``SimCfg.collision_check``: ``first_safe`` on the robot's own response, braking as the last resort.

    ``command`` (N, 3) for all N poses; ``rows``: check only these (the outputs are theirs).
    """
    plans = candidates(command, loco.safe_speed_drop)

    def rollout(plan: Plan, steps: int, ids: torch.Tensor):
        return loco.rollout(plan, steps, ids, fall_margin=FALL_MARGIN)

    return first_safe(rollout, pose, plans, collides, horizon, substeps, loco.dt, len(plans) - 1, rows)
