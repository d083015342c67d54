"""Run independent jobs (training seeds, evaluation chunks) on Ray, or serially without it.

One small interface, :func:`run_jobs`, maps a module-level function over a list of argument
tuples and returns the results in the order of the list, whatever order the jobs finish in.
Each job is a plain Ray task (``ray.remote``) with its own CPU request; with
``backend="serial"`` (or ``"auto"`` when Ray is not installed) the same function runs in this
process, one job after the other, so both backends give the same results for deterministic
jobs.

Ray is the ``sweep`` extra (``pip install 'etsc-gym[sweep]'``), the engine ``etsc-gym sweep``
uses too. ``ray.init`` is called only when Ray jobs run: locally with the machine's CPU count
and no dashboard, or joining a running cluster with ``address`` (e.g. ``"auto"`` or
``"ray://head:10001"``; the cluster's workers must have etsc-gym installed). Nothing here
imports Ray at import time, and ``import etsc_gym`` never imports this module.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

BACKENDS: tuple[str, ...] = ("auto", "ray", "serial")

T = TypeVar("T")


def ray_available() -> bool:
    """True when Ray can be imported (the ``sweep`` extra)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str, address: str | None = None) -> str:
    """The backend to use ("ray" or "serial"); ValueError for an unknown or unusable one."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if address is not None and backend == "serial":
        raise ValueError("address joins a Ray cluster: it needs backend 'ray' or 'auto'")
    if backend == "serial":
        return "serial"
    if ray_available():
        return "ray"
    if backend == "ray" or address is not None:
        raise ValueError(
            "backend 'ray' (or an address) needs Ray: pip install 'etsc-gym[sweep]' "
            "(or use backend 'serial')"
        )
    return "serial"


def _init_ray(address: str | None, num_cpus: int | None = None) -> None:
    import ray

    if ray.is_initialized():
        return
    if address is None:
        ray.init(
            num_cpus=num_cpus or os.cpu_count() or 1,
            include_dashboard=False,
            log_to_driver=True,
            configure_logging=False,
        )
    else:
        ray.init(address=address, log_to_driver=True, configure_logging=False)


def run_jobs(
    fn: Callable[..., T],
    jobs: Sequence[tuple[Any, ...]],
    backend: str = "auto",
    address: str | None = None,
    cpus_per_job: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    on_result: Callable[[int, T], None] | None = None,
    num_cpus: int | None = None,
) -> list[T]:
    """``[fn(*job) for job in jobs]``, as parallel Ray tasks or serially.

    Args:
        fn: a module-level function (Ray pickles it by reference) of plain, picklable arguments.
        jobs: argument tuples, one per job.
        backend: "auto" (Ray when installed, else serial), "ray" or "serial".
        address: join this Ray cluster instead of starting a local one.
        cpus_per_job: CPUs each Ray task requests (a training with n envs uses about n).
        progress: called with (jobs done, jobs total) after each finished job.
        on_result: called with (job index, result) as each job finishes (e.g. to save it).
        num_cpus: CPUs of a new local Ray instance (default: the machine's); not with
            ``address``.

    Returns the results in the order of ``jobs``. An exception of a job is raised here (Ray
    wraps it in a ``RayTaskError`` that is also an instance of the original class).
    """
    if not (cpus_per_job > 0):
        raise ValueError(f"cpus_per_job must be > 0, got {cpus_per_job!r}")
    kind = resolve_backend(backend, address)
    total = len(jobs)
    if kind == "serial" or total == 0:
        results = []
        for i, job in enumerate(jobs):
            results.append(fn(*job))
            if on_result is not None:
                on_result(i, results[-1])
            if progress is not None:
                progress(i + 1, total)
        return results

    import ray

    _init_ray(address, num_cpus)
    remote = ray.remote(num_cpus=cpus_per_job, max_retries=0)(fn)
    refs = [remote.remote(*job) for job in jobs]
    index = {ref: i for i, ref in enumerate(refs)}
    out: list[Any] = [None] * total
    pending = list(refs)
    done = 0
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            out[index[ref]] = ray.get(ref)
            if on_result is not None:
                on_result(index[ref], out[index[ref]])
            done += 1
            if progress is not None:
                progress(done, total)
    return out


def print_progress(label: str) -> Callable[[int, int], None]:
    """A progress callback that prints "label: k/n" on stderr."""

    def report(done: int, total: int) -> None:
        print(f"{label}: {done}/{total}", file=sys.stderr, flush=True)

    return report
