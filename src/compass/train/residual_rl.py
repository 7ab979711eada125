"""Stage 2: PPO (rsl_rl) trains a residual policy per embodiment on the frozen base.

One trainer, two modes: residual (a_base + a_res, actor initialised to a_res = 0) and RL
from scratch (a_res alone on the same latent state). rsl_rl provides the PPO update,
rollout storage and GAE; this module is the runner: rollouts, logging, curriculum,
checkpoints (safetensors, no pickle) and resume.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.storage import RolloutStorage
from torch import nn
from torch.utils.tensorboard import SummaryWriter

from compass import threads
from compass.config import ConfigError, from_dict, save_yaml, to_dict
from compass.models.residual import DepthCritic, ResidualActor
from compass.models.world_model import BaseNavigator
from compass.policies.loading import SpecialistSpec, load_base_policy, residual_actor, route_kind
from compass.policies.runs import (
    latest_checkpoint,
    load_checkpoint,
    read_meta,
    resolve_checkpoint,
    save_checkpoint,
)
from compass.progress import progress_bar
from compass.sim.embodiments import get_embodiment
from compass.sim.simcfg import SHARED_EMBODIMENT, CameraCfg
from compass.train.config import ResidualPPOCfg
from compass.train.ranks import Rank, check_in_sync
from compass.train.residual_env import ResidualNavEnv


class ActorCritic(nn.Module):
    """Holds actor and critic so that one state dict saves both."""

    def __init__(self, actor: nn.Module, critic: nn.Module):
        super().__init__()
        self.actor = actor
        self.critic = critic


def build_models(
    env: ResidualNavEnv, base: BaseNavigator, cfg: ResidualPPOCfg
) -> tuple[ResidualActor, nn.Module]:
    """Residual actor (copy of the base command head) and MLP or depth critic.

    Both also read the body embedding when the policy is shared by several bodies.
    """
    from rsl_rl.models import MLPModel

    obs = env.get_observations()
    shared = ["embedding"] if cfg.shared else []
    groups = {"critic": ["policy", "depth", *shared] if cfg.depth_critic else ["policy", *shared]}
    actor = residual_actor(
        base,
        cfg.residual,
        cfg.init_std if cfg.residual else cfg.scratch_init_std,
        depth_pool=cfg.depth_actor_pool,
        shared=cfg.shared,
        scan=cfg.scan_actor,
        follower=cfg.follower_actor,
    )
    critic: nn.Module
    if cfg.depth_critic:
        critic = DepthCritic(obs, groups, "critic", 1, pool=cfg.depth_critic_pool)
    else:
        critic = MLPModel(obs, groups, "critic", 1, hidden_dims=(256, 256), activation="elu")
    return actor, critic


def make_ppo(
    env: ResidualNavEnv,
    actor: nn.Module,
    critic: nn.Module,
    cfg: ResidualPPOCfg,
    multi_gpu_cfg: dict[str, int] | None = None,
) -> PPO:
    """rsl_rl PPO with the authors' hyper-parameters (``multi_gpu_cfg``: data-parallel ranks)."""
    storage = RolloutStorage("rl", env.num_envs, cfg.steps_per_env, env.get_observations(), [3], "cpu")
    return PPO(
        actor,
        critic,
        storage,
        num_learning_epochs=cfg.num_learning_epochs,
        num_mini_batches=cfg.num_mini_batches,
        clip_param=cfg.clip_param,
        gamma=cfg.gamma,
        lam=cfg.lam,
        entropy_coef=cfg.entropy_coef,
        learning_rate=cfg.learning_rate,
        max_grad_norm=cfg.max_grad_norm,
        schedule=cfg.schedule,
        desired_kl=cfg.desired_kl,
        multi_gpu_cfg=multi_gpu_cfg,
    )


@torch.no_grad()
def _policy_kl(actor: ResidualActor, obs: Any, old_mean: torch.Tensor, old_std: torch.Tensor) -> float:
    actor(obs, stochastic_output=True)
    new_mean, new_std = actor.output_mean, actor.output_std
    kl = torch.log(new_std / old_std) + (old_std**2 + (old_mean - new_mean) ** 2) / (2 * new_std**2) - 0.5
    return float(kl.sum(-1).mean())


def _robots(spec: SpecialistSpec) -> list[str]:
    """The robots a spec's policy drives, by name (a YAML body's path may move with its folder)."""
    return [get_embodiment(b).name for b in spec.bodies or [spec.embodiment]]


def run_spec(cfg: ResidualPPOCfg) -> SpecialistSpec:
    """What a run of ``cfg`` says about itself in its checkpoints (``SpecialistSpec``)."""
    robot = SHARED_EMBODIMENT if cfg.shared else cfg.embodiment
    return SpecialistSpec(
        robot,
        cfg.residual,
        cfg.route,
        cfg.depth_actor_pool,
        cfg.scan_actor,
        tuple(str(b) for b in cfg.bodies),
        cfg.follower_actor,
        cfg.follower_base,
        cfg.collision_check,
    )


def check_resumable(run_dir: str | Path, cfg: ResidualPPOCfg) -> None:
    """Refuse, in one line, a run folder whose checkpoints are of another policy than ``cfg``'s.

    Another route kind, other robots, residual or not, depth: resuming it would fail or mix them.
    """
    run_dir = Path(run_dir)
    ckpt = latest_checkpoint(run_dir)
    meta = read_meta(ckpt) if ckpt is not None else {}
    if "spec" not in meta:  # nothing trained yet, or written before specs: nothing to compare
        return
    spec = run_spec(cfg)
    assert ckpt is not None
    saved = from_dict(SpecialistSpec, {**meta["spec"], "route": route_kind(ckpt, meta)})
    for what, a, b in (
        ("route kind", saved.route, spec.route),
        ("residual or not", saved.residual, spec.residual),
        ("depth_actor_pool", saved.depth_pool, spec.depth_pool),
        ("scan_actor", saved.scan, spec.scan),
        ("follower_actor", saved.follower, spec.follower),
        ("follower_base", saved.follower_base, spec.follower_base),
        ("collision_check", saved.collision_check, spec.collision_check),
        ("robots", _robots(saved), _robots(spec)),
    ):
        if a != b:
            raise ConfigError(
                f"{run_dir}: its checkpoints differ in {what} ({a} there, {b} here); use another --out"
            )


def train_residual(
    base_dir: str | Path,
    out_dir: str | Path,
    cfg: ResidualPPOCfg,
    show_progress: bool = True,
    on_iteration: Callable[[int, dict[str, float]], None] | None = None,
    rank: Rank | None = None,
) -> Path:
    """Train (or resume) a specialist; returns the run folder.

    ``rank`` makes this process one rank of a data-parallel run (``compass.train.distributed``):
    its envs get their own seed, gradients are averaged across ranks, and only rank 0 writes.
    """
    out_dir = Path(out_dir)
    rank = rank or Rank()
    torch.manual_seed(rank.seed(cfg.seed))
    base_ckpt, _ = resolve_checkpoint(base_dir, "base", "train it with `compass train il`")
    base = load_base_policy(base_ckpt)
    camera = CameraCfg(base.cfg.image_height, base.cfg.image_width)
    sim_cfg = replace(cfg.sim_cfg(camera), seed=rank.seed(cfg.seed))
    env = ResidualNavEnv(
        sim_cfg,
        base,
        residual=cfg.residual,
        depth=cfg.depth_critic,
        depth_pool=cfg.depth_actor_pool,
        bodies=[get_embodiment(b) for b in cfg.bodies],
        scan=cfg.scan_actor,
        follower=cfg.follower_actor,
        follower_base=cfg.follower_base,
    )
    if rank.main:
        out_dir.mkdir(parents=True, exist_ok=True)  # only once the base and the robot loaded
    actor, critic = build_models(env, base, cfg)
    alg = make_ppo(env, actor, critic, cfg, multi_gpu_cfg=rank.multi_gpu_cfg())
    holder = ActorCritic(actor, critic)
    meta = {
        "kind": "residual",
        "spec": to_dict(run_spec(cfg)),
        "config": to_dict(cfg),
        "base": str(base_ckpt.resolve()),
        "camera": to_dict(camera),
        "world_size": rank.world_size,
    }
    if rank.main:
        save_yaml({"residual_ppo": cfg, "base": str(base_dir)}, out_dir / "config.yaml")
    start, env_steps = 0, 0
    check_resumable(out_dir, cfg)
    ckpt = latest_checkpoint(out_dir)
    if ckpt is not None:
        saved, _ = load_checkpoint(ckpt, holder, alg.optimizer, restore_rng=rank.world_size == 1)
        start, env_steps = int(saved["step"]), int(saved["env_steps"])
        alg.learning_rate = float(saved["learning_rate"])
        if rank.world_size > 1:
            torch.manual_seed(rank.seed(cfg.seed) + start)  # ranks keep distinct sampling noise
    if rank.world_size > 1:
        alg.broadcast_parameters()  # every rank starts from rank 0's weights
    writer = SummaryWriter(str(out_dir / "tb")) if rank.main else None
    obs = env.get_observations()
    bar = progress_bar(
        range(start, cfg.iterations),
        show=show_progress and rank.main,
        initial=start,
        total=cfg.iterations,
        desc=f"rl {f'shared by {len(cfg.bodies)} bodies' if cfg.shared else cfg.embodiment}",
    )
    history: list[dict[str, float]] = []
    for it in bar:
        threads.adapt()
        if cfg.curriculum:
            frac = min(1.0, it / max(1, cfg.curriculum_iterations))
            lo, hi = cfg.goal_distance
            start_max = min(hi, lo + 0.5)
            env.sim.goal_distance_range = (lo, start_max + (hi - start_max) * frac)
        t0 = time.perf_counter()
        episodes: dict[str, list[float]] = {}
        reward_sum = 0.0
        term_sums: dict[str, float] = {}
        alg.train_mode()
        for _ in range(cfg.steps_per_env):
            with torch.inference_mode():
                actions = alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                alg.process_env_step(obs, rewards * cfg.reward_scale, dones, extras)
            reward_sum += float(rewards.mean())
            for name, value in extras["infos"]["reward_terms"].items():
                term_sums[name] = term_sums.get(name, 0.0) + float(value.mean())
            ep = extras["infos"].get("episode")
            if ep is not None:
                ids = ep["env_ids"]
                info = extras["infos"]
                for key in ("success", "collision", "fall", "time_outs"):
                    episodes.setdefault(key, []).extend(info[key][ids].float().tolist())
                for key, value in ep.items():
                    if key.startswith("reward/") or key in ("return", "length"):
                        episodes.setdefault(key, []).extend(value.float().tolist())
        env_steps += cfg.steps_per_env * cfg.num_envs * rank.world_size
        collect_s = time.perf_counter() - t0
        with torch.inference_mode():
            alg.compute_returns(obs)
        sample = alg.storage.observations.flatten(0, 1)[:: max(1, cfg.num_envs // 8)]
        with torch.no_grad():
            actor(sample, stochastic_output=True)
            old_mean, old_std = actor.output_mean.clone(), actor.output_std.clone()
        losses = alg.update()
        stats = {f"loss/{k}": float(v) for k, v in losses.items()}
        stats["policy/kl"] = _policy_kl(actor, sample, old_mean, old_std)
        stats["policy/std"] = float(actor.output_std.mean())
        stats["policy/learning_rate"] = float(alg.learning_rate)
        stats["perf/env_steps_per_s"] = cfg.steps_per_env * cfg.num_envs * rank.world_size / collect_s
        stats["perf/iteration_s"] = time.perf_counter() - t0  # rollout + PPO update, all ranks
        stats["env_steps"] = float(env_steps)
        stats["rollout/mean_reward"] = reward_sum / cfg.steps_per_env
        stats.update({f"rollout/{k}": v / cfg.steps_per_env for k, v in term_sums.items()})
        for key, values in episodes.items():
            name = {
                "success": "sr",
                "collision": "collision_rate",
                "fall": "fall_rate",
                "time_outs": "timeout_rate",
            }.get(key, key)
            stats[f"episode/{name}"] = float(np.mean(values))
        if writer is not None:
            for k, v in stats.items():
                writer.add_scalar(k, v, it + 1)
        history.append(stats)
        bar.set_postfix(
            sr=f"{stats.get('episode/sr', float('nan')):.2f}",
            std=f"{stats['policy/std']:.3f}",
            sps=f"{stats['perf/env_steps_per_s']:.0f}",
            refresh=False,
        )
        if on_iteration is not None:
            on_iteration(it + 1, stats)
        if rank.main and ((it + 1) % cfg.checkpoint_every == 0 or it + 1 == cfg.iterations):
            save_checkpoint(
                out_dir,
                it + 1,
                holder,
                alg.optimizer,
                {**meta, "env_steps": env_steps, "learning_rate": alg.learning_rate},
            )
    if writer is not None:
        writer.close()
    env.sim.close()
    check_in_sync(holder, rank)
    return out_dir
