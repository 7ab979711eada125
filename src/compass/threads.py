"""One home for the thread pools: how many threads PyTorch, numba and the ray engine use.

Each pool used to assume it owned every core. ``configure`` sizes them all from the CPUs
this process may use (its affinity mask, so ``taskset`` and container CPU sets count), or
from ``--threads N`` / ``COMPASS_THREADS``; waiting OpenMP threads spin a bounded time, then
sleep (``compass.SPIN_COUNT``, set in ``compass/__init__.py`` before OpenMP loads), and
``adapt`` gives PyTorch's and numba's pools up to other busy processes (the ray engine's is
sized once). ONNX Runtime sessions (``Navigator``) take their own ``threads`` argument, 1 by
default: one control step is small.

PyTorch and numba are always sized together. numba's ``omp`` threading layer shares OpenMP
(libgomp) with PyTorch and sets the OpenMP team size to numba's own count at every parallel
launch (each camera render), so ``torch.set_num_threads(1)`` alone lasted until the first
frame: PyTorch then ran on numba's default of every CPU, and a run's numbers depended on
whether something earlier in the process had called ``configure`` (the learner test drew
another small base alone than in the suite, docs/experiments.md). Use ``configure`` or
``fixed``, never one pool's own setter.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ENV_VAR = "COMPASS_THREADS"
_configured: int | None = None
_fixed = False
"""``configure`` was given a count (``--threads``): never adapted (nor is ``COMPASS_THREADS``)."""
_checked_at = -float("inf")
ADAPT_EVERY_S = 2.0
CPUINFO = Path("/proc/cpuinfo")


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
    global _configured, _fixed
    import numba
    import torch

    _fixed = threads is not None
    n = requested_threads(threads)
    torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(1)  # the project runs no parallel torch graphs
    except RuntimeError:  # only settable before the first parallel work; already done
        pass
    numba.set_num_threads(min(n, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    _configured = n
    return n


@contextmanager
def fixed(threads: int) -> Iterator[int]:
    """``configure(threads)`` for the ``with`` block, then the pools and settings as they were."""
    global _configured, _fixed
    import numba
    import torch

    saved = _configured, _fixed, torch.get_num_threads(), numba.get_num_threads()
    try:
        yield configure(threads)
    finally:
        _configured, _fixed = saved[0], saved[1]
        torch.set_num_threads(saved[2])
        numba.set_num_threads(saved[3])


def pool_threads() -> int:
    """Threads a pool of this process should use (``configure``'s value, else the CPUs)."""
    return _configured if _configured is not None else requested_threads()


def share(parts: int) -> int:
    """Threads for each of ``parts`` jobs or ranks side by side: an equal share, at least one."""
    return max(1, pool_threads() // parts)


def _cpu_sample() -> tuple[float, int, int] | None:
    """(time, busy ticks of this process's CPUs, this process's own ticks); None off Linux."""
    import time

    try:
        cpus = {f"cpu{c}" for c in os.sched_getaffinity(0)}
        with open("/proc/stat") as f:
            rows = [line.split() for line in f if line.startswith("cpu")]
        with open("/proc/self/stat") as f:
            own = f.read().rsplit(")", 1)[1].split()
    except (AttributeError, OSError):
        return None
    # user nice system idle iowait irq softirq steal ...: busy = user + nice + system + irq + softirq
    busy = sum(int(r[1]) + int(r[2]) + int(r[3]) + int(r[6]) + int(r[7]) for r in rows if r[0] in cpus)
    return time.monotonic(), busy, int(own[11]) + int(own[12])  # utime + stime


_last_sample: tuple[float, int, int] | None = None


def busy_elsewhere() -> float | None:
    """Cores that other processes kept busy since the last call (None on the first call).

    The CPU time of this process's CPUs (/proc/stat) less this process's own (/proc/self/stat)
    over the interval. A use rate, not a count of tasks ready to run: the rule before counted
    ``procs_running``, where this process's own threads and the short wake-ups of idle daemons
    (a Ray instance's raylet and workers) showed as other work, and IL steps beside an idle
    Ray instance ran at 1.5 threads of 2 (``benchmarks/adaptive_threads.py --ray``).
    """
    global _last_sample
    sample = _cpu_sample()
    last, _last_sample = _last_sample, sample
    if sample is None or last is None or sample[0] <= last[0]:
        return None
    ticks = os.sysconf("SC_CLK_TCK")
    others = (sample[1] - last[1]) - (sample[2] - last[2])
    return max(0.0, others / ticks / (sample[0] - last[0]))


def adapt() -> int:
    """Resize PyTorch's and numba's pools to the CPUs other running work leaves free; returns the size.

    Call it from the main thread: numba's count is per calling thread, PyTorch's per process.

    Every long loop (IL training, PPO, distillation, demonstrations, recording, evaluation)
    calls this each step; it looks at most every ``ADAPT_EVERY_S``. Waiting threads spin a
    while before they sleep (``compass.SPIN_COUNT``), so two processes whose pools each
    claim both cores of two ran 7x slower each (closed-loop evaluation beside a twin of
    itself, ``benchmarks/contention.py``) until they gave threads up here. An OpenMP team of
    two on a machine where another process holds one of the two cores waits at every barrier
    for its descheduled half (IL ran 1.5-1.7x slower beside one busy process where a fair
    share predicts 1.1-1.3x); one thread does not wait.
    A count the user fixed (``--threads``, ``COMPASS_THREADS``) is kept, so runs with a fixed
    count stay bit-for-bit reproducible whatever else the machine runs.
    """
    global _checked_at
    import time

    import torch

    full = pool_threads()
    if _fixed or os.environ.get(ENV_VAR, "").strip() or full <= 1:
        return full
    now = time.monotonic()
    if now - _checked_at >= ADAPT_EVERY_S:
        _checked_at = now
        others = busy_elsewhere()
        if others is None:  # the first look: nothing to compare with yet
            return torch.get_num_threads()
        want = max(1, min(full, available_cpus() - int(others + 0.5)))
        if want != torch.get_num_threads():
            import numba

            torch.set_num_threads(want)
            numba.set_num_threads(min(want, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    return torch.get_num_threads()


def machine_summary() -> str:
    """``"<cores> cores, <CPU model> (family F model M)"``: what run records and benchmarks name the machine by.

    The family and model numbers tell CPU generations apart where the model name does not (a
    VM's "AMD EPYC" is a Zen 3 at family 25 and a Zen 5 at family 26, about 1.8x apart here).
    """
    import platform

    cpu = platform.processor() or platform.machine()
    if CPUINFO.is_file():
        fields: dict[str, str] = {}
        for ln in CPUINFO.read_text().splitlines():
            key, sep, value = ln.partition(":")
            if sep and key.strip() not in fields:  # the first CPU's entry
                fields[key.strip()] = value.strip()
        cpu = fields.get("model name", cpu)
        if "cpu family" in fields and "model" in fields:
            cpu += f" (family {fields['cpu family']} model {fields['model']})"
    return f"{os.cpu_count()} cores, {cpu}"
