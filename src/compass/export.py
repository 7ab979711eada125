"""ONNX export: a run folder's policy as one control step per call (``compass export``).

The graph's interface (inputs, outputs, the ``compass`` metadata entry) is documented in
``compass.policies.steps``, which builds the step modules.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import torch

from compass.config import ConfigError
from compass.files import atomic_output
from compass.policies.steps import STEP_OUTPUTS, BaseStep, build_step, example_inputs

OPSET = 17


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
    return trace_onnx(step, example_inputs(info), list(STEP_OUTPUTS), info, out, opset)


def export_estimator(
    model: torch.nn.Module, out: str | Path, info: dict[str, Any], opset: int = OPSET
) -> Path:
    """A body estimator as ONNX: ``history`` (B, HISTORY, 6) -> ``features`` (B, estimated)."""
    from compass.sim.estimation import HISTORY

    return trace_onnx(model, {"history": torch.zeros(2, HISTORY, 6)}, ["features"], info, out, opset)


def trace_onnx(
    module: torch.nn.Module,
    inputs: dict[str, torch.Tensor],
    outputs: list[str],
    info: dict[str, Any],
    out: str | Path,
    opset: int = OPSET,
) -> Path:
    """Trace ``module`` on ``inputs`` to ``out`` (atomically, dynamic batch) with ``info`` as metadata."""
    import onnx

    out = Path(out)
    names = list(inputs)
    fastpath = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)  # the fused attention kernel has no ONNX symbolic
    with atomic_output(out) as tmp:
        try:
            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # tracer chatter about shape checks baked in as constants
                torch.onnx.export(
                    module,
                    tuple(inputs.values()),
                    str(tmp),
                    input_names=names,
                    output_names=outputs,
                    opset_version=opset,
                    dynamic_axes={n: {0: "batch"} for n in [*names, *outputs]},
                    dynamo=False,
                )
        finally:
            torch.backends.mha.set_fastpath_enabled(fastpath)
        model = onnx.load(str(tmp))
        onnx.helper.set_model_props(model, {"compass": json.dumps(info)})
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))
    return out
