"""``compass.eval.play``: the exported model driving the simulator through ``NavigatorPolicy``."""

from __future__ import annotations

import pytest
import torch

from compass.eval.evaluate import evaluate_scene
from compass.eval.play import NavigatorPolicy
from compass.policies.closed_loop import policy_factory
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import SimCfg
from tests.conftest import TINY_CAMERA


def _env(embodiment="h1", n=2, seed=3):
    cfg = SimCfg(
        num_envs=n,
        embodiment=embodiment,
        scene="warehouse_multi_rack",
        pool_size=1,
        camera=TINY_CAMERA,
        seed=seed,
        final_observation=False,
    )
    return NavVecEnv(cfg)


@pytest.mark.parametrize("kind", ["base", "specialist", "generalist"])
def test_onnx_runtime_matches_pytorch_in_closed_loop(tiny_runs, tiny_onnx, kind):
    """50 steps driven by the ONNX Navigator; the PyTorch policy sees the same observations."""
    env = _env()
    _, factory = policy_factory(str(tiny_runs[kind]))
    reference, runtime = factory(env), NavigatorPolicy(env, tiny_onnx[kind])
    obs, _ = env.reset()
    everyone = torch.ones(env.num_envs, dtype=torch.bool)
    reference.reset(everyone)
    runtime.reset(everyone)
    worst = 0.0
    for _ in range(50):
        command = runtime.act(obs)
        assert all(c is not None and c.ok for c in runtime.last)
        with torch.no_grad():
            expected = env.loco.clip(reference.act(obs))
        worst = max(worst, float((command - expected).abs().max()))
        obs, _, term, trunc, _ = env.step(command)
        done = term | trunc
        if done.any():
            reference.reset(done)
            runtime.reset(done)
    env.close()
    assert worst <= 1e-4


def test_play_matches_eval_of_the_pytorch_policy(tiny_runs, tiny_onnx):
    _, factory = policy_factory(str(tiny_runs["specialist"]))
    kwargs = dict(trials=6, num_envs=3, seed=1000, camera=TINY_CAMERA, pool_size=1, show_progress=False)
    torch_res, torch_trials = evaluate_scene(factory, "h1", "office", **kwargs)
    onnx_res, onnx_trials = evaluate_scene(
        lambda env: NavigatorPolicy(env, tiny_onnx["specialist"]), "h1", "office", **kwargs
    )
    # trial by trial the same outcome (success, collision, fall or time-out), but for at most one
    # that float rounding tips over; the report's rates follow
    outcome = ("success", "collision", "fall", "timeout")
    differing = sum(
        [a[k] for k in outcome] != [b[k] for k in outcome]
        for a, b in zip(torch_trials, onnx_trials, strict=True)
    )
    assert differing <= 1
    assert abs(onnx_res.sr - torch_res.sr) <= 1 / 6 + 1e-9
