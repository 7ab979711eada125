"""Run folders: safetensors weights (model, optimizer, RNG) + JSON metadata, written atomically.

Layout of a run folder::

    run/
      config.yaml                resolved config of the run
      checkpoints/step_000500/   model.safetensors, optimizer.safetensors, meta.json
      latest                     name of the newest complete checkpoint folder

No pickle is ever loaded: optimizer state is flattened into tensors plus JSON.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from compass.files import atomic_output


class CheckpointError(ValueError):
    """A checkpoint is missing or unreadable."""


def _flatten_optimizer(
    opt: torch.optim.Optimizer,
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for idx, state in sd["state"].items():
        for key, value in state.items():
            name = f"state.{idx}.{key}"
            if isinstance(value, torch.Tensor):
                tensors[name] = value.detach().cpu().contiguous()
            else:
                scalars[name] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {}
    for name, value in {**tensors, **meta["scalars"]}.items():
        _, idx, key = name.split(".", 2)
        state.setdefault(int(idx), {})[key] = value
    return {"state": dict(sorted(state.items())), "param_groups": meta["param_groups"]}


def save_checkpoint(
    run_dir: str | Path,
    step: int,
    model: nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    meta: dict[str, Any] | None = None,
    extra_tensors: dict[str, torch.Tensor] | None = None,
    keep: int = 3,
) -> Path:
    """Write ``checkpoints/step_<step>`` atomically and point ``latest`` at it."""
    run_dir = Path(run_dir)
    ckpt_root = run_dir / "checkpoints"
    name = f"step_{step:07d}"
    final = ckpt_root / name
    for stale in ckpt_root.glob(".step_*.partial"):  # left by a writer killed without clean-up
        shutil.rmtree(stale, ignore_errors=True)
    with atomic_output(final) as tmp:
        tmp.mkdir()
        save_file(
            {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()},
            str(tmp / "model.safetensors"),
        )
        info: dict[str, Any] = {"step": step, **(meta or {})}
        if optimizer is not None:
            tensors, opt_meta = _flatten_optimizer(optimizer)
            save_file(tensors, str(tmp / "optimizer.safetensors"))
            info["optimizer"] = opt_meta
        extra = dict(extra_tensors or {})
        extra["torch_rng"] = torch.get_rng_state()
        save_file(extra, str(tmp / "extra.safetensors"))
        (tmp / "meta.json").write_text(json.dumps(info, indent=1, default=str))
    with atomic_output(run_dir / "latest") as tmp:
        tmp.write_text(name)
    for old in sorted(p for p in ckpt_root.glob("step_*") if p.is_dir())[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run, or None."""
    run_dir = Path(run_dir)
    pointer = run_dir / "latest"
    if not pointer.is_file():
        return None
    path = run_dir / "checkpoints" / pointer.read_text().strip()
    return path if (path / "meta.json").is_file() else None


def resolve_checkpoint(
    path: str | Path, kind: str | None = None, hint: str = ""
) -> tuple[Path, dict[str, Any]]:
    """A checkpoint folder (given directly, or a run folder's latest) and its metadata.

    With ``kind``, a checkpoint of another kind is refused; ``hint`` says how to make one.
    """
    path = Path(path)
    ckpt = path if (path / "meta.json").is_file() else latest_checkpoint(path)
    if ckpt is None:
        raise CheckpointError(f"{path}: no checkpoint found{f' ({hint})' if hint else ''}")
    meta = read_meta(ckpt)
    if kind is not None and meta.get("kind") != kind:
        raise CheckpointError(f"{ckpt}: not a {kind} checkpoint (kind {meta.get('kind')!r})")
    return ckpt, meta


def weights_digest(ckpt: str | Path) -> str:
    """sha256 of a checkpoint's model weights: the same model wherever its run folder was copied."""
    return hashlib.sha256((Path(ckpt) / "model.safetensors").read_bytes()).hexdigest()


def read_meta(ckpt: str | Path) -> dict[str, Any]:
    """The JSON metadata of a checkpoint folder."""
    path = Path(ckpt) / "meta.json"
    if not path.is_file():
        raise CheckpointError(f"{ckpt}: no meta.json (not a checkpoint folder)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CheckpointError(f"{path}: unreadable metadata ({err.msg})") from err


def load_checkpoint(
    ckpt: str | Path,
    model: nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    restore_rng: bool = False,
) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Load weights (and optimizer / RNG state) from a checkpoint folder; returns (meta, extras)."""
    ckpt = Path(ckpt)
    meta = read_meta(ckpt)
    with _readable(ckpt):
        model.load_state_dict(load_file(str(ckpt / "model.safetensors")))
        extra = load_file(str(ckpt / "extra.safetensors")) if (ckpt / "extra.safetensors").is_file() else {}
        if optimizer is not None:
            tensors = load_file(str(ckpt / "optimizer.safetensors"))
            optimizer.load_state_dict(_unflatten_optimizer(tensors, meta["optimizer"]))
    if restore_rng and "torch_rng" in extra:
        torch.set_rng_state(extra["torch_rng"])
    return meta, extra


def load_weights(ckpt: str | Path, model: nn.Module, prefix: str = "") -> None:
    """Load the weights under ``prefix`` (e.g. ``actor.`` of an actor-critic) into ``model``."""
    ckpt = Path(ckpt)
    with _readable(ckpt):
        weights = load_file(str(ckpt / "model.safetensors"))
        model.load_state_dict({k[len(prefix) :]: v for k, v in weights.items() if k.startswith(prefix)})


@contextmanager
def _readable(ckpt: Path) -> Iterator[None]:
    """Unreadable weights -> one ``CheckpointError`` naming the checkpoint."""
    try:
        yield
    except SafetensorError as err:
        raise CheckpointError(
            f"{ckpt}: a weights file is truncated or corrupt ({str(err).splitlines()[0]})"
        ) from err
    except (OSError, RuntimeError, KeyError) as err:
        raise CheckpointError(f"{ckpt}: cannot load checkpoint ({str(err).splitlines()[0]})") from err
