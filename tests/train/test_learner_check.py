"""The controlled learner test, reduced (``benchmarks/learner_check.py``): residual PPO must learn the bend.

A small base of Carter's teacher demonstrations in the ``bend`` scene (96 episodes, 1000 IL
steps) drives a laggy H1 (circle footprint) into the corner on many of its tasks; 30 PPO iterations on the bend,
with the preset's batch (64 envs x 32 steps), must remove a large share of those failures (about 3 minutes on
one core). Half that batch (32 envs) left the last iterate unstable: from one base, 72 % SR at iteration 40 and
38 % at 60 (docs/experiments.md). A learner that cannot use its inputs, or whose rewards or value targets are
broken, fails this in a few minutes instead of after an hour-long standard run.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from compass import threads

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "learner_check.py"
_spec = importlib.util.spec_from_file_location("learner_check", SCRIPT)
assert _spec is not None and _spec.loader is not None
learner_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(learner_check)


def test_residual_ppo_learns_the_bend_from_a_small_base(tmp_path):
    robot = str(learner_check.circle_h1(tmp_path))  # the footprint the test was measured on
    with threads.fixed(1):  # the same small base alone, in the suite and beside any other file
        base = learner_check.train_small_base(tmp_path / "base", episodes=96, il_steps=1000)
        report = learner_check.run(base, robot, tmp_path / "rl", iterations=30, trials=32, follower=False)
    before, after = report["base"], report["specialist"]
    # the base is in the regime the test is about: it reaches the goal sometimes and collides
    # often (measured on a Zen 5 CPU: 34.4 % SR, 53 % collisions; a base that never succeeds,
    # as seed 2's did, leaves the 0.1-std residual nothing to refine, docs/experiments.md)
    assert 0.15 <= before["sr"] <= 0.6 and before["collision_rate"] >= 0.3, before
    assert after["sr"] >= before["sr"] + 0.2, (before, after)  # measured: 34.4 -> 87.5 %
    assert after["collision_rate"] <= before["collision_rate"] - 0.1, (before, after)  # 53 -> 12.5 %
