"""One specialist across processes: data-parallel residual PPO on 2 gloo ranks."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from safetensors.torch import load_file

from compass.policies.runs import latest_checkpoint, read_meta
from compass.train.config import ResidualPPOCfg
from compass.train.distributed import RANK_SEED_STRIDE, Rank, launch
from compass.train.residual_rl import train_residual


@pytest.fixture
def base_run(tiny_base_run):
    return tiny_base_run


def _weights(run):
    return load_file(str(latest_checkpoint(run) / "model.safetensors"))


def test_rank_seeds_and_rsl_rl_config():
    assert Rank().seed(7) == 7 and Rank().multi_gpu_cfg() is None and Rank().main
    assert Rank(1, 2).seed(7) == 7 + RANK_SEED_STRIDE and not Rank(1, 2).main
    assert Rank(1, 2).multi_gpu_cfg() == {"global_rank": 1, "local_rank": 1, "world_size": 2}


def test_two_ranks_train_one_specialist_with_averaged_gradients(base_run, open_scene, tmp_path):
    cfg = ResidualPPOCfg(
        embodiment="h1",
        scene=open_scene,
        num_envs=4,
        pool_size=1,
        steps_per_env=8,
        iterations=2,
        checkpoint_every=1,
    )
    two = launch(base_run, tmp_path / "two", cfg, nproc=2)  # raises if the ranks' weights end apart
    meta = read_meta(latest_checkpoint(two))
    assert meta["step"] == 2 and meta["world_size"] == 2
    assert meta["env_steps"] == 2 * 2 * 8 * 4  # iterations x ranks x steps x envs
    assert sorted(p.name for p in (two / "checkpoints").iterdir()) == ["step_0000001", "step_0000002"]
    one = train_residual(base_run, tmp_path / "one", cfg, show_progress=False)
    w2, w1 = _weights(two), _weights(one)
    trained = [k for k in w1 if not k.startswith("actor.base.")]
    # rank 1's envs change the averaged gradient: not the one-rank run
    assert any(not torch.equal(w2[k], w1[k]) for k in trained)
    # resuming a 2-rank run continues at its step
    launch(base_run, two, dataclasses.replace(cfg, iterations=3), nproc=2)
    assert read_meta(latest_checkpoint(two))["env_steps"] == 3 * 2 * 8 * 4
