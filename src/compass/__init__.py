"""COMPASS on a laptop: cross-embodiment mobility, CPU first."""

import os as _os

# Thread pools that wait must sleep, not spin: a spinning OpenMP pool (PyTorch's, numba's)
# takes the cores another process needs, which made two ``compass`` runs on 2 cores about
# 10x slower each instead of 2x. OpenMP reads these when it loads (with torch), so they are
# set here, before anything imports torch; a value the user set wins. See compass.threads.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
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
