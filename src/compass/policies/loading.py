"""``load(run_dir)``: any trained run folder as the models it holds, from its metadata alone.

Every checkpoint's ``meta.json`` says its ``kind`` and holds a small ``spec`` that the
trainer wrote: only what builds the networks and runs them (``BaseSpec``: the world model's
sizes; ``SpecialistSpec``: robot, residual or not, route; ``GeneralistSpec``: embedding,
hidden sizes, input size). Loading reads the spec, so it needs neither the training config
(also kept, as ``config``, for resume checks and the record) nor a simulator. Runs written
before specs existed (2026-12-17) are read from their ``config`` instead. The residual actor is restored from the actor's
half of the specialist's weights (the critic is not needed to act).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from compass.config import from_dict
from compass.models.config import PHYSICAL_DIM, GeneralistCfg, WorldModelCfg
from compass.models.generalist import (
    Generalist,
    nearest_trained,
    onehot_embedding,
    physical_embedding,
)
from compass.models.residual import ResidualActor, depth_scan_size
from compass.models.world_model import BaseNavigator
from compass.policies.runs import CheckpointError, load_checkpoint, load_weights, resolve_checkpoint
from compass.sim.bodies import FEATURE_NORM
from compass.sim.embodiments import Embodiment, same_robot
from compass.sim.simcfg import ROUTE_KINDS, SCAN_BEAMS, CameraCfg

KINDS = ("base", "residual", "generalist")
"""Checkpoint kinds: the IL base, a residual-RL specialist (or RL from scratch), a generalist."""


def load_base_policy(run_dir: str | Path) -> BaseNavigator:
    """The trained base navigator of a run folder (or a checkpoint folder), in eval mode."""
    return _base(*resolve_checkpoint(run_dir, "base", "train it with `compass train il`"))


@dataclass(frozen=True)
class BaseSpec:
    """What a base run says about itself: the world model's sizes."""

    model: WorldModelCfg


def _base(ckpt: Path, meta: dict[str, Any]) -> BaseNavigator:
    spec = (
        from_dict(BaseSpec, meta["spec"])
        if "spec" in meta
        else BaseSpec(from_dict(WorldModelCfg, meta["config"]["model"]))
    )
    model = BaseNavigator(spec.model)
    load_checkpoint(ckpt, model)
    return model.eval()


@dataclass(frozen=True)
class SpecialistSpec:
    """What a specialist run says about itself (from its training config)."""

    embodiment: str
    residual: bool
    """a_base + a_res (True) or a_res alone (RL from scratch)."""
    route: str
    """The route kind it was trained on (``SimCfg.route``; ``route_kind`` reads it from old folders)."""
    depth_pool: int = 0
    """> 0: its actor also sees the depth image min-pooled this much (``ResidualPPOCfg.depth_actor_pool``)."""
    scan: bool = False
    """Its actor also sees the costmap scan (``ResidualPPOCfg.scan_actor``, ``compass.sim.simcfg.SCAN_BEAMS``)."""
    bodies: tuple[str, ...] = ()
    """Non-empty: one residual policy shared by these bodies (``ResidualPPOCfg.bodies``; then
    ``embodiment`` is ``shared``): its actor also reads the physical embedding of the robot it
    drives, so it runs on any robot, seen or not."""
    follower: bool = False
    """Its actor also sees the blind route follower's command (``ResidualPPOCfg.follower_actor``)."""
    follower_base: bool = False
    """Its residual refines the follower's command, not the base's (``ResidualPPOCfg.follower_base``)."""
    collision_check: bool = False
    """It was trained behind the simulator's collision check (``ResidualPPOCfg.collision_check``;
    folders written before it was recorded: False)."""

    @property
    def shared(self) -> bool:
        """Whether the actor reads a body embedding (a policy shared by several bodies)."""
        return bool(self.bodies)

    @property
    def sensors(self) -> tuple[str, ...]:
        """Sensor keys beyond the camera image its actor reads (``compass.sim.env.SENSOR_KEYS``)."""
        return (*(("depth",) if self.depth_pool > 0 else ()), *(("scan",) if self.scan else ()))

    @property
    def extra_input(self) -> str | None:
        """What its actor sees that the ONNX step and a generalist do not (None: nothing)."""
        inputs = [
            *([f"the depth image (depth_actor_pool={self.depth_pool})"] if self.depth_pool > 0 else []),
            *(["the costmap scan (scan_actor)"] if self.scan else []),
            *(["the route follower's command (follower_actor)"] if self.follower else []),
            *(["the route follower's command as its base (follower_base)"] if self.follower_base else []),
        ]
        return " and ".join(inputs) or None


@dataclass
class Specialist:
    """A loaded specialist: frozen base + residual actor (deterministic mean at eval)."""

    base: BaseNavigator
    actor: ResidualActor
    cfg: SpecialistSpec
    camera: CameraCfg


def residual_actor(
    base: BaseNavigator,
    residual: bool,
    init_std: float = 0.1,
    depth_pool: int = 0,
    shared: bool = False,
    scan: bool = False,
    follower: bool = False,
) -> ResidualActor:
    """A residual actor for ``base``, untrained.

    Its input: p_hat (policy_dim + 2), + the depth scan with ``depth_pool``, + the costmap
    ``scan`` with ``scan``, + the follower's command with ``follower``, + the physical
    embedding when ``shared`` by several bodies.
    """
    groups = {"policy": torch.zeros(1, base.cfg.policy_dim + 2)}
    if depth_pool > 0:
        size = depth_scan_size(base.cfg.image_height, base.cfg.image_width, depth_pool)
        groups["depth_scan"] = torch.zeros(1, size)
    if scan:
        groups["scan"] = torch.zeros(1, SCAN_BEAMS)
    if follower:
        groups["follower"] = torch.zeros(1, 3)
    if shared:
        groups["embedding"] = torch.zeros(1, PHYSICAL_DIM)
    obs = TensorDict(groups, batch_size=[1])
    return ResidualActor(
        obs, {"actor": list(groups)}, "actor", 3, base, init_std=init_std, zero_last_layer=residual
    )


def load_specialist(run_dir: str | Path) -> Specialist:
    """Load a residual-RL run (its base is loaded from the path recorded in the checkpoint)."""
    return _specialist(*resolve_checkpoint(run_dir, "residual", "train it with `compass train rl`"))


def route_kind(ckpt: Path, meta: dict[str, Any]) -> str:
    """The route kind a checkpoint's model was trained on, checked against this version's.

    From its spec or ``route``; folders written before route kinds were recorded trained on
    the fixed map route (``planned``), or on the replanned one if their training config set
    the old ``replanned_route`` flag.
    """
    config = meta.get("config", {})
    route = meta.get("spec", {}).get("route", meta.get("route", config.get("route", "planned")))
    if config.get("replanned_route") and route == "planned":
        route = "replanned"
    if route not in ROUTE_KINDS:
        raise CheckpointError(
            f"{ckpt}: route kind {route!r} is unknown to this version (known: {', '.join(ROUTE_KINDS)})"
        )
    return str(route)


def _specialist(ckpt: Path, meta: dict[str, Any]) -> Specialist:
    route = route_kind(ckpt, meta)
    if "spec" in meta:
        spec = from_dict(SpecialistSpec, {**meta["spec"], "route": route})
    else:  # written before specs: read the training config
        config: dict[str, Any] = meta["config"]
        spec = SpecialistSpec(
            embodiment=str(config["embodiment"]),
            residual=bool(config.get("residual", True)),
            route=route,
        )
    base = load_base_policy(meta["base"])
    actor = residual_actor(
        base,
        spec.residual,
        depth_pool=spec.depth_pool,
        shared=spec.shared,
        scan=spec.scan,
        follower=spec.follower,
    )
    load_weights(ckpt, actor, prefix="actor.")
    return Specialist(base.eval(), actor.eval(), spec, from_dict(CameraCfg, meta["camera"]))


@dataclass(frozen=True)
class GeneralistSpec:
    """What a generalist run says about itself."""

    embedding: str
    """``physical`` or ``onehot``."""
    hidden: tuple[int, ...]
    input_dim: int
    """Size of p_hat, its input beside the embedding."""
    condition: str = "input"
    """Where e enters the network (``GeneralistCfg.condition``; runs before it: ``input``)."""


@dataclass
class LoadedGeneralist:
    """A generalist with what it needs at run time."""

    model: Generalist
    cfg: GeneralistSpec
    trained: list[str]
    base_path: str


def load_generalist(run_dir: str | Path) -> LoadedGeneralist:
    """Load a distilled generalist."""
    return _generalist(*resolve_checkpoint(run_dir, "generalist", "train it with `compass distill`"))


def _generalist(ckpt: Path, meta: dict[str, Any]) -> LoadedGeneralist:
    if "spec" in meta:
        spec = from_dict(GeneralistSpec, meta["spec"])
    else:  # written before specs: read the training config
        config = meta["config"]
        spec = GeneralistSpec(
            str(config["embedding"]), tuple(int(h) for h in config["hidden"]), int(meta["input_dim"])
        )
    if spec.embedding == "physical" and meta.get("physical_norm") != FEATURE_NORM:
        raise CheckpointError(
            f"{ckpt}: trained on physical embeddings normalised as {meta.get('physical_norm', 'before body ranges')!r}, "
            f"not {FEATURE_NORM!r}; distil it again (`compass distill`; in a pipeline run `--force distill`, then `--force eval_generalist`)"
        )
    trained = list(meta["trained"])
    model = Generalist(
        GeneralistCfg(
            input_dim=spec.input_dim,
            embedding=spec.embedding,
            hidden=spec.hidden,
            trained=len(trained),
            condition=spec.condition,
        )
    )
    load_checkpoint(ckpt, model)
    return LoadedGeneralist(model.eval(), spec, trained, str(meta["base"]))


def embedding_for(emb: Embodiment, kind: str, trained: list[str]) -> torch.Tensor:
    """The embedding of a robot given the trained robots (an unseen one: nearest one-hot slot)."""
    if kind == "physical":
        return physical_embedding(emb)
    slot = trained_entry(emb, trained)
    return onehot_embedding(emb.name, trained, nearest=slot or nearest_trained(emb, trained))


def trained_entry(emb: Embodiment, trained: list[str]) -> str | None:
    """The entry of ``trained`` that is ``emb`` (by name, or a YAML file's stem), or None."""
    return next((t for t in trained if same_robot(emb.name, t)), None)


@dataclass
class LoadedPolicy:
    """A run folder's models: ``base`` always; ``specialist`` or ``generalist`` by kind."""

    kind: str
    name: str
    """How reports call it: base, specialist, scratch, shared (a residual policy shared by several
    bodies), generalist-physical, generalist-onehot."""
    base: BaseNavigator
    specialist: Specialist | None = None
    generalist: LoadedGeneralist | None = None
    route: str = "planned"
    """The route kind it was trained on (``route_kind``): evaluation and recording use it by default."""


def load(run_dir: str | Path, hint: str = "a base, specialist or generalist run folder") -> LoadedPolicy:
    """Any trained run folder (or checkpoint folder), by the kind its metadata names."""
    ckpt, meta = resolve_checkpoint(run_dir, hint=hint)
    kind = meta.get("kind")
    if kind == "base":
        return LoadedPolicy("base", "base", _base(ckpt, meta), route=route_kind(ckpt, meta))
    if kind == "residual":
        spec = _specialist(ckpt, meta)
        name = "shared" if spec.cfg.shared else "specialist" if spec.cfg.residual else "scratch"
        return LoadedPolicy("residual", name, spec.base, specialist=spec, route=spec.cfg.route)
    if kind == "generalist":
        gen = _generalist(ckpt, meta)
        name = f"generalist-{gen.cfg.embedding}"
        base = load_base_policy(gen.base_path)
        return LoadedPolicy("generalist", name, base, generalist=gen, route=route_kind(ckpt, meta))
    raise CheckpointError(f"{ckpt}: unknown checkpoint kind {kind!r}")
