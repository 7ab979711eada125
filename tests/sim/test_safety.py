"""The collision check (``SimCfg.collision_check``, ``compass.sim.safety``)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from compass.sim import safety
from compass.sim.embodiments import get_embodiment
from compass.sim.locomotion import LocomotionModel
from compass.sim.simcfg import SimCfg
from tests.conftest import make_env

FORWARD = torch.tensor([[1.0, 0.0, 0.0]])
START, GOAL = [5.2, 6.0, 0.0], [8.0, 6.0, 0.0]  # facing WALL (x = 5.9 to 6.1) at full speed ahead


def test_rollout_is_the_models_own_response_and_changes_nothing():
    emb = get_embodiment("h1")
    emb = dataclasses.replace(emb, locomotion=dataclasses.replace(emb.locomotion, tracking_noise=0.0))
    m = LocomotionModel(emb, 2, 0.1, torch.Generator().manual_seed(0))
    m.reset(torch.arange(2))
    m.step(torch.tensor([[0.8, 0.0, 0.3], [0.2, 0.0, -0.5]]))  # a command already queued (H1's delay)
    before = (m.velocity.clone(), m.queue.clone())
    command = torch.tensor([[0.0, 0.0, 1.0]])
    predicted = [
        (v.clone(), f.clone()) for _, v, f in m.rollout(lambda _v, _rows: command, 6, torch.tensor([1]))
    ]
    assert torch.equal(m.velocity, before[0]) and torch.equal(m.queue, before[1])
    for velocity, fell in predicted:
        stepped, stepped_fell = m.step(torch.cat([torch.zeros(1, 3), command]))
        assert torch.allclose(velocity[0], stepped[1], atol=1e-6)
        assert bool(fell[0]) == bool(stepped_fell[1])
    assert not torch.allclose(predicted[0][0], command)  # the lag acts


def test_the_check_keeps_a_margin_from_the_fall_limits_for_the_tracking_noise():
    """G1 walking at 0.9 of the speed it can stop from: turning in place would not make it fall

    in the noise-free rollout, but is within ``FALL_MARGIN`` of the limit, so the check brakes instead."""
    m = LocomotionModel(get_embodiment("g1"), 1, 0.1, torch.Generator().manual_seed(0))
    p = m.params
    v = 0.9 * p.max_brake_decel * max(p.lag_tau, m.dt)
    m.velocity[:] = torch.tensor([v, 0.0, 0.0])
    m.queue[:] = torch.tensor([v, 0.0, 0.0])  # walking straight on, steadily
    turn = torch.tensor([[0.0, 0.0, 0.8]])
    assert not m.fall_demand(turn)[0] and m.fall_demand(turn, margin=safety.FALL_MARGIN)[0]
    free = lambda pose, _rows: torch.zeros(pose.shape[0], dtype=torch.bool)  # noqa: E731
    chosen, replaced = safety.check_commands(m, torch.zeros(1, 3), turn, free, 10, 2)
    assert replaced[0] and chosen[0, 0] > 0.0  # still moving on, braking along its arc
    assert not m.fall_demand(chosen)[0]
    easy = torch.tensor([[0.5 * v, 0.0, 0.0]])  # a cut the gait takes with room to spare
    chosen, replaced = safety.check_commands(m, torch.zeros(1, 3), easy, free, 10, 2)
    assert not replaced[0] and torch.equal(chosen, easy)


def _drive(env, steps: int, clear_costmap: bool = False) -> tuple[bool, int]:
    """Forward at full speed from START; (collided, commands replaced)."""
    env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    collided = False
    for _ in range(steps):
        if clear_costmap:
            env.planner.costmap.grids[:] = False
        _, _, term, _, info = env.step(FORWARD)
        collided |= bool(info["collision"][0])
        if term[0]:
            break
    return collided, int(env.checks_replaced[0])


@pytest.mark.parametrize("route", ["replanned", "planned", "oracle", "straight"])
@pytest.mark.parametrize("robot", ["h1", "g1"])
def test_the_check_keeps_a_robot_off_a_wall_it_knows_without_a_fall(wall_scene, robot, route):
    assert _drive(make_env(wall_scene, robot, route=route), 20)[0]  # unchecked, it walks into the wall
    env = make_env(wall_scene, robot, route=route, collision_check=True)
    env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    fell = replaced = 0
    for _ in range(30):
        _, _, term, _, info = env.step(FORWARD)
        assert not info["collision"][0]
        fell += int(info["fall"][0])
        replaced = int(env.checks_replaced[0])
        if term[0]:
            break
    assert fell == 0 and replaced > 0


def test_the_check_replaced_term_charges_each_refused_command(wall_scene):
    weights = {"progress": 10.0, "check_replaced": -2.0}
    env = make_env(wall_scene, "h1", collision_check=True, reward_weights=weights)
    env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    charged = 0.0
    for _ in range(30):
        before = int(env.checks_replaced[0])
        _, _, term, _, info = env.step(FORWARD)
        refused = int(env.checks_replaced[0]) - before
        assert float(info["reward_terms"]["check_replaced"][0]) == -2.0 * refused
        charged += float(info["reward_terms"]["check_replaced"][0])
        if term[0]:
            break
    assert charged == -2.0 * int(env.checks_replaced[0]) < 0  # the wall made it refuse some
    with pytest.raises(ValueError, match="check_replaced' needs collision_check"):
        SimCfg(reward_weights=weights)


def test_recovery_backs_a_stuck_robot_up_for_its_steps_then_waits_a_fresh_window():
    rec = safety.Recovery(2, 0.1)
    forward = torch.tensor([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    pose = torch.zeros(2, 3)
    active = torch.tensor([True, True])
    backing = []
    for step in range(2 * rec.window + safety.RECOVERY_BACKUP_STEPS + 1):
        pose[1, 0] = 0.1 * step  # env 1 keeps moving, env 0 stands still
        out = rec.commands(forward, pose, torch.tensor([step, step]), active)
        backing.append(bool(out[0, 0] < 0))
        assert torch.equal(out[1], forward[1])
    first = backing.index(True)
    assert first == rec.window  # stuck once a whole window passed without 0.5 m
    assert backing[first : first + safety.RECOVERY_BACKUP_STEPS] == [True] * safety.RECOVERY_BACKUP_STEPS
    assert not any(backing[first + safety.RECOVERY_BACKUP_STEPS : -1]) and backing[-1]  # then a fresh window
    assert rec.count.tolist() == [2, 0]
    rec.commands(forward, pose, torch.tensor([0, 0]), active)  # a new episode forgets it
    assert rec.count.tolist() == [0, 0] and int(rec.left[0]) == 0


def test_recovery_backs_a_robot_off_the_wall_it_stands_at(wall_scene):
    """A policy steering at the goal through the wall stalls there; the recovery backs it off."""
    env = make_env(wall_scene, "h1", collision_check=True, recovery=True)
    env.place([0], torch.tensor([START]), torch.tensor([GOAL]), instance=0)
    xs = []
    for _ in range(80):
        x, y, yaw = env.pose[0].tolist()
        turn = math.atan2(GOAL[1] - y, GOAL[0] - x) - yaw
        _, _, term, _, info = env.step(
            torch.tensor([[1.0, 0.0, 2.0 * math.atan2(math.sin(turn), math.cos(turn))]])
        )
        assert not info["collision"][0] and not term[0]
        xs.append(float(env.pose[0, 0]))
    assert int(env.recovery.count[0]) == 1
    stalled = max(xs[:50])
    assert stalled - min(xs[50:70]) > 0.1  # it backed away from where it stalled, then came back
    assert max(xs[70:]) > stalled - 0.05
    with pytest.raises(ValueError, match="recovery needs collision_check"):
        SimCfg(recovery=True)


def test_the_check_reads_only_the_costmap(wall_scene):
    env = make_env(wall_scene, "h1", collision_check=True)
    collided, replaced = _drive(env, 20, clear_costmap=True)  # it believes nothing is there
    assert collided and replaced == 0


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"check_horizon": 0}, "check_horizon must be an integer >= 1"),
        ({"check_horizon": 2.5}, "check_horizon must be an integer >= 1"),
    ],
)
def test_bad_check_settings_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        SimCfg(**fields)


def test_a_robot_touching_a_marked_cell_may_still_drive_off_it(open_scene):
    env = make_env(open_scene, "h1", collision_check=True)
    env.place([0], torch.tensor([[6.0, 6.0, 0.0]]), torch.tensor([[9.0, 6.0, 0.0]]), instance=0)
    _, row, col, _ = env.pool.footprint_cells(env.pose, env.instance)
    back = int(col[0].argmin())  # the footprint point furthest back
    env.planner.costmap.grids[0, row[0, back], col[0, back]] = True
    assert env.collides(env.pose, env.instance, env.planner.costmap.grids)[0]  # it believes it touches
    commands, replaced = env.check_commands(torch.tensor([[0.5, 0.0, 0.0]]))
    assert not replaced[0] and torch.equal(commands, torch.tensor([[0.5, 0.0, 0.0]]))
    commands, replaced = env.check_commands(torch.tensor([[-0.5, 0.0, 0.0]]))  # backing further onto it
    assert replaced[0]
