"""One home for the thread pools: how many threads PyTorch, numba and the ray engine use.

Each pool used to assume it owned every core. ``configure`` sizes them all from the CPUs
this process may use (its affinity mask, so ``taskset`` and container CPU sets count), or
from ``--threads N`` / ``COMPASS_THREADS``; waiting threads sleep instead of spinning (set in
``compass/__init__.py``, before OpenMP loads). ONNX Runtime sessions (``Navigator``) take
their own ``threads`` argument, 1 by default: one control step is small.
"""

from __future__ import annotations

import os

ENV_VAR = "COMPASS_THREADS"
_configured: int | None = None


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask; ``os.cpu_count`` where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def requested_threads(threads: int | None = None) -> int:
    """``threads`` if given, else ``COMPASS_THREADS``, else the available CPUs."""
    if threads is None:
        raw = os.environ.get(ENV_VAR, "").strip()
        if raw:
            try:
                threads = int(raw)
            except ValueError:
                raise ValueError(f"{ENV_VAR}={raw!r}: expected a whole number of threads >= 1") from None
        else:
            threads = available_cpus()
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    return threads


def configure(threads: int | None = None) -> int:
    """Size PyTorch's intra-op pool, numba's pool and the ray engine's to ``threads``; returns it."""
    global _configured
    import numba
    import torch

    n = requested_threads(threads)
    torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(1)  # the project runs no parallel torch graphs
    except RuntimeError:  # only settable before the first parallel work; already done
        pass
    numba.set_num_threads(min(n, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    _configured = n
    return n


def pool_threads() -> int:
    """Threads a pool of this process should use (``configure``'s value, else the CPUs)."""
    return _configured if _configured is not None else requested_threads()


def share(parts: int) -> int:
    """Threads for each of ``parts`` jobs or ranks side by side: an equal share, at least one."""
    return max(1, pool_threads() // parts)
