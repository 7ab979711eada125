"""One home for the thread pools (``compass.threads``)."""

from __future__ import annotations

import os

import numba
import numpy as np
import pytest
import torch

import compass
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


def test_a_camera_frame_keeps_the_configured_pools_and_fixed_restores_them():
    from compass.sim import _kernels

    def frame() -> None:  # one parallel numba launch, as each camera render makes
        rays, pos, rot = np.ones((8, 3)), np.zeros((4, 3)), np.tile(np.eye(3), (4, 1, 1))
        _kernels.world_rays_kernel(rays, pos, rot, np.zeros((32, 3)), np.zeros((32, 3)))

    before = torch.get_num_threads(), numba.get_num_threads(), threads._configured, threads._fixed
    with threads.fixed(1) as n:
        frame()
        assert n == 1 and torch.get_num_threads() == 1 and numba.get_num_threads() == 1
        assert threads.adapt() == 1  # fixed: never adapted
    assert (torch.get_num_threads(), numba.get_num_threads(), threads._configured, threads._fixed) == before


def test_the_cpus_are_the_affinity_mask():
    assert threads.available_cpus() == len(os.sched_getaffinity(0))


@pytest.mark.parametrize(
    ("user", "spin_count"),
    [
        ({}, compass.SPIN_COUNT),  # compass's bounded spin
        ({"OMP_WAIT_POLICY": "PASSIVE"}, None),  # the user's policy wins, with its own spin count
        ({"GOMP_SPINCOUNT": "5"}, "5"),  # the user's spin count wins
    ],
)
def test_waiting_threads_spin_a_bounded_time_unless_the_user_chose(user, spin_count):
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    code = "import os, compass; print(os.environ.get('GOMP_SPINCOUNT'))"
    out = subprocess.run([sys.executable, "-c", code], env={**env, **user}, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(spin_count)


def test_adapt_gives_torch_threads_up_to_other_running_work_unless_the_count_is_fixed(monkeypatch):
    before, numba_before = torch.get_num_threads(), numba.get_num_threads()
    try:
        monkeypatch.delenv(threads.ENV_VAR, raising=False)
        monkeypatch.setattr(threads, "available_cpus", lambda: 4)
        assert threads.configure() == 4 and torch.get_num_threads() == 4
        busy = {"others": 1}
        monkeypatch.setattr(threads, "busy_elsewhere", lambda: busy["others"])
        threads._checked_at = -float("inf")
        assert threads.adapt() == 3 and torch.get_num_threads() == 3  # one CPU is taken elsewhere
        busy["others"] = 3
        assert threads.adapt() == 3  # looked less than ADAPT_EVERY_S ago: unchanged
        threads._checked_at = -float("inf")
        assert threads.adapt() == 1 and torch.get_num_threads() == 1  # never below one
        assert numba.get_num_threads() == 1  # numba's pool follows
        busy["others"] = 0
        threads._checked_at = -float("inf")
        assert threads.adapt() == 4 and torch.get_num_threads() == 4  # the machine is free again
        threads.configure(4)  # --threads 4: the user fixed it
        busy["others"] = 2
        threads._checked_at = -float("inf")
        assert threads.adapt() == 4 and torch.get_num_threads() == 4
    finally:
        torch.set_num_threads(before)
        numba.set_num_threads(numba_before)
        threads._configured = None
        threads._fixed = False


def test_busy_elsewhere_sees_a_busy_process_and_not_this_one():
    import subprocess
    import sys
    import time

    threads.busy_elsewhere()
    t0 = time.process_time()
    while time.process_time() - t0 < 0.5:  # this process busy: not "elsewhere"
        pass
    own = threads.busy_elsewhere()
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.2)
        threads.busy_elsewhere()
        time.sleep(1.0)
        hogged = threads.busy_elsewhere()
    finally:
        hog.kill()
        hog.wait()
    assert own is not None and hogged is not None
    assert hogged > own + 0.3  # the busy loop used a good part of a core while this one slept


def test_the_machine_is_named_with_its_cpu_generation(tmp_path, monkeypatch):
    info = tmp_path / "cpuinfo"
    cpu = "processor\t: {n}\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\n\n"
    info.write_text(cpu.format(n=0) + cpu.format(n=1).replace("26", "25"))
    monkeypatch.setattr(threads, "CPUINFO", info)
    assert (
        threads.machine_summary() == f"{os.cpu_count()} cores, AMD EPYC (family 26 model 2)"
    )  # the first CPU's
    info.write_text("processor\t: 0\nmodel name\t: Some CPU\n")
    assert threads.machine_summary() == f"{os.cpu_count()} cores, Some CPU"
