"""``compass.sim.rewards``: each term on a hand-made step, and the env's reward as their weighted sum."""

from __future__ import annotations

import pytest
import torch

from compass.sim.rewards import PROXIMITY_MARGIN, REWARD_TERMS, StepState
from tests.conftest import make_env


def _state() -> StepState:
    return StepState(
        prev_distance=torch.tensor([3.0, 2.0, 1.0]),
        distance=torch.tensor([2.5, 2.2, 0.2]),
        goal_reached=torch.tensor([False, False, True]),
        collision=torch.tensor([False, True, False]),
        fall=torch.tensor([True, False, False]),
        clearance=torch.tensor([1.0, 0.0, PROXIMITY_MARGIN / 2]),
        replaced=torch.tensor([False, True, True]),
    )


def test_each_term_on_a_hand_made_step():
    s = _state()
    expect = {
        "progress": [0.5, -0.2, 0.8],  # moving away is negative progress
        "distance": [2.5, 2.2, 0.2],
        "goal_reached": [0.0, 0.0, 1.0],
        "collision": [0.0, 1.0, 0.0],
        "fall": [1.0, 0.0, 0.0],
        "proximity": [0.0, 1.0, 0.5],  # 0 beyond the margin, 1 at contact, linear between
        "check_replaced": [0.0, 1.0, 1.0],
    }
    assert set(expect) == set(REWARD_TERMS)
    for name, values in expect.items():
        assert REWARD_TERMS[name](s).tolist() == pytest.approx(values), name


def test_the_env_reward_is_the_weighted_sum_of_its_terms_and_each_sum_is_reported(open_scene):
    weights = {"progress": 2.0, "collision": -5.0, "goal_reached": 10.0, "distance": -0.1}
    env = make_env(open_scene, n=2, reward_weights=weights, episode_length=3)
    env.reset()
    total = torch.zeros(2)
    for _ in range(3):
        before = env.distance.clone()
        _, reward, term, trunc, info = env.step(torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.5]]))
        if not (term | trunc).any():  # the ended episodes' distances are reset: check the others
            progress = before - env.distance
            assert reward.tolist() == pytest.approx((2.0 * progress - 0.1 * env.distance).tolist(), abs=1e-5)
        total += reward
    ep = info["episode"]  # every env times out at step 3
    assert ep["env_ids"].tolist() == [0, 1]
    assert ep["return"].tolist() == pytest.approx(total.tolist(), abs=1e-5)
    # each term's weighted sum over the episode is reported, and they add up to the return
    assert ep["reward/collision"].tolist() == [0.0, 0.0]
    parts = sum(ep[f"reward/{k}"] for k in weights)
    assert parts.tolist() == pytest.approx(ep["return"].tolist(), abs=1e-5)
    env.close()
