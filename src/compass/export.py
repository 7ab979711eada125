"""ONNX export of the base, a specialist and the generalist, one control step per call.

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
image size, state sizes, route layout, the embedding of the exported embodiment, units.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import torch
from rsl_rl.models import MLPModel
from torch import nn

from compass.config import ConfigError, to_dict
from compass.models.world_model import BaseNavigator, WorldModelCfg, WorldState
from compass.sim.embodiments import Embodiment, get_embodiment

OPSET = 17
FORMAT = "compass-nav/onnx-1"
STEP_INPUTS = ("rgb", "speed", "route", "route_mask", "goal_heading", "prev_action", "h", "z")
STEP_OUTPUTS = ("action", "h_out", "z_out")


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
        p_hat = torch.cat([policy_state, goal_heading], -1)
        res = self.deterministic(self.mlp(self.normalizer(p_hat)))
        return (action + res if self.residual else res), h, z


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
        mean, _ = self.generalist(torch.cat([policy_state, goal_heading], -1), embedding)
        return mean, h, z


def build_step(policy_dir: str | Path, embodiment: str | Path | None) -> tuple[BaseStep, dict[str, Any]]:
    """The exportable step module of a run folder and its metadata (embodiment: name or YAML)."""
    from compass.train.checkpoint import CheckpointError, resolve_checkpoint

    _, meta = resolve_checkpoint(policy_dir, hint="a base, specialist or generalist run folder")
    kind = meta.get("kind")
    step: BaseStep
    info: dict[str, Any] = {}
    emb: Embodiment | None = get_embodiment(embodiment) if embodiment is not None else None
    if kind == "base":
        from compass.train.il import load_base_policy

        base = load_base_policy(policy_dir)
        step, name = BaseStep(base), "base"
        emb = emb or get_embodiment("carter")
    elif kind == "residual":
        from compass.train.residual_rl import load_specialist

        spec = load_specialist(policy_dir)
        base = spec.base
        if emb is not None and emb.name != spec.cfg.embodiment:
            raise ConfigError(
                f"{policy_dir}: this specialist was trained for '{spec.cfg.embodiment}', not '{emb.name}'"
            )
        emb = get_embodiment(spec.cfg.embodiment)
        step = SpecialistStep(base, spec.actor, spec.cfg.residual)
        name = "specialist" if spec.cfg.residual else "scratch"
    elif kind == "generalist":
        from compass.train.distill import embedding_for, load_generalist
        from compass.train.il import load_base_policy

        if emb is None:
            raise ConfigError("exporting a generalist needs --embodiment (its embedding is built in)")
        gen = load_generalist(policy_dir)
        base = load_base_policy(gen.base_path)
        step, name = GeneralistStep(base, gen.model.eval()), f"generalist-{gen.cfg.embedding}"
        vector = embedding_for(emb, gen.cfg.embedding, gen.trained)
        info = {"embedding": [float(v) for v in vector], "trained": gen.trained}
        if gen.cfg.embedding == "onehot" and emb.name not in gen.trained:
            from compass.models.generalist import nearest_trained

            info["onehot_slot"] = nearest_trained(emb, [get_embodiment(t) for t in gen.trained])
    else:
        raise CheckpointError(f"{policy_dir}: unknown checkpoint kind {kind!r}")
    info.update(step_info(base.cfg, name, emb, Path(policy_dir)))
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
        "route_segments": 10,
        "segment_length_m": 1.0,
        "control_hz": 10.0,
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


def export_onnx(
    policy_dir: str | Path, out: str | Path, embodiment: str | Path | None = None, opset: int = OPSET
) -> Path:
    """Export a run folder's policy step to ONNX (dynamic batch axis) with ``compass`` metadata."""
    out = Path(out)
    if out.suffix != ".onnx":
        raise ConfigError(f"{out}: the output should end in .onnx")
    if opset < 17:
        raise ConfigError(f"opset {opset}: need >= 17")
    step, info = build_step(policy_dir, embodiment)
    return write_onnx(step, info, out, opset)


def write_onnx(step: BaseStep, info: dict[str, Any], out: str | Path, opset: int = OPSET) -> Path:
    """Trace ``step`` to ``out`` (atomically) and attach ``info`` as the ``compass`` metadata."""
    import onnx

    out = Path(out)
    inputs = example_inputs(info)
    names = list(inputs)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.onnx")
    fastpath = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)  # the fused attention kernel has no ONNX symbolic
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer chatter about shape checks baked in as constants
            torch.onnx.export(
                step,
                tuple(inputs.values()),
                str(tmp),
                input_names=names,
                output_names=list(STEP_OUTPUTS),
                opset_version=opset,
                dynamic_axes={n: {0: "batch"} for n in [*names, *STEP_OUTPUTS]},
                dynamo=False,
            )
    finally:
        torch.backends.mha.set_fastpath_enabled(fastpath)
    model = onnx.load(str(tmp))
    onnx.helper.set_model_props(model, {"compass": json.dumps(info)})
    onnx.checker.check_model(model)
    onnx.save(model, str(tmp))
    tmp.replace(out)
    return out
