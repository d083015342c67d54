"""A persistent thread pool that runs one function on each of N environments concurrently.

The envs' compiled tick (``etsc_gym._native.run_ticks``) releases the GIL, so while one env is
inside it the others can run their Python glue or their own tick: threads give parallel env
steps without processes, pickling or per-step inter-process round trips. The envs are split
into ``num_threads`` contiguous chunks; the last chunk runs in the calling thread and the
others on ``num_threads - 1`` persistent worker threads (so one thread needs no worker at all).
Each env is touched by one thread at a time and every call waits for all chunks, so the envs
need no locking.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from numbers import Integral
from typing import Any, TypeVar

__all__ = ["EnvThreadPool", "check_count", "default_threads"]

T = TypeVar("T")


def check_count(owner: str, name: str, value: Any) -> int:
    """`value` as an int >= 1; ValueError naming `owner`.`name` and the value otherwise."""
    if isinstance(value, bool) or not isinstance(value, Integral) or int(value) < 1:
        raise ValueError(f"{owner}: {name} must be an int >= 1, got {value!r}")
    return int(value)


def default_threads(num_envs: int) -> int:
    """min(num_envs, os.cpu_count()): one thread per env, no more threads than cores."""
    return max(1, min(num_envs, os.cpu_count() or 1))


class EnvThreadPool:
    """Runs ``fn(i)`` for i in range(num_envs) on ``num_threads`` threads; results in order.

    Args:
        num_envs: the number of envs (indices 0 .. num_envs - 1), an int >= 1.
        num_threads: threads, an int >= 1 (more than num_envs is reduced to num_envs);
            None: :func:`default_threads`.
        owner: the name used in the error messages.
    """

    def __init__(self, num_envs: int, num_threads: int | None = None, owner: str = "") -> None:
        owner = owner or type(self).__name__
        self.num_envs = check_count(owner, "num_envs", num_envs)
        threads = (
            default_threads(self.num_envs)
            if num_threads is None
            else check_count(owner, "num_threads", num_threads)
        )
        self.num_threads = min(threads, self.num_envs)
        bounds = [self.num_envs * k // self.num_threads for k in range(self.num_threads + 1)]
        self.chunks: tuple[range, ...] = tuple(
            range(lo, hi) for lo, hi in itertools.pairwise(bounds)
        )
        self._executor: ThreadPoolExecutor | None = (
            ThreadPoolExecutor(self.num_threads - 1, thread_name_prefix="etsc-env")
            if self.num_threads > 1
            else None
        )

    def map(self, fn: Callable[[int], T]) -> list[T]:
        """[fn(0), ..., fn(num_envs - 1)], run concurrently by chunks; waits for all of them.

        An exception of fn is raised after every chunk has finished (the one of the lowest
        env index when several fail); the remaining envs of the failing chunk are not run.
        """
        if self._executor is None:
            return [fn(i) for i in range(self.num_envs)]
        futures: list[Future[list[T]]] = [
            self._executor.submit(_run_chunk, fn, chunk) for chunk in self.chunks[:-1]
        ]
        outcomes: list[list[T] | BaseException] = []
        try:
            last: list[T] | BaseException = _run_chunk(fn, self.chunks[-1])
        except BaseException as exc:  # raised below, once every worker has finished
            last = exc
        for future in futures:
            error = future.exception()  # waits for the worker
            outcomes.append(future.result() if error is None else error)
        outcomes.append(last)
        results: list[T] = []
        for outcome in outcomes:  # chunk order: the lowest failing env index first
            if isinstance(outcome, BaseException):
                raise outcome
            results.extend(outcome)
        return results

    def shutdown(self) -> None:
        """Stop the worker threads (idempotent); :meth:`map` then runs in the calling thread."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        self.num_threads = 1
        self.chunks = (range(self.num_envs),)


def _run_chunk(fn: Callable[[int], T], chunk: range) -> list[T]:
    return [fn(i) for i in chunk]
