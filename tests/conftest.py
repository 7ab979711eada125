"""Shared tiny configs, scene helpers and session-scoped trained runs.

The trained runs are built once per session and only read by the tests: a test that trains
or writes further gets its own ``tmp_path`` (resuming or recording into a shared run would
make tests depend on each other's side effects).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
import yaml

from compass import threads
from compass.data.config import RecordCfg, SpecialistRecordCfg
from compass.data.demos import record_demos
from compass.data.specialists import record_specialist
from compass.export import export_onnx
from compass.models.config import WorldModelCfg
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import CameraCfg, SimCfg
from compass.train.config import DistillCfg, ILCfg, ResidualPPOCfg
from compass.train.distill import train_distill
from compass.train.il import train_il
from compass.train.residual_rl import train_residual

_XDIST_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _XDIST_WORKERS > 1:  # ``make test`` runs ``pytest -n 2``: each worker sizes its pools to its share
    os.environ.setdefault(threads.ENV_VAR, str(max(1, threads.available_cpus() // _XDIST_WORKERS)))
# PyTorch's and numba's pools together (one thread, or the worker's share): numba resets the
# OpenMP pool PyTorch shares to its own count at each camera frame (compass.threads)
threads.configure(None if os.environ.get(threads.ENV_VAR, "").strip() else 1)

TINY = WorldModelCfg(
    image_height=32,
    image_width=48,
    channels=(8, 8, 16, 16),
    embed_dim=32,
    speed_dim=8,
    deter_dim=32,
    stoch_dim=8,
    action_embed_dim=8,
    route_hidden=16,
    policy_dim=32,
    attn_heads=2,
    decoder_channels=8,
)
"""The tiny world model every trained test run uses (32 x 48 images)."""
TINY_CAMERA = CameraCfg(TINY.image_height, TINY.image_width)
RECORD = RecordCfg(episodes=4, num_envs=4, pool_size=1, camera_height=32, camera_width=48, scene="office")
"""Four teacher episodes in the office at the tiny model's image size."""
TINY_IL = ILCfg(model=TINY, steps=2, batch_size=2, seq_len=4, eval_every=2, checkpoint_every=2)
"""Two IL steps: a base policy that runs, not one that navigates."""
TINY_RL = ResidualPPOCfg(
    embodiment="h1",
    scene="office",
    num_envs=4,
    pool_size=1,
    steps_per_env=4,
    iterations=1,
    checkpoint_every=1,
)
"""One PPO iteration of an h1 residual specialist in the office."""
TINY_SPECIALIST_DATA = SpecialistRecordCfg(episodes=3, num_envs=3, pool_size=1, scene="office")
TINY_DISTILL = DistillCfg(embedding="physical", steps=30, batch_size=32)
WALL = {"center": [6.0, 6.0, 1.0], "size": [0.2, 8.0, 2.0]}
"""A wall across a 12 x 12 m room at x = 6 with gaps only at its ends (y < 2 and y > 10)."""


def write_scene(path: Path, boxes: list[dict], bounds=(0.0, 0.0, 12.0, 12.0)) -> str:
    """Write a box-list scene YAML and return its path as a string."""
    path.write_text(yaml.safe_dump({"name": path.stem, "bounds": list(bounds), "boxes": boxes}))
    return str(path)


def corridor_scene(tmp_path: Path, obstacle: bool = True) -> str:
    """A 2.4 m wide corridor along x (walls at y = 4.8 and 7.2) with a 0.4 m bin in its middle."""
    boxes = [
        {"center": [6.0, 4.7, 1.0], "size": [12.0, 0.2, 2.0], "class": "wall"},
        {"center": [6.0, 7.3, 1.0], "size": [12.0, 0.2, 2.0], "class": "wall"},
    ]
    if obstacle:
        boxes.append({"center": [6.0, 6.0, 0.3], "size": [0.4, 0.4, 0.6], "class": "low_obstacle"})
    return write_scene(tmp_path / "corridor.yaml", boxes)


def tiny_batch(b: int = 3, t: int = 4, cfg: WorldModelCfg = TINY) -> dict[str, torch.Tensor]:
    """A seeded random IL batch of ``b`` sequences of ``t`` steps at ``cfg``'s image size."""
    g = torch.Generator().manual_seed(0)
    return {
        "rgb": torch.randint(
            0, 255, (b, t, cfg.image_height, cfg.image_width, 3), dtype=torch.uint8, generator=g
        ),
        "semantics": torch.randint(
            0, 8, (b, t, cfg.image_height, cfg.image_width), dtype=torch.uint8, generator=g
        ),
        "speed": torch.randn(b, t, 3, generator=g),
        "route": torch.randn(b, t, 10, 4, generator=g),
        "route_mask": torch.arange(10)[None, None].expand(b, t, 10) < 6,
        "prev_action": torch.randn(b, t, 3, generator=g) * 0.3,
        "action": torch.tanh(torch.randn(b, t, 3, generator=g)),
        "path": torch.randn(b, t, 5, 2, generator=g),
    }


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


@pytest.fixture
def wall_scene(tmp_path: Path) -> str:
    """The 12 x 12 m room split by ``WALL``."""
    return write_scene(tmp_path / "wall.yaml", [WALL])


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``RECORD``'s demonstration file, shared by the session (read only)."""
    return record_demos(RECORD, tmp_path_factory.mktemp("tiny_demos") / "demos.h5")


@pytest.fixture(scope="session")
def tiny_base_run(tmp_path_factory: pytest.TempPathFactory, tiny_demos: Path) -> Path:
    """A ``TINY_IL`` base policy trained on ``tiny_demos``, shared by the session (read only)."""
    return train_il(tiny_demos, tmp_path_factory.mktemp("tiny_base") / "il", TINY_IL, show_progress=False)


@pytest.fixture(scope="session")
def tiny_specialist_run(tmp_path_factory: pytest.TempPathFactory, tiny_base_run: Path) -> Path:
    """A ``TINY_RL`` h1 specialist on ``tiny_base_run``, shared by the session (read only)."""
    out = tmp_path_factory.mktemp("tiny_specialist") / "rl_h1"
    return train_residual(tiny_base_run, out, TINY_RL, show_progress=False)


@pytest.fixture(scope="session")
def tiny_specialist_data(tmp_path_factory: pytest.TempPathFactory, tiny_specialist_run: Path) -> Path:
    """A folder with ``h1.h5``: ``TINY_SPECIALIST_DATA`` episodes of ``tiny_specialist_run``."""
    folder = tmp_path_factory.mktemp("tiny_specialist_data")
    record_specialist(tiny_specialist_run, folder / "h1.h5", TINY_SPECIALIST_DATA)
    return folder


@pytest.fixture(scope="session")
def tiny_generalist_run(tmp_path_factory: pytest.TempPathFactory, tiny_specialist_data: Path) -> Path:
    """A ``TINY_DISTILL`` physical-embedding generalist distilled from ``tiny_specialist_data``."""
    out = tmp_path_factory.mktemp("tiny_generalist") / "gen"
    return train_distill(tiny_specialist_data, out, TINY_DISTILL, show_progress=False)


@pytest.fixture(scope="session")
def tiny_runs(tiny_base_run: Path, tiny_specialist_run: Path, tiny_generalist_run: Path) -> dict[str, Path]:
    """The base, specialist and generalist run folders by kind."""
    return {"base": tiny_base_run, "specialist": tiny_specialist_run, "generalist": tiny_generalist_run}


@pytest.fixture(scope="session")
def tiny_onnx(tmp_path_factory: pytest.TempPathFactory, tiny_runs: dict[str, Path]) -> dict[str, Path]:
    """``tiny_runs`` exported to ONNX (the generalist for h1), by kind."""
    root = tmp_path_factory.mktemp("tiny_onnx")
    return {
        "base": export_onnx(tiny_runs["base"], root / "base.onnx"),
        "specialist": export_onnx(tiny_runs["specialist"], root / "h1.onnx"),
        "generalist": export_onnx(tiny_runs["generalist"], root / "gen_h1.onnx", "h1"),
    }


FIRST = (
    "tests/pipeline/test_pipeline.py",
    "tests/train/test_learner_check.py",
    "tests/test_jobs.py",
    "tests/train/test_distributed.py",
)
"""The files that take longest, in that order: started first, so that ``pytest -n 2`` (``make
test``) runs them beside the rest rather than after it (``--dist loadfile`` keeps each file on
one worker, so its module fixtures are built once)."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Move ``FIRST``'s tests to the front, keeping every other test in collection order."""
    rank = {name: i for i, name in enumerate(FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(FIRST)))


@pytest.fixture(scope="session", autouse=True)
def one_ray_start_per_session():
    """Ray starts once per test process and stops at its end, not after each ``run_jobs`` caller.

    A local Ray start and its first workers cost about 15 s on 2 cores, and five tests start
    one (the pipeline's ``--workers 2`` runs and ``test_jobs``). ``compass.jobs.shutdown`` is a
    no-op until the session ends; Ray's workers get the repository root on their path so they
    can import test modules' job functions.
    """
    from compass import jobs

    root = str(Path(__file__).parents[1])
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])))
        real = jobs.shutdown
        mp.setattr(jobs, "shutdown", lambda: None)
        yield
    real()
