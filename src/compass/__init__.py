"""COMPASS on a laptop: cross-embodiment mobility, CPU first."""

import os as _os

# Waiting OpenMP threads (PyTorch's pool, numba's) spin for a bounded time, then sleep.
# OpenMP's default wait took the cores another process needed: two ``compass`` runs on 2
# cores ran about 10x slower each instead of 2x. Sleeping at once (OMP_WAIT_POLICY=PASSIVE,
# the rule before) made every barrier a futex wake-up: IL training on two threads ran at
# 2.4 steps/s, slower than one thread on one CPU (2.6), against 3.7-4.2 with this spin count
# (benchmarks/contention.py). A busy machine is handled by compass.threads.adapt, which gives
# up threads another process needs. OpenMP reads these when it loads (with torch), so they are
# set here, before anything imports torch; a wait policy or spin count the user set wins.
# (GOMP_SPINCOUNT is GNU libgomp's, which PyTorch's wheels use; KMP_BLOCKTIME=0 makes Intel's
# OpenMP, where a build uses it, sleep at once as before: not measured.)
SPIN_COUNT = "100000"
if "OMP_WAIT_POLICY" not in _os.environ:
    _os.environ.setdefault("GOMP_SPINCOUNT", SPIN_COUNT)
_os.environ.setdefault("KMP_BLOCKTIME", "0")


def _keep_freed_memory() -> None:
    """Let glibc's malloc reuse freed blocks of up to 64 MiB instead of unmapping them.

    By default a block over glibc's (dynamic) mmap threshold is mapped fresh on every
    allocation and unmapped when freed, so each new activation of the base's image encoder
    (12 MiB at 64 envs) pays a page fault per 4 KiB and the kernel's zeroing: the encoder ran
    at about half speed (benchmarks/base_forward.py). Kept in the heap, the same pages serve the next
    step. Only the allocator changes, never a value. Skipped off glibc, where the user tunes
    malloc (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``, ``GLIBC_TUNABLES``), or with
    ``COMPASS_MALLOC=default`` (glibc's own behaviour, for comparison).
    """
    import ctypes
    import sys

    tuned = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")
    if not sys.platform.startswith("linux") or any(k in _os.environ for k in tuned):
        return
    if _os.environ.get("COMPASS_MALLOC", "").strip() == "default":
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    mallopt(m_mmap_threshold, 64 << 20)  # glibc refuses more than half its 64 MiB arena size
    mallopt(m_trim_threshold, 1 << 30)  # hand freed heap back to the OS past 1 GiB only


_keep_freed_memory()

__version__ = "0.1.0"
