"""Closed-loop policies over a batch of simulated robots: what evaluation, recording and videos run.

``Policy`` is the protocol; ``BasePolicy`` keeps the world model's recurrent state per env,
``SpecialistPolicy`` and ``GeneralistPolicy`` add the residual actor or the generalist on
p_hat (``compose``), ``TeacherPolicy`` wraps the classical teacher and
``compass.teacher.controller.RouteFollower`` is the blind route follower. ``policy_factory``
turns ``teacher``, ``follower`` or any run folder into a name and a per-env-batch constructor.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Protocol

import torch
from tensordict import TensorDict

from compass.models.body_estimator import BodyEstimator
from compass.models.generalist import physical_embedding
from compass.models.world_model import BaseNavigator, StepOutput, WorldState
from compass.policies.compose import FOLLOWER_KEYS, FollowerUse, actor_input, compose, residual_input
from compass.policies.loading import LoadedGeneralist, LoadedPolicy, Specialist, embedding_for, load
from compass.sim.embodiments import Embodiment
from compass.sim.env import NavVecEnv
from compass.sim.estimation import OnlineEstimate
from compass.sim.simcfg import CameraCfg
from compass.teacher.controller import RouteFollower, Teacher


class Policy(Protocol):
    """A closed-loop controller for a batch of envs."""

    def reset(self, mask: torch.Tensor) -> None:
        """Forget the recurrent state of envs where ``mask`` (N,) is True."""
        ...

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(N, 3) commands from the robot-side observations.

        A policy may also take ``ids`` (a 1-D tensor of env indices): then it needs to
        compute only those rows (the others' commands are ignored and their state kept).
        """
        ...


class BasePolicy:
    """The stage-1 world model + policy in closed loop, with per-env recurrent state.

    ``act(obs, ids)`` runs the model on the envs ``ids`` only (the others keep their state
    and get a zero command): evaluation passes the envs still running a counted trial.
    """

    def __init__(self, model: BaseNavigator, num_envs: int):
        self.model = model.eval()
        self.state: WorldState = model.initial_state(num_envs)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the state of envs whose episode (re)starts."""
        self.state = self.state.masked(~mask)

    @torch.no_grad()
    def step(self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None = None) -> StepOutput:
        """One model step for all envs, or for the rows ``ids`` (the output has those rows)."""
        if ids is None:
            out = self.model.step_obs(self.state, obs)
            self.state = out.state
            return out
        sub = {key: obs[key][ids] for key in obs}
        out = self.model.step_obs(WorldState(self.state.h[ids], self.state.z[ids]), sub)
        h, z = self.state.h.clone(), self.state.z.clone()
        h[ids], z[ids] = out.state.h, out.state.z
        self.state = WorldState(h, z)
        return out

    def act(self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None = None) -> torch.Tensor:
        """Commands from camera, speed, route and previous action."""
        return _scatter(self.step(obs, ids).action, ids, self.state.h.shape[0])


def _scatter(rows: torch.Tensor, ids: torch.Tensor | None, n: int) -> torch.Tensor:
    """Commands of the rows ``ids`` as an (n, 3) tensor, zeros elsewhere."""
    if ids is None:
        return rows
    out = torch.zeros(n, rows.shape[1])
    out[ids] = rows
    return out


def _p_hat(out: StepOutput, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None) -> torch.Tensor:
    return residual_input(out.policy_state, obs["goal_heading"] if ids is None else obs["goal_heading"][ids])


class SpecialistPolicy:
    """Frozen base + residual actor in closed loop: a_base + a_res.

    a_res is the actor's mean (the benchmark, recording and export), or with ``sampled`` a
    sample of its Gaussian, as in PPO's rollouts (for measuring what the noise does). A policy
    shared by several bodies (``SpecialistSpec.bodies``) needs the ``embodiment`` it drives:
    its actor reads that robot's physical embedding.
    """

    def __init__(
        self,
        specialist: Specialist,
        num_envs: int,
        sampled: bool = False,
        embodiment: Embodiment | None = None,
    ):
        self.base = BasePolicy(specialist.base, num_envs)
        self.actor = specialist.actor
        self.residual = specialist.cfg.residual
        self.depth_pool = specialist.cfg.depth_pool
        self.scan = specialist.cfg.scan
        spec = specialist.cfg
        self.follower = FollowerUse.of(embodiment or spec.embodiment, spec.follower, spec.follower_base)
        """The blind follower's command as an actor input and/or the residual's base (None: neither)."""
        self.sensors = specialist.cfg.sensors
        """Sensor keys beyond the camera image this policy reads (``compass.sim.env.SENSOR_KEYS``)."""
        self.sampled = sampled
        self.embedding: torch.Tensor | None = None
        """A shared policy's input: the driven robot's physical embedding (16,)."""
        if specialist.cfg.shared:
            if embodiment is None:
                raise ValueError("a residual policy shared by several bodies needs the embodiment it drives")
            self.embedding = physical_embedding(embodiment)

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the base's state of envs whose episode (re)starts."""
        self.base.reset(mask)

    def _step(
        self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None
    ) -> tuple[torch.Tensor, TensorDict]:
        """The command of the rows ``ids`` (a_base + a_res) and the actor's input (p_hat, depth scan)."""
        out = self.base.step(obs, ids)
        keys = ("goal_heading", *self.sensors, *(FOLLOWER_KEYS if self.follower else ()))
        rows = obs if ids is None else {key: obs[key][ids] for key in keys}
        base, follower = (
            (out.action, None) if self.follower is None else self.follower.apply(rows, out.action)
        )
        td = actor_input(out.policy_state, rows, self.depth_pool, self.embedding, self.scan, follower)
        return compose(base, self.actor(td, stochastic_output=self.sampled), self.residual), td

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None = None) -> torch.Tensor:
        """Base command plus the residual computed from p_hat = [p_t, goal heading] (+ the depth scan)."""
        return _scatter(self._step(obs, ids)[0], ids, self.base.state.h.shape[0])

    @torch.no_grad()
    def act_recorded(
        self, obs: Mapping[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``act`` on every env, with what a specialist dataset keeps: (command, p_hat, the actor's std).

        The std is read after a stochastic forward pass of the actor (its sample is not used),
        as in PPO's rollouts: the spread that distillation's KL matches.
        """
        command, td = self._step(obs, None)
        self.actor(td, stochastic_output=True)
        return command, td["policy"], self.actor.output_std


class GeneralistPolicy:
    """Frozen base + the distilled generalist on [p_hat, e]: the generalist's mean is the command.

    With ``estimator`` (a physical-embedding generalist only) the ``estimate`` fields of each
    env's embedding are the body estimator's mean reading of the last 3 s of the generalist's
    own commands and the executed velocity (``compass.sim.estimation.OnlineEstimate``), once
    it has a full window; before, the declared ones.
    """

    def __init__(
        self,
        generalist: LoadedGeneralist,
        base: BaseNavigator,
        embodiment: Embodiment,
        num_envs: int,
        estimator: BodyEstimator | None = None,
        estimate: Sequence[str] = (),
    ):
        self.base = BasePolicy(base, num_envs)
        self.model = generalist.model
        self.embedding = embedding_for(embodiment, generalist.cfg.embedding, generalist.trained)
        self.estimator = estimator
        self.online: OnlineEstimate | None = None
        if estimator is not None:
            if generalist.cfg.embedding != "physical":
                raise ValueError("only a physical-embedding generalist reads an estimated embedding")
            self.online = OnlineEstimate(self.embedding.numpy(), estimate, num_envs)
        self.last = torch.zeros(num_envs, 3)
        """Each env's previous command as the generalist gave it (what the estimator reads)."""

    def reset(self, mask: torch.Tensor) -> None:
        """Zero the base's state of envs whose episode (re)starts (and the estimator's window)."""
        self.base.reset(mask)
        self.last[mask] = 0.0
        if self.online is not None:
            self.online.restart(mask.numpy())

    def _embedding(self, obs: Mapping[str, torch.Tensor], rows: torch.Tensor) -> torch.Tensor:
        if self.online is None or self.estimator is None:
            return self.embedding
        ids = rows.numpy()
        ready = self.online.push(self.last[rows].numpy(), obs["speed"][rows].numpy(), ids)
        if len(ready):
            self.online.add(self.estimator(torch.from_numpy(self.online.windows(ready))).numpy(), ready)
        return torch.from_numpy(self.online.embedding(ids))

    @torch.no_grad()
    def act(self, obs: Mapping[str, torch.Tensor], ids: torch.Tensor | None = None) -> torch.Tensor:
        """The generalist's mean command."""
        n = self.base.state.h.shape[0]
        out = self.base.step(obs, ids)
        rows = torch.arange(n) if ids is None else ids
        mean, _ = self.model(_p_hat(out, obs, ids), self._embedding(obs, rows))
        self.last[rows] = mean
        return _scatter(mean, ids, n)


class TeacherPolicy:
    """The privileged classical teacher behind the ``Policy`` interface (for reference SR)."""

    def __init__(self, env: NavVecEnv):
        self.teacher = Teacher(env)

    def reset(self, mask: torch.Tensor) -> None:
        """The teacher replans by itself when a goal changes."""

    def act(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Commands from the privileged map and pose (not from ``obs``)."""
        return self.teacher.act()


class KeptPolicies:
    """A policy factory that keeps what it makes (to read their body estimates afterwards)."""

    def __init__(self, factory: Callable[[NavVecEnv], Policy]):
        self.factory = factory
        self.policies: list[Policy] = []

    def make(self, env: NavVecEnv) -> Policy:
        """``factory(env)``, kept in ``policies``."""
        self.policies.append(self.factory(env))
        return self.policies[-1]

    def estimates(self) -> list[OnlineEstimate]:
        """The online estimates of the kept policies that have one (``GeneralistPolicy.online``)."""
        return [e for p in self.policies if (e := getattr(p, "online", None)) is not None]


REFERENCE_ROUTE = "replanned"
"""The route kind the reference policies (teacher, follower) are evaluated on by default."""


def policy_factory(spec: str) -> tuple[str, Callable[[NavVecEnv], Policy]]:
    """``teacher``, ``follower`` or any trained run folder -> (name, factory of a policy for an env batch)."""
    name, factory, _, _ = policy_setup(spec)
    return name, factory


def policy_setup(
    spec: str, estimator: BodyEstimator | None = None, estimate: Sequence[str] = ()
) -> tuple[str, Callable[[NavVecEnv], Policy], CameraCfg | None, str]:
    """``policy_factory``, the camera the run's models were trained with and their route kind.

    A specialist's camera as it recorded it, otherwise its base's image size; None for
    ``teacher`` and ``follower`` (any camera). The route kind is the one the models were
    trained on (``LoadedPolicy.route``), ``REFERENCE_ROUTE`` for the references. ``estimator``
    and ``estimate``: a physical-embedding generalist's estimated fields (``GeneralistPolicy``).
    """
    if estimator is not None and spec in ("teacher", "follower"):
        raise ValueError(f"{spec}: has no embedding to estimate (a physical-embedding generalist has)")
    if spec == "teacher":
        return "teacher", TeacherPolicy, None, REFERENCE_ROUTE
    if spec == "follower":
        return "follower", RouteFollower, None, REFERENCE_ROUTE
    loaded = load(spec, hint="a run folder, 'teacher' or 'follower'")
    if estimator is not None and loaded.generalist is None:
        raise ValueError(f"{spec}: a {loaded.kind} has no embedding to estimate (a generalist has)")
    if (
        estimator is not None
        and loaded.generalist is not None
        and loaded.generalist.cfg.embedding != "physical"
    ):
        raise ValueError(f"{spec}: only a physical-embedding generalist reads an estimated embedding")
    if loaded.specialist is not None:
        camera = loaded.specialist.camera
    else:
        camera = CameraCfg(loaded.base.cfg.image_height, loaded.base.cfg.image_width)
    return loaded.name, loaded_factory(loaded, estimator, estimate), camera, loaded.route


def loaded_factory(
    loaded: LoadedPolicy, estimator: BodyEstimator | None = None, estimate: Sequence[str] = ()
) -> Callable[[NavVecEnv], Policy]:
    """The factory of a policy for an env batch from an already loaded run folder."""
    if loaded.specialist is not None:
        specialist = loaded.specialist
        return lambda env: SpecialistPolicy(specialist, env.num_envs, embodiment=env.embodiment)
    if loaded.generalist is not None:
        generalist, base = loaded.generalist, loaded.base
        return lambda env: GeneralistPolicy(
            generalist, base, env.embodiment, env.num_envs, estimator, estimate
        )
    model = loaded.base
    return lambda env: BasePolicy(model, env.num_envs)
