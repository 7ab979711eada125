"""``compass.train.residual_rl`` and ``residual_env``: residual PPO on a frozen base policy."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from safetensors.torch import load_file
from tensordict import TensorDict

from compass.config import ConfigError
from compass.data.config import SpecialistRecordCfg
from compass.data.specialists import record_specialist
from compass.eval.evaluate import PolicyView, evaluate_scene, sensors_of
from compass.models.generalist import physical_embedding
from compass.models.residual import depth_scan_size
from compass.policies.closed_loop import SpecialistPolicy, loaded_factory
from compass.policies.loading import load, load_base_policy, load_specialist
from compass.policies.runs import latest_checkpoint, read_meta
from compass.policies.steps import build_step
from compass.presets import get_preset
from compass.sim.bodies import sample_bodies, save_body
from compass.sim.embodiments import get_embodiment
from compass.sim.simcfg import SimCfg
from compass.teacher.controller import RouteFollower
from compass.train.config import ResidualPPOCfg
from compass.train.residual_env import ResidualNavEnv
from compass.train.residual_rl import build_models, make_ppo, train_residual
from tests.conftest import TINY_CAMERA, corridor_scene, write_scene


def _env(tiny_base_run, scene, n=4, residual=True, embodiment="h1"):
    base = load_base_policy(tiny_base_run)
    cfg = SimCfg(num_envs=n, scene=scene, embodiment=embodiment, pool_size=1, camera=TINY_CAMERA)
    return ResidualNavEnv(cfg, base, residual=residual), base


def test_composite_equals_base_at_initialisation(tiny_base_run, open_scene):
    env, base = _env(tiny_base_run, open_scene)
    cfg = ResidualPPOCfg(num_envs=4)
    actor, _ = build_models(env, base, cfg)
    obs = env.get_observations()
    residual = actor(obs)  # deterministic mean
    assert torch.equal(residual, torch.zeros_like(residual))
    assert torch.equal(env.composite_action(residual), env.base_action)
    # and the actor's hidden layers are the base command head's
    assert torch.equal(actor.mlp[1].weight, base.command_head[0].weight)
    actor(obs, stochastic_output=True)
    assert torch.allclose(actor.output_std, torch.full((4, 3), 0.1))


def test_a_depth_seeing_actor_starts_at_the_base_and_reads_the_scan_of_the_image(
    tiny_base_run, open_scene, tmp_path
):
    """``depth_actor_pool``: the actor's ``depth_scan`` is the log min-pooled depth image, zero-weighted
    at first (a_res = 0); the trained run loads with it, evaluates with depth declared, and does not export."""
    base = load_base_policy(tiny_base_run)
    sim = SimCfg(num_envs=4, scene=open_scene, embodiment="h1", pool_size=1, camera=TINY_CAMERA)
    env = ResidualNavEnv(sim, base, depth_pool=4)
    cfg = ResidualPPOCfg(num_envs=4, depth_actor_pool=4)
    actor, _ = build_models(env, base, cfg)
    obs = env.get_observations()
    depth = env._obs["depth"]
    h, w = depth.shape[1:]
    assert obs["depth_scan"].shape == (4, depth_scan_size(h, w, 4))
    block = depth[0, :4, :4].min().clamp_min(0.1).log()  # the first scan cell: the nearest depth of its block
    assert torch.isclose(obs["depth_scan"][0, 0], block)
    assert actor.obs_groups == ["policy", "depth_scan"]
    assert torch.equal(actor(obs), torch.zeros(4, 3))
    with torch.no_grad():  # a trained actor's scan weights: the command then depends on the depth
        actor.mlp[0].weight[:, -obs["depth_scan"].shape[1] :].normal_()
        actor.mlp[-1].weight.normal_()
    nearer = obs.clone()
    nearer["depth_scan"] = nearer["depth_scan"] - 1.0
    assert not torch.allclose(actor(obs), actor(nearer))
    out = train_residual(
        tiny_base_run,
        tmp_path / "rl",
        dataclasses.replace(cfg, scene=open_scene, pool_size=1, steps_per_env=2, iterations=1),
        show_progress=False,
    )
    spec = load_specialist(out)
    assert spec.cfg.depth_pool == 4 and spec.actor.obs_dim == actor.obs_dim
    policy = SpecialistPolicy(spec, 4)
    assert policy.sensors == ("depth",)
    raw = env.sim.observe()
    with pytest.raises(KeyError, match="privileged"):
        policy.act(PolicyView(raw))  # without depth declared the evaluator refuses it
    assert policy.act(PolicyView(raw, sensors_of(policy))).shape == (4, 3)
    with pytest.raises(ConfigError, match="depth"):
        build_step(out, None)
    with pytest.raises(ConfigError, match="depth image"):  # a generalist could not imitate it
        record_specialist(out, tmp_path / "d.h5", SpecialistRecordCfg(episodes=1, num_envs=1))
    assert not (tmp_path / "d.h5").exists()
    with pytest.raises(ValueError, match="depth_actor_pool"):
        ResidualPPOCfg(depth_actor_pool=-1)


def test_a_scan_seeing_actor_starts_at_the_base_and_reads_the_costmap_scan(
    tiny_base_run, open_scene, tmp_path
):
    """``scan_actor``: the actor's ``scan`` group is the env's costmap scan, zero-weighted at first;
    the trained run loads with it, evaluates with the scan declared, and is neither exported nor recorded."""
    cfg = ResidualPPOCfg(
        num_envs=4, scan_actor=True, scene=open_scene, pool_size=1, steps_per_env=2, iterations=1
    )
    base = load_base_policy(tiny_base_run)
    env = ResidualNavEnv(cfg.sim_cfg(TINY_CAMERA), base, scan=True)
    actor, _ = build_models(env, base, cfg)
    obs = env.get_observations()
    assert actor.obs_groups == ["policy", "scan"]
    assert torch.equal(obs["scan"], env._obs["scan"]) and obs["scan"].shape == (4, 16)
    assert torch.equal(actor(obs), torch.zeros(4, 3))
    out = train_residual(tiny_base_run, tmp_path / "rl", cfg, show_progress=False)
    spec = load_specialist(out)
    assert spec.cfg.scan and spec.actor.obs_dim == actor.obs_dim
    policy = SpecialistPolicy(spec, 4)
    assert policy.sensors == ("scan",)
    raw = env.sim.observe()
    with pytest.raises(KeyError, match="privileged"):
        policy.act(PolicyView(raw))
    assert policy.act(PolicyView(raw, sensors_of(policy))).shape == (4, 3)
    run = {"camera": TINY_CAMERA, "pool_size": 1, "show_progress": False, "episode_length": 8}
    result, _ = evaluate_scene(loaded_factory(load(out)), "h1", open_scene, 2, num_envs=2, **run)
    assert result.trials == 2  # the evaluation turned the scan on for it
    with pytest.raises(ConfigError, match="costmap scan"):
        evaluate_scene(loaded_factory(load(out)), "h1", open_scene, 2, num_envs=2, route="planned", **run)
    with pytest.raises(ConfigError, match="costmap scan"):
        build_step(out, None)
    with pytest.raises(ConfigError, match="costmap scan"):
        record_specialist(out, tmp_path / "d.h5", SpecialistRecordCfg(episodes=1, num_envs=1))
    with pytest.raises(ConfigError, match="scan_actor"):  # resuming it without the scan
        train_residual(
            tiny_base_run, tmp_path / "rl", dataclasses.replace(cfg, scan_actor=False), show_progress=False
        )
    with pytest.raises(ValueError, match="scan_actor needs route 'replanned'"):
        ResidualPPOCfg(scan_actor=True, route="planned")


def test_a_follower_reading_actor_starts_at_the_base_and_reads_the_blind_followers_command(
    tiny_base_run, open_scene, tmp_path
):
    """``follower_actor``: the actor's ``follower`` group is ``RouteFollower``'s command on the same
    observation in units of the robot's limits, zero-weighted at first; the trained run loads and
    evaluates with it, refuses a resume without it, and is neither exported nor recorded."""
    cfg = ResidualPPOCfg(
        num_envs=4, follower_actor=True, scene=open_scene, pool_size=1, steps_per_env=2, iterations=1
    )
    base = load_base_policy(tiny_base_run)
    env = ResidualNavEnv(cfg.sim_cfg(TINY_CAMERA), base, follower=True)
    actor, _ = build_models(env, base, cfg)
    obs = env.get_observations()
    assert actor.obs_groups == ["policy", "follower"]
    lim = get_embodiment("h1").limits
    command = RouteFollower(env.sim).act(env._obs)
    assert command[:, 0].abs().max() > 0  # a real command to compare, not zeros
    assert torch.allclose(obs["follower"] * torch.tensor([lim.vx_max, lim.vy_max, lim.wz_max]), command)
    assert torch.equal(actor(obs), torch.zeros(4, 3))
    out = train_residual(tiny_base_run, tmp_path / "rl", cfg, show_progress=False)
    spec = load_specialist(out)
    assert spec.cfg.follower and spec.actor.obs_dim == actor.obs_dim
    run = {"camera": TINY_CAMERA, "pool_size": 1, "show_progress": False, "episode_length": 8}
    result, _ = evaluate_scene(loaded_factory(load(out)), "h1", open_scene, 2, num_envs=2, **run)
    assert result.trials == 2
    with pytest.raises(ConfigError, match="follower"):
        build_step(out, None)
    with pytest.raises(ConfigError, match="follower"):
        record_specialist(out, tmp_path / "d.h5", SpecialistRecordCfg(episodes=1, num_envs=1))
    with pytest.raises(ConfigError, match="follower_actor"):  # resuming it without the input
        train_residual(
            tiny_base_run,
            tmp_path / "rl",
            dataclasses.replace(cfg, follower_actor=False),
            show_progress=False,
        )
    with pytest.raises(ValueError, match="follower_actor"):
        ResidualPPOCfg(follower_actor=True, bodies=("h1", "g1"))


def test_a_residual_on_the_follower_starts_as_the_blind_follower(tiny_base_run, open_scene, tmp_path):
    """``follower_base``: at initialisation the command sent is ``RouteFollower``'s exactly, in
    training and in evaluation; a resume without it is refused and it is not exported."""
    cfg = ResidualPPOCfg(
        num_envs=4, follower_base=True, scene=open_scene, pool_size=1, steps_per_env=2, iterations=1
    )
    base = load_base_policy(tiny_base_run)
    env = ResidualNavEnv(cfg.sim_cfg(TINY_CAMERA), base, follower_base=True)
    actor, _ = build_models(env, base, cfg)
    command = RouteFollower(env.sim).act(env._obs)
    assert command[:, 0].abs().max() > 0 and not torch.allclose(command, env.base_action.new_zeros(4, 3))
    assert torch.equal(env.composite_action(actor(env.get_observations())), command)
    out = train_residual(
        tiny_base_run, tmp_path / "rl", dataclasses.replace(cfg, learning_rate=0.0), show_progress=False
    )
    spec = load_specialist(out)
    assert spec.cfg.follower_base
    with torch.no_grad():
        spec.actor.mlp[-1].weight.zero_()
        spec.actor.mlp[-1].bias.zero_()
    policy = SpecialistPolicy(spec, 4)
    obs = env.sim.observe()
    assert torch.allclose(policy.act(PolicyView(obs)), RouteFollower(env.sim).act(obs))
    with pytest.raises(ConfigError, match="follower_base"):
        train_residual(
            tiny_base_run, tmp_path / "rl", dataclasses.replace(cfg, follower_base=False), show_progress=False
        )
    with pytest.raises(ConfigError, match="follower"):
        build_step(out, None)
    with pytest.raises(ValueError, match="follower_base needs residual"):
        ResidualPPOCfg(follower_base=True, residual=False)


def test_one_residual_policy_shared_by_several_bodies_reads_each_rows_embedding(
    tiny_base_run, open_scene, tmp_path
):
    """``ResidualPPOCfg.bodies``: rows of each body carry its physical embedding, the actor starts at
    the base, the trained run drives (and records) whichever robot it is given, and does not export."""
    import h5py

    body = save_body(sample_bodies(1, seed=5, kinds=("quadruped",))[0], tmp_path)
    bodies = ("h1", str(body))
    cfg = ResidualPPOCfg(
        num_envs=4, pool_size=2, bodies=bodies, steps_per_env=2, iterations=1, scene=open_scene
    )
    base = load_base_policy(tiny_base_run)
    sim = SimCfg(num_envs=4, scene=open_scene, pool_size=2, camera=TINY_CAMERA)
    env = ResidualNavEnv(sim, base, bodies=[get_embodiment(b) for b in bodies])
    obs = env.get_observations()
    e_h1, e_body = physical_embedding(get_embodiment("h1")), physical_embedding(get_embodiment(body))
    assert torch.equal(obs["embedding"], torch.stack([e_h1, e_h1, e_body, e_body]))
    actor, critic = build_models(env, base, cfg)
    assert actor.obs_groups == ["policy", "embedding"] and critic.obs_groups == ["policy", "embedding"]
    assert torch.equal(env.composite_action(actor(obs)), env.base_action)
    out = train_residual(tiny_base_run, tmp_path / "rl", cfg, show_progress=False)
    spec = load_specialist(out)
    assert spec.cfg.shared and spec.cfg.embodiment == "shared" and spec.cfg.bodies == bodies
    with pytest.raises(ValueError, match="needs the embodiment"):
        SpecialistPolicy(spec, 2)
    with torch.no_grad():  # a trained actor's embedding weights: the command then depends on the body
        spec.actor.mlp[0].weight[:, -e_h1.shape[0] :].normal_()
        spec.actor.mlp[-1].weight.normal_()
    raw = env.sim.envs[0].observe()
    on_h1 = SpecialistPolicy(spec, 2, embodiment=get_embodiment("h1")).act(raw)
    on_spot = SpecialistPolicy(spec, 2, embodiment=get_embodiment("spot")).act(raw)
    assert not torch.allclose(on_h1, on_spot)
    record = SpecialistRecordCfg(episodes=1, num_envs=1, pool_size=1, scene=open_scene)
    with pytest.raises(ConfigError, match="name the one to record"):
        record_specialist(out, tmp_path / "d.h5", record)
    data = record_specialist(out, tmp_path / "d.h5", record, embodiment=str(body))
    with h5py.File(data) as f:
        assert f.attrs["embodiment"] == str(body) and f["p_hat"].shape[0] > 0
    with pytest.raises(ConfigError, match="shared by 2 bodies"):
        build_step(out, "h1")
    assert load(out).name == "shared"
    with pytest.raises(ConfigError, match="differ in robots"):  # resuming it as one robot's specialist
        train_residual(
            tiny_base_run, out, dataclasses.replace(cfg, bodies=(), iterations=2), show_progress=False
        )
    with pytest.raises(ConfigError, match="differ in robots"):  # or on other bodies
        train_residual(tiny_base_run, out, cfg.shared_by(("h1", "spot")), show_progress=False)
    with pytest.raises(ValueError, match="multiple of the 2 bodies"):
        ResidualPPOCfg(num_envs=5, pool_size=2, bodies=bodies)


def test_the_replanned_route_feeds_the_base_the_way_round_an_unmapped_bin(tiny_base_run, tmp_path):
    """``route="replanned"`` (the default): the base sees the route round what the camera shows;
    the fixed map route (``planned``) runs through the bin the map misses."""
    base = load_base_policy(tiny_base_run)
    for route, lateral in (("planned", lambda y: y < 0.05), ("replanned", lambda y: y > 0.3)):
        cfg = SimCfg(
            num_envs=1, scene=corridor_scene(tmp_path), embodiment="carter", pool_size=1, camera=TINY_CAMERA,
            map_mismatch=1.0, route=route,
        )  # fmt: skip
        env = ResidualNavEnv(cfg, base)
        env.sim.place([0], torch.tensor([[3.5, 6.0, 0.0]]), torch.tensor([[10.0, 6.0, 0.0]]), instance=0)
        env._advance_base(env.sim.observe())
        seen = env._obs["route"][0][env._obs["route_mask"][0].bool()]
        assert lateral(float(seen[:, [1, 3]].abs().max())), route  # robot frame: y across the corridor


def test_base_gets_no_gradient_during_ppo_update(tiny_base_run, open_scene):
    env, base = _env(tiny_base_run, open_scene)
    cfg = ResidualPPOCfg(num_envs=4, steps_per_env=4, num_mini_batches=2, num_learning_epochs=2)
    actor, critic = build_models(env, base, cfg)
    alg = make_ppo(env, actor, critic, cfg)
    before = {k: v.clone() for k, v in base.state_dict().items()}
    obs = env.get_observations()
    for _ in range(cfg.steps_per_env):
        a = alg.act(obs)
        obs, r, d, extras = env.step(a)
        alg.process_env_step(obs, r, d, extras)
    alg.compute_returns(obs)
    alg.update()
    assert all(p.grad is None for p in base.parameters())
    assert all(torch.equal(before[k], v) for k, v in base.state_dict().items())
    assert any(p.grad is not None for p in actor.parameters())


def test_gae_matches_hand_computation(tiny_base_run, open_scene):
    env, base = _env(tiny_base_run, open_scene, n=1)
    cfg = ResidualPPOCfg(num_envs=1, steps_per_env=3, gamma=0.9, lam=0.5)
    actor, critic = build_models(env, base, cfg)
    alg = make_ppo(env, actor, critic, cfg)
    st = alg.storage
    st.rewards[:] = torch.tensor([1.0, 2.0, 3.0]).view(3, 1, 1)
    st.values[:] = torch.tensor([0.5, 1.0, 1.5]).view(3, 1, 1)
    st.dones[:] = torch.tensor([0, 1, 0], dtype=st.dones.dtype).view(3, 1, 1)
    st.step = 3
    last_value = 2.0
    with torch.no_grad():
        for p in critic.parameters():
            p.zero_()
        critic.mlp[-1].bias.fill_(last_value)
    alg.compute_returns(TensorDict({"policy": env.get_observations()["policy"]}, batch_size=[1]))
    # by hand: step 2: delta = 3 + 0.9*2 - 1.5 = 3.3, A2 = 3.3
    # step 1 (done): delta = 2 - 1 = 1, A1 = 1
    # step 0: delta = 1 + 0.9*1.0 - 0.5 = 1.4, A0 = 1.4 + 0.9*0.5*1 = 1.85
    expected_returns = torch.tensor([1.85 + 0.5, 1.0 + 1.0, 3.3 + 1.5])
    assert torch.allclose(st.returns.flatten(), expected_returns, atol=1e-5)


def test_resume_restores_weights_optimizer_and_iteration(tiny_base_run, open_scene, tmp_path):
    cfg = ResidualPPOCfg(
        embodiment="g1",
        scene=open_scene,
        num_envs=4,
        pool_size=1,
        steps_per_env=4,
        iterations=2,
        checkpoint_every=1,
    )
    out = tmp_path / "rl"
    train_residual(tiny_base_run, out, cfg, show_progress=False)
    meta2 = read_meta(latest_checkpoint(out))
    assert meta2["step"] == 2 and meta2["env_steps"] == 2 * 4 * 4
    spec2 = load_specialist(out)
    seen = []
    train_residual(
        tiny_base_run,
        out,
        dataclasses.replace(cfg, iterations=3),
        show_progress=False,
        on_iteration=lambda i, s: seen.append(i),
    )
    assert seen == [3]  # continued from iteration 2, not from scratch
    meta3 = read_meta(latest_checkpoint(out))
    assert meta3["step"] == 3 and meta3["env_steps"] == 3 * 4 * 4
    opt = load_file(str(latest_checkpoint(out) / "optimizer.safetensors"))
    step_values = {float(v) for k, v in opt.items() if k.endswith(".step")}
    assert step_values == {3 * cfg.num_learning_epochs * cfg.num_mini_batches}, step_values
    spec3 = load_specialist(out)
    assert {**meta3["config"], "iterations": 2} == meta2["config"]
    assert spec3.cfg == spec2.cfg


def test_ppo_raises_the_return_on_a_trivial_open_scene(tiny_base_run, tmp_path):
    """A few PPO iterations (the authors' defaults) learn to drive to a goal straight ahead.

    Trivial scene: an empty 40 x 40 m room, the goal 15-20 m away, the robot starting within
    0.3 rad of facing it, so that a constant forward residual is the whole solution. The
    barely trained base drives backwards (progress about -0.22 m per step).
    """
    scene = write_scene(tmp_path / "big.yaml", [], bounds=(0.0, 0.0, 40.0, 40.0))
    cfg = dataclasses.replace(
        get_preset("quick").rl,
        embodiment="carter",
        scene=scene,
        pool_size=1,
        steps_per_env=32,
        iterations=6,
        checkpoint_every=6,
        goal_distance=(15.0, 20.0),
        start_heading_spread=0.3,
    )
    assert (cfg.learning_rate, cfg.schedule, cfg.entropy_coef) == (1e-4, "adaptive", 0.01)
    rewards: list[float] = []
    train_residual(
        tiny_base_run,
        tmp_path / "rl",
        cfg,
        show_progress=False,
        on_iteration=lambda i, s: rewards.append(s["rollout/mean_reward"]),
    )
    assert len(rewards) == 6
    first, late = rewards[0], sum(rewards[3:]) / 3
    assert first < 0, rewards  # the base alone moves away from the goal
    assert late > first + 0.15, rewards  # measured: about +0.4 m per step better
