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


def test_a_specialist_records_the_command_it_drives_with_and_its_p_hat(tiny_specialist_run):
    """``act_recorded`` (specialist datasets) gives ``act``'s command; p_hat = [p_t, goal heading]."""
    import torch
    from tensordict import TensorDict

    from compass.policies.closed_loop import SpecialistPolicy
    from compass.policies.compose import compose, residual_input
    from compass.policies.loading import load_specialist
    from tests.conftest import make_env

    spec = load_specialist(tiny_specialist_run)
    env = make_env("office", "h1", n=3, camera=spec.camera)
    obs, _ = env.reset()
    driving, recording = SpecialistPolicy(spec, 3), SpecialistPolicy(spec, 3)
    base = BasePolicy(spec.base, 3)
    for _ in range(3):
        command = driving.act(obs)
        recorded, p_hat, std = recording.act_recorded(obs)
        out = base.step(obs)
        assert torch.equal(recorded, command)
        assert torch.equal(p_hat, residual_input(out.policy_state, obs["goal_heading"]))
        assert p_hat.shape == (3, out.policy_state.shape[1] + 2)  # goal heading as (cos, sin)
        assert std.shape == (3, 3) and bool((std > 0).all())
        spec.actor(TensorDict({"policy": p_hat}, batch_size=[3]), stochastic_output=True)
        assert torch.equal(std, spec.actor.output_std)  # the spread of the actor's sampling
        obs, *_ = env.step(command)
    env.close()
    assert not torch.equal(command, compose(out.action, torch.zeros_like(command), spec.cfg.residual))


def test_the_command_is_base_plus_residual_or_the_residual_alone_from_scratch():
    import torch

    from compass.policies.compose import compose, residual_input

    base, res = torch.tensor([[0.5, 0.0, 0.1]]), torch.tensor([[-0.2, 0.1, 0.3]])
    assert torch.allclose(compose(base, res), torch.tensor([[0.3, 0.1, 0.4]]))
    assert torch.equal(compose(base, res, residual=False), res)
    p = residual_input(torch.ones(2, 4), torch.tensor([[1.0, 0.0], [0.0, -1.0]]))
    assert p.shape == (2, 6) and torch.equal(p[:, 4:], torch.tensor([[1.0, 0.0], [0.0, -1.0]]))


def test_a_sampled_specialist_draws_round_its_mean_with_the_actors_std(tiny_specialist_run):
    """``sampled=True`` adds the actor's Gaussian noise to the mean command, seeded by torch's RNG."""
    import torch

    from compass.policies.closed_loop import SpecialistPolicy
    from compass.policies.loading import load_specialist
    from tests.conftest import make_env

    spec = load_specialist(tiny_specialist_run)
    env = make_env("office", "h1", n=64, camera=spec.camera)
    obs, _ = env.reset()
    mean, std = SpecialistPolicy(spec, 64).act_recorded(obs)[0::2]
    torch.manual_seed(0)
    drawn = SpecialistPolicy(spec, 64, sampled=True).act(obs)
    torch.manual_seed(0)
    again = SpecialistPolicy(spec, 64, sampled=True).act(obs)
    env.close()
    z = (drawn - mean) / std
    assert torch.equal(drawn, again)
    assert not torch.equal(drawn, mean)
    assert abs(float(z.mean())) < 0.3 and 0.8 < float(z.std()) < 1.2  # 192 standard normal draws
