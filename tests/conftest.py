from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from compass.sim.env import NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg

torch.set_num_threads(1)


def write_scene(path: Path, boxes: list[dict], bounds=(0.0, 0.0, 12.0, 12.0)) -> str:
    """Write a box-list scene YAML and return its path as a string."""
    path.write_text(yaml.safe_dump({"name": path.stem, "bounds": list(bounds), "boxes": boxes}))
    return str(path)


def make_env(scene: str, embodiment: str = "carter", n: int = 1, **kw) -> NavVecEnv:
    """A small env on a given scene with a tiny camera."""
    cfg = SimCfg(
        num_envs=n,
        scene=scene,
        embodiment=embodiment,
        pool_size=kw.pop("pool_size", 1),
        camera=kw.pop("camera", CameraCfg(height=16, width=24)),
        **kw,
    )
    return NavVecEnv(cfg)


@pytest.fixture
def open_scene(tmp_path: Path) -> str:
    """An empty 12 x 12 m room."""
    return write_scene(tmp_path / "open.yaml", [])


@pytest.fixture(scope="session")
def tiny_base_run(tmp_path_factory) -> Path:
    """A 2-step base policy of the tiny model on 4 office demonstrations, shared by the session."""
    from compass.data.demos import record_demos
    from compass.train.il import ILCfg, train_il
    from test_stage1 import RECORD, TINY

    root = tmp_path_factory.mktemp("tiny_base")
    cfg = ILCfg(model=TINY, steps=2, batch_size=2, seq_len=4, eval_every=2, checkpoint_every=2)
    return train_il(record_demos(RECORD, root / "demos.h5"), root / "il", cfg, show_progress=False)
