"""Policies that ``evaluate`` can run: the trained base navigator and the teacher."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import torch
from tensordict import TensorDict

from compass.eval.evaluate import Policy
from compass.models.world_model import BaseNavigator, WorldState
from compass.sim.env import NavVecEnv
from compass.teacher.controller import Teacher

if TYPE_CHECKING:
    from compass.sim.embodiments import Embodiment
    from compass.train.distill import LoadedGeneralist
    from compass.train.residual_rl import Specialist


class BasePolicy:
    """The stage-1 world model + policy in closed loop, with per-env recurrent state."""

    def __init__(self, model: BaseNavigator, num_envs: int):
        self.model = model.eval()
        self.state: WorldState = model.initial_state(num_envs)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the state of envs whose episode (re)starts."""
        self.state = self.state.masked(~mask)

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands from camera, speed, route and previous action."""
        out = self.model.step_obs(self.state, obs)
        self.state = out.state
        return out.action


class SpecialistPolicy:
    """Frozen base + residual actor (its mean) in closed loop: a_base + a_res."""

    def __init__(self, specialist: Specialist, num_envs: int):
        self.base = BasePolicy(specialist.base, num_envs)
        self.actor = specialist.actor
        self.residual = specialist.cfg.residual

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the base's state of envs whose episode (re)starts."""
        self.base.reset(mask)

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Base command plus the residual computed from p_hat = [p_t, goal heading]."""
        model = self.base.model
        out = model.step_obs(self.base.state, obs)
        self.base.state = out.state
        p_hat = TensorDict(
            {"policy": torch.cat([out.policy_state, obs["goal_heading"]], -1)},
            batch_size=[out.action.shape[0]],
        )
        residual = self.actor(p_hat)
        return out.action + residual if self.residual else residual


class GeneralistPolicy:
    """Frozen base + the distilled generalist on [p_hat, e]: the generalist's mean is the command."""

    def __init__(
        self, generalist: LoadedGeneralist, base: BaseNavigator, embodiment: Embodiment, num_envs: int
    ):
        from compass.train.distill import embedding_for

        self.base = BasePolicy(base, num_envs)
        self.model = generalist.model
        self.embedding = embedding_for(embodiment, generalist.cfg.embedding, generalist.trained)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the base's state of envs whose episode (re)starts."""
        self.base.reset(mask)

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The generalist's mean command."""
        out = self.base.model.step_obs(self.base.state, obs)
        self.base.state = out.state
        p_hat = torch.cat([out.policy_state, obs["goal_heading"]], -1)
        mean, _ = self.model(p_hat, self.embedding)
        return mean


class TeacherPolicy:
    """The privileged classical teacher behind the ``Policy`` interface (for reference SR)."""

    def __init__(self, env: NavVecEnv):
        self.teacher = Teacher(env)

    def reset(self, mask: torch.Tensor) -> None:
        """The teacher replans by itself when a goal changes."""

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands from the privileged map and pose (not from ``obs``)."""
        return self.teacher.act()


def policy_factory(spec: str) -> tuple[str, Callable[[NavVecEnv], Policy]]:
    """``teacher``, a base-policy run folder or a specialist run folder -> (name, factory)."""
    if spec == "teacher":
        return "teacher", TeacherPolicy

    from compass.train.checkpoint import CheckpointError, resolve_checkpoint

    ckpt, meta = resolve_checkpoint(spec, hint="a run folder, or 'teacher'")
    kind = meta.get("kind")
    if kind == "base":
        from compass.train.il import load_base_policy

        model = load_base_policy(spec)
        return "base", lambda env: BasePolicy(model, env.num_envs)
    if kind == "residual":
        from compass.train.residual_rl import load_specialist

        specialist = load_specialist(spec)
        name = "specialist" if specialist.cfg.residual else "scratch"
        return name, lambda env: SpecialistPolicy(specialist, env.num_envs)
    if kind == "generalist":
        from compass.train.distill import load_generalist
        from compass.train.il import load_base_policy

        generalist = load_generalist(spec)
        base = load_base_policy(generalist.base_path)
        name = f"generalist-{generalist.cfg.embedding}"
        return name, lambda env: GeneralistPolicy(generalist, base, env.embodiment, env.num_envs)
    raise CheckpointError(f"{ckpt}: unknown checkpoint kind {kind!r}")
