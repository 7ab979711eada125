"""Stage 3: distil specialists into one generalist conditioned on an embodiment embedding.

Loss KL(specialist || generalist) of the per-dimension Gaussians (the authors'), or MSE on
the mean (the ablation); data from all episodes or successful ones only (the other ablation).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from compass import threads
from compass.config import ConfigError, save_yaml, to_dict
from compass.data.specialists import load_specialist_data
from compass.models.config import GeneralistCfg
from compass.models.generalist import (
    Generalist,
    gaussian_kl,
)
from compass.policies.loading import GeneralistSpec, embedding_for, route_kind
from compass.policies.runs import latest_checkpoint, read_meta, save_checkpoint, weights_digest
from compass.progress import progress_bar
from compass.sim.bodies import FEATURE_NORM
from compass.sim.embodiments import get_embodiment, same_robot
from compass.train.config import DistillCfg

CANONICAL_ORDER = ("carter", "h1", "g1", "spot")


def dataset_files(data: str | Path | Sequence[str | Path]) -> list[Path]:
    """The specialist datasets of ``data``: a folder's ``*.h5`` files, or the files listed."""
    if isinstance(data, (str, Path)):
        folder = Path(data)
        files = sorted(folder.glob("*.h5"))
        if not files:
            raise ConfigError(f"{folder}: no specialist datasets (*.h5); record them with `compass record`")
        return files
    files = [Path(f) for f in data]
    if not files:
        raise ConfigError("distill: no specialist datasets given")
    for f in files:
        if not f.is_file():
            raise ConfigError(f"{f}: no such specialist dataset; record it with `compass record`")
    return files


def train_distill(
    data: str | Path | Sequence[str | Path],
    out_dir: str | Path,
    cfg: DistillCfg,
    show_progress: bool = True,
) -> Path:
    """Train a generalist on the specialist datasets of ``data`` (but ``cfg.exclude``'s robots).

    ``data``: a folder (its ``*.h5`` files) or a list of dataset files.
    """
    out_dir = Path(out_dir)
    files = dataset_files(data)
    where = str(data) if isinstance(data, (str, Path)) else f"the {len(files)} datasets given"
    torch.manual_seed(cfg.seed)
    parts, names, left_out = [], [], set()
    bases: dict[str, str] = {}  # weights digest -> the first path recorded for it
    routes: set[str] = set()  # the specialists' route kinds
    digests: dict[str, str] = {}  # base path -> its weights digest
    for f in files:
        _, attrs = load_specialist_data(f, ("success",))  # a left-out robot's arrays stay unread
        name = str(attrs["embodiment"])
        if left := {e for e in cfg.exclude if same_robot(e, name)}:
            left_out |= left
            continue
        arrays, _ = load_specialist_data(f)
        keep = arrays["success"] if cfg.data == "good" else np.ones(len(arrays["action"]), bool)
        parts.append((name, {k: torch.from_numpy(v[keep]) for k, v in arrays.items()}))
        names.append(name)
        ckpt = latest_checkpoint(attrs["specialist"]) or Path(attrs["specialist"])
        specialist_meta = read_meta(ckpt)
        base = str(specialist_meta["base"])
        routes.add(route_kind(ckpt, specialist_meta))
        if base not in digests:
            if not Path(base).is_dir():
                raise ConfigError(f"{f}: its specialist's base policy {base} is gone; record it again")
            digests[base] = weights_digest(base)
        bases.setdefault(digests[base], base)
    missing = sorted(set(cfg.exclude) - left_out)
    if missing:
        raise ConfigError(f"exclude: no dataset of '{missing[0]}' in {where} to leave out")
    if not parts:
        raise ConfigError(f"{where}: every dataset is excluded ({', '.join(cfg.exclude)})")
    if len(bases) != 1:
        raise ConfigError(
            f"{where}: specialists were trained on different base policies: {sorted(bases.values())}"
        )
    if len(routes) != 1:
        raise ConfigError(f"{where}: specialists were trained on different route kinds: {sorted(routes)}")
    trained = [n for n in CANONICAL_ORDER if n in names] + sorted(
        n for n in names if n not in CANONICAL_ORDER
    )
    p_hat = torch.cat([p["p_hat"] for _, p in parts])
    mean_t = torch.cat([p["action"] for _, p in parts])
    std_t = torch.cat([p["action_std"] for _, p in parts]).clamp_min(1e-3)
    emb = torch.cat(
        [
            embedding_for(get_embodiment(n), cfg.embedding, trained).expand(len(p["action"]), -1)
            for n, p in parts
        ]
    )
    if len(p_hat) == 0:
        raise ConfigError(f"{where}: no rows left after the '{cfg.data}' filter")
    model = Generalist(
        GeneralistCfg(
            input_dim=p_hat.shape[1],
            embedding=cfg.embedding,
            hidden=cfg.hidden,
            trained=len(trained),
            condition=cfg.condition,
        )
    )
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=max(1, cfg.steps // 4), gamma=0.5)
    g = torch.Generator().manual_seed(cfg.seed)
    noise_g = torch.Generator().manual_seed(cfg.seed + 1)  # batches do not depend on the noise
    bar = progress_bar(
        range(cfg.steps),
        show=show_progress,
        desc=f"distill {cfg.embedding}/{cfg.loss}/{cfg.data}",
    )
    for _ in bar:
        threads.adapt()
        idx = torch.randint(len(p_hat), (cfg.batch_size,), generator=g)
        e = emb[idx]
        if cfg.embedding_noise > 0.0:
            e = e + cfg.embedding_noise * torch.randn(e.shape, generator=noise_g)
        mu_s, sigma_s = model(p_hat[idx], e)
        if cfg.loss == "kl":
            loss = gaussian_kl(mean_t[idx], std_t[idx], mu_s, sigma_s).mean()
        else:
            loss = ((mu_s - mean_t[idx]) ** 2).sum(-1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        bar.set_postfix(loss=f"{float(loss.detach()):.4f}", refresh=False)
    meta = {
        "kind": "generalist",
        "spec": to_dict(GeneralistSpec(cfg.embedding, tuple(cfg.hidden), int(p_hat.shape[1]), cfg.condition)),
        "config": to_dict(cfg),
        "trained": trained,
        "input_dim": int(p_hat.shape[1]),
        "base": next(iter(bases.values())),
        "rows": int(len(p_hat)),
        "route": next(iter(routes)),
    }
    if cfg.embedding == "physical":
        meta["physical_norm"] = FEATURE_NORM
    out_dir.mkdir(parents=True, exist_ok=True)
    data_cfg = str(data) if isinstance(data, (str, Path)) else [str(f) for f in files]
    save_yaml({"distill": cfg, "data": data_cfg}, out_dir / "config.yaml")
    save_checkpoint(out_dir, cfg.steps, model, opt, meta)
    return out_dir
