"""One home for the thread pools (``compass.threads``)."""

from __future__ import annotations

import os

import numba
import numpy as np
import pytest
import torch

from compass import threads
from compass.sim.raycast import build_world, make_ray_engine
from compass.sim.scenes import make_scene


def test_configure_sizes_every_pool_and_restores(monkeypatch):
    before = torch.get_num_threads(), numba.get_num_threads()
    try:
        assert threads.configure(1) == 1
        assert torch.get_num_threads() == 1 and numba.get_num_threads() == 1
        assert threads.pool_threads() == 1
        engine = make_ray_engine(build_world([make_scene("office", np.random.default_rng(0))]))
        assert engine.num_threads == 1  # the ray engine's pool follows too
        engine.close()
        monkeypatch.setenv(threads.ENV_VAR, "2")
        assert threads.requested_threads() == 2
        monkeypatch.setenv(threads.ENV_VAR, "many")
        with pytest.raises(ValueError, match="COMPASS_THREADS"):
            threads.requested_threads()
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])
        threads._configured = None


def test_the_cpus_are_the_affinity_mask_and_waiting_threads_sleep():
    assert threads.available_cpus() == len(os.sched_getaffinity(0))
    assert os.environ["OMP_WAIT_POLICY"]  # set when compass was imported (PASSIVE unless the user chose)
