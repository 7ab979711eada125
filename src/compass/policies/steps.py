"""The base, a specialist and a generalist as one control step each, with explicit state (for ONNX).

Every exported graph has the same interface, with the recurrent world-model state as
explicit inputs and outputs so that the caller (``compass.runtime.Navigator``, a ROS 2
node, a C++ program) owns it:

=================  ================  =========  ===============================================
name               shape             dtype      meaning
=================  ================  =========  ===============================================
``rgb``            (B, H, W, 3)      uint8      camera image, 0-255
``speed``          (B, 3)            float32    measured body velocity (vx m/s, vy m/s, wz rad/s)
``route``          (B, 10, 4)        float32    route to the goal in 1 m segments, robot frame,
                                                (start x, start y, end x, end y) in metres
``route_mask``     (B, 10)           bool       which route segments are real
``goal_heading``   (B, 2)            float32    (cos, sin) of goal yaw minus robot yaw
``prev_action``    (B, 3)            float32    last command sent (after clipping)
``h``              (B, deter)        float32    world-model deterministic state (zeros at start)
``z``              (B, stoch)        float32    world-model stochastic state (zeros at start)
``embedding``      (B, E)            float32    generalist only: embodiment embedding
``action``         (B, 3)            float32    output: command (vx m/s, vy m/s, wz rad/s)
``h_out``          (B, deter)        float32    output: next ``h``
``z_out``          (B, stoch)        float32    output: next ``z``
=================  ================  =========  ===============================================

The graph's ``compass`` metadata entry (JSON) says what the model is: kind, embodiment,
image size, state sizes, route layout, the embedding of the exported embodiment, units; a
generalist's also its embedding kind (``embedding_kind``, and ``physical_norm`` for a physical
one), which an estimator (``Navigator(..., estimator=...)``) checks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from rsl_rl.models import MLPModel
from torch import nn

from compass.config import ConfigError, to_dict
from compass.interface import CONTROL_HZ, FORMAT, ROUTE_SEGMENTS, SEGMENT_LENGTH_M, STEP_INPUTS, STEP_OUTPUTS
from compass.models.config import WorldModelCfg
from compass.models.generalist import nearest_trained
from compass.models.world_model import BaseNavigator, WorldState
from compass.policies.compose import compose, residual_input
from compass.policies.loading import embedding_for, load, trained_entry
from compass.sim.bodies import FEATURE_NORM
from compass.sim.embodiments import Embodiment, get_embodiment

__all__ = [
    "FORMAT",
    "STEP_INPUTS",
    "STEP_OUTPUTS",
    "BaseStep",
    "GeneralistStep",
    "SpecialistStep",
    "build_step",
]


class BaseStep(nn.Module):
    """One closed-loop step of the base navigator with explicit state."""

    def __init__(self, base: BaseNavigator):
        super().__init__()
        self.base = base

    def core(
        self,
        rgb: torch.Tensor,
        speed: torch.Tensor,
        route: torch.Tensor,
        route_mask: torch.Tensor,
        prev_action: torch.Tensor,
        h: torch.Tensor,
        z: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Base action, policy state p_t and the next (h, z)."""
        out = self.base.step(WorldState(h, z), rgb, speed, route, route_mask, prev_action)
        return out.action, out.policy_state, out.state.h, out.state.z

    def forward(
        self,
        rgb: torch.Tensor,
        speed: torch.Tensor,
        route: torch.Tensor,
        route_mask: torch.Tensor,
        goal_heading: torch.Tensor,
        prev_action: torch.Tensor,
        h: torch.Tensor,
        z: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(action, h_out, z_out); the base ignores ``goal_heading``."""
        action, _, h, z = self.core(rgb, speed, route, route_mask, prev_action, h, z)
        return action, h, z


class SpecialistStep(BaseStep):
    """Base step plus the residual actor's mean on p_hat = [p_t, goal heading]."""

    def __init__(self, base: BaseNavigator, actor: MLPModel, residual: bool):
        super().__init__(base)
        self.normalizer: nn.Module = actor.obs_normalizer
        self.mlp: nn.Module = actor.mlp
        dist = actor.distribution
        self.deterministic = dist.as_deterministic_output_module() if dist is not None else nn.Identity()
        self.residual = residual

    def forward(
        self,
        rgb: torch.Tensor,
        speed: torch.Tensor,
        route: torch.Tensor,
        route_mask: torch.Tensor,
        goal_heading: torch.Tensor,
        prev_action: torch.Tensor,
        h: torch.Tensor,
        z: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(a_base + a_res, h_out, z_out); RL-from-scratch runs output a_res alone."""
        action, policy_state, h, z = self.core(rgb, speed, route, route_mask, prev_action, h, z)
        res = self.deterministic(self.mlp(self.normalizer(residual_input(policy_state, goal_heading))))
        return compose(action, res, self.residual), h, z


class GeneralistStep(BaseStep):
    """Base step, then the generalist's mean on [p_hat, embedding]."""

    def __init__(self, base: BaseNavigator, generalist: nn.Module):
        super().__init__(base)
        self.generalist = generalist

    def forward(  # type: ignore[override]
        self,
        rgb: torch.Tensor,
        speed: torch.Tensor,
        route: torch.Tensor,
        route_mask: torch.Tensor,
        goal_heading: torch.Tensor,
        prev_action: torch.Tensor,
        h: torch.Tensor,
        z: torch.Tensor,
        embedding: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(generalist mean, h_out, z_out)."""
        _, policy_state, h, z = self.core(rgb, speed, route, route_mask, prev_action, h, z)
        mean, _ = self.generalist(residual_input(policy_state, goal_heading), embedding)
        return mean, h, z


def build_step(policy_dir: str | Path, embodiment: str | Path | None) -> tuple[BaseStep, dict[str, Any]]:
    """The exportable step module of a run folder and its metadata (embodiment: name or YAML)."""
    loaded = load(policy_dir)
    step: BaseStep
    info: dict[str, Any] = {}
    emb: Embodiment | None = get_embodiment(embodiment) if embodiment is not None else None
    if loaded.specialist is not None:
        spec = loaded.specialist
        if spec.cfg.shared:
            raise ConfigError(
                f"{policy_dir}: this residual policy is shared by {len(spec.cfg.bodies)} bodies and reads "
                "a body embedding the ONNX step has no input for: export a generalist distilled from it"
            )
        if emb is not None and emb.name != spec.cfg.embodiment:
            raise ConfigError(
                f"{policy_dir}: this specialist was trained for '{spec.cfg.embodiment}', not '{emb.name}'"
            )
        if (extra := spec.cfg.extra_input) is not None:
            raise ConfigError(
                f"{policy_dir}: this specialist's actor also sees {extra}; the ONNX step has no such "
                "input, so it cannot be exported: train it without that input"
            )
        emb = get_embodiment(spec.cfg.embodiment)
        step = SpecialistStep(loaded.base, spec.actor, spec.cfg.residual)
    elif loaded.generalist is not None:
        if emb is None:
            raise ConfigError("exporting a generalist needs --embodiment (its embedding is built in)")
        gen = loaded.generalist
        step = GeneralistStep(loaded.base, gen.model.eval())
        vector = embedding_for(emb, gen.cfg.embedding, gen.trained)
        info = {
            "embedding": [float(v) for v in vector],
            "embedding_kind": gen.cfg.embedding,
            "trained": gen.trained,
        }
        if gen.cfg.embedding == "physical":
            info["physical_norm"] = FEATURE_NORM
        if gen.cfg.embedding == "onehot" and trained_entry(emb, gen.trained) is None:
            info["onehot_slot"] = nearest_trained(emb, gen.trained)
    else:
        step = BaseStep(loaded.base)
        emb = emb or get_embodiment("carter")
    info.update(step_info(loaded.base.cfg, loaded.name, emb, Path(policy_dir)))
    info["route_kind"] = loaded.route
    return step.eval(), info


def step_info(cfg: WorldModelCfg, kind: str, emb: Embodiment, source: Path | None = None) -> dict[str, Any]:
    """The ``compass`` metadata of an exported step (without the generalist's embedding)."""
    return {
        "format": FORMAT,
        "kind": kind,
        "embodiment": emb.name,
        "embodiment_spec": to_dict(emb),
        "image": [cfg.image_height, cfg.image_width],
        "deter_dim": cfg.deter_dim,
        "stoch_dim": cfg.stoch_dim,
        "route_segments": ROUTE_SEGMENTS,
        "segment_length_m": SEGMENT_LENGTH_M,
        "control_hz": CONTROL_HZ,
        "action_units": ["m/s", "m/s", "rad/s"],
        "source": str(source.resolve()) if source is not None else None,
    }


def example_inputs(info: dict[str, Any], batch: int = 1) -> dict[str, torch.Tensor]:
    """Zero-state dummy inputs of the exported interface (``embedding`` for generalists)."""
    hh, ww = info["image"]
    s = info["route_segments"]
    inputs = {
        "rgb": torch.zeros(batch, hh, ww, 3, dtype=torch.uint8),
        "speed": torch.zeros(batch, 3),
        "route": torch.zeros(batch, s, 4),
        "route_mask": torch.ones(batch, s, dtype=torch.bool),
        "goal_heading": torch.tensor([[1.0, 0.0]]).expand(batch, 2).contiguous(),
        "prev_action": torch.zeros(batch, 3),
        "h": torch.zeros(batch, info["deter_dim"]),
        "z": torch.zeros(batch, info["stoch_dim"]),
    }
    if "embedding" in info:
        inputs["embedding"] = torch.tensor([info["embedding"]]).expand(batch, -1).contiguous()
    return inputs
