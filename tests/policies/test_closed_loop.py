"""``compass.policies.closed_loop``: trained models behind the reset/act policy interface."""

from __future__ import annotations

from compass.eval.evaluate import evaluate_scene
from compass.policies.closed_loop import BasePolicy
from compass.policies.loading import load_base_policy
from tests.conftest import TINY_CAMERA


def test_base_policy_runs_in_closed_loop(tiny_base_run, open_scene):
    model = load_base_policy(tiny_base_run)
    res, records = evaluate_scene(
        lambda env: BasePolicy(model, env.num_envs),
        "h1",
        open_scene,
        trials=3,
        num_envs=3,
        camera=TINY_CAMERA,
        pool_size=1,
        show_progress=False,
    )
    # every trial ends in exactly one way, and the rates are the trials' shares
    outcomes = [(r["success"], r["collision"], r["fall"], r["timeout"]) for r in records]
    assert len(outcomes) == 3 and all(sum(o) == 1 for o in outcomes), outcomes
    assert res.fall_rate == sum(r["fall"] for r in records) / 3
    assert abs(res.sr + res.collision_rate + res.fall_rate + res.timeout_rate - 1.0) < 1e-9
    assert all(r["travel_time"] > 0 for r in records)
