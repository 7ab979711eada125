"""Independent jobs of a stage: in this process, or as Ray tasks on a local instance or a cluster.

A pipeline stage is a list of :class:`Job` s that do not depend on each other (one specialist
per robot, one evaluation cell, one specialist dataset). :func:`run_jobs` runs them one after
another in this process (``Workers(1)``, or Ray not installed) or as Ray tasks
(``Workers(n)``; ``address`` joins an existing cluster, else a local instance with ``n``
CPUs' worth of slots is started). Each task asks Ray for ``threads`` CPUs and sizes its own
thread pools to that (``compass.threads.configure``), so two jobs on two cores do not fight
over both. A job writes its own outputs and checkpoints, exactly as it does in-process, and
resumes from them: a task whose worker dies is retried by Ray (``MAX_RETRIES``) and picks up
where its checkpoint left off. Results come back to the caller, which merges them (e.g. an
evaluation cell into its result file) as each job finishes.

With the same thread count per job, a parallel run computes what the serial run computes:
every job seeds itself and reads only files written by earlier stages.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from compass.threads import share

MAX_RETRIES = 2
"""Times Ray reruns a task whose worker process died (a job resumes from its checkpoint)."""


@dataclass(frozen=True)
class Job:
    """One independent piece of work: ``fn(*args)``, with ``fn`` a module-level function."""

    label: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Workers:
    """Where jobs run: ``count`` at a time, each with ``threads`` threads.

    ``count`` 1 runs in this process (today's path). ``threads`` None gives each job an
    equal share of this process's threads (``--threads`` / ``COMPASS_THREADS`` / its CPUs),
    at least one. ``address`` is a Ray cluster's address (``ray start --head`` prints it);
    None starts a local Ray instance.
    """

    count: int = 1
    address: str | None = None
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"--workers must be >= 1, got {self.count}")
        if self.threads is not None and self.threads < 1:
            raise ValueError(f"threads per job must be >= 1, got {self.threads}")

    @property
    def parallel(self) -> bool:
        """Whether jobs go to Ray (more than one worker, or a cluster address)."""
        return self.count > 1 or self.address is not None

    def job_threads(self) -> int:
        """Threads (and Ray CPUs) per job."""
        return self.threads if self.threads is not None else share(self.count)


def ray_installed() -> bool:
    """Whether the optional ``ray`` package is importable (``pip install -e '.[ray]'``)."""
    return importlib.util.find_spec("ray") is not None


def resolve(workers: Workers) -> Workers:
    """``workers``, or one in-process worker (with a line saying why) when Ray is missing."""
    if workers.parallel and not ray_installed():
        print(
            f"--workers {workers.count}: Ray is not installed (pip install -e '.[ray]'); running in-process"
        )
        return Workers(1, threads=workers.threads)
    return workers


def _call(fn: Callable[..., Any], args: tuple[Any, ...], threads: int) -> Any:
    """Body of a Ray task: size this worker's pools, then run the job."""
    from compass import threads as pools

    pools.configure(threads)
    return fn(*args)


_ray_started_here = False
os.environ.setdefault("RAY_DEDUP_LOGS", "0")
"""Every job's progress bar in the log, not "[repeated 2x across cluster]" and Ray's advice
(Ray reads it when ``ray`` is first imported, which only this module does)."""


def start(workers: Workers) -> None:
    """Start (or join) Ray for ``workers`` unless this process already has it."""
    global _ray_started_here
    import ray

    if ray.is_initialized():
        return
    if not sys.stdout.isatty():  # a log file: "(rl h1 pid=...)" without colour codes round it
        os.environ.setdefault("RAY_COLOR_PREFIX", "0")
    common: dict[str, Any] = {"include_dashboard": False, "logging_level": "WARNING", "log_to_driver": True}
    if workers.address is not None:
        ray.init(address=workers.address, **common)
    else:
        ray.init(
            num_cpus=workers.count * workers.job_threads(),
            object_store_memory=256 * 1024**2,  # results are small dicts; checkpoints go to disk
            **common,
        )
    _ray_started_here = True


def shutdown() -> None:
    """Stop the local Ray instance this process started (a no-op otherwise)."""
    global _ray_started_here
    if _ray_started_here:
        import ray

        ray.shutdown()
        _ray_started_here = False


def run_jobs(
    jobs: Sequence[Job],
    workers: Workers | None = None,
    on_result: Callable[[Job, Any], object] | None = None,
    stage: str = "jobs",
) -> list[Any]:
    """Run ``jobs``; returns their results in job order.

    ``on_result(job, result)`` is called in this process as each job finishes (in
    completion order when parallel), so the caller can merge results and keep resume
    points. The first job that raises stops the run: the rest are cancelled and its
    exception is raised here (as its own type, so a ``ConfigError`` stays one line).
    """
    workers = resolve(workers or Workers())
    if not workers.parallel:
        out = []
        for job in jobs:
            result = job.fn(*job.args)
            if on_result is not None:
                on_result(job, result)
            out.append(result)
        return out
    if not jobs:
        return []
    import ray

    start(workers)
    threads = workers.job_threads()
    cpus = ray.cluster_resources().get("CPU", 0)
    if cpus < threads:  # the job could never be scheduled: Ray would wait for ever
        raise RuntimeError(
            f"{stage}: each job asks for {threads} CPUs but the Ray cluster has {cpus:g}; "
            "pass --workers with fewer threads per job, or a larger cluster"
        )
    task = ray.remote(num_cpus=threads, max_retries=MAX_RETRIES)(_call)
    t0 = time.perf_counter()
    # named after the job, so each line a worker prints starts "(<label> pid=...)"
    refs = [task.options(name=job.label).remote(job.fn, job.args, threads) for job in jobs]
    index = {ref: i for i, ref in enumerate(refs)}
    results: list[Any] = [None] * len(jobs)
    pending = list(refs)
    print(f"{stage}: {len(jobs)} jobs on {workers.count} Ray workers, {threads} thread(s) each")
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        i = index[ready[0]]
        try:
            results[i] = ray.get(ready[0])
        except ray.exceptions.RayError as err:
            for ref in pending:
                ray.cancel(ref, force=True)
            if isinstance(err, ray.exceptions.RayTaskError):  # the job raised: its own error
                raise (err.cause if isinstance(err.cause, BaseException) else err) from None
            # otherwise the worker died MAX_RETRIES + 1 times, or Ray did
            first = str(err).strip().splitlines()[0] if str(err).strip() else ""
            raise RuntimeError(
                f"{stage}: job '{jobs[i].label}' was lost ({type(err).__name__}: {first}); "
                "rerun the same command to resume"
            ) from err
        if on_result is not None:
            on_result(jobs[i], results[i])
        done = len(jobs) - len(pending)
        print(f"{stage}: {done}/{len(jobs)} done ({jobs[i].label}) at {time.perf_counter() - t0:.0f} s")
    return results
