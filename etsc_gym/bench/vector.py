"""The bench's vector-env section: how the threaded vector env scales with threads and envs.

:func:`bench_vector` measures, in this process and in one run, the steps/s (all envs' steps
per second of wall time) of one plain ``ETSCMarchEnv``, of ``ETSCMarchVectorEnv`` with n envs
and n threads for n = 1, 2 (and 4, 8 when the machine has more than 2 cores) and of SB3's
``SubprocVecEnv`` with 2 envs, as medians over repeats that interleave the configurations (so
a change of the machine's load hits them all alike), and each one's ratio to one plain env.
The vector env steps all its envs in one compiled call (``BatchStepper.step``, the GIL released
once, :mod:`etsc_gym.envs.batched`); the per-env path (``batched=False``: each env's step on a
Python thread) is measured beside it. :func:`serial_fraction` splits a 2-env vector step into
that compiled call and the rest, the Python that holds the GIL and so runs one thread at a time:
its share s bounds the speedup of any number of cores by Amdahl's 1 / (s + (1 - s) / p).
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

#: The core counts of the Amdahl projection of the serial fraction.
AMDAHL_CORES: tuple[int, ...] = (8, 16, 64)
#: The run's n for n envs on n threads.
BASE_COUNTS: tuple[int, ...] = (1, 2)
WIDE_COUNTS: tuple[int, ...] = (4, 8)  # also, when os.cpu_count() > 2


def vector_counts() -> tuple[int, ...]:
    """The n measured on this machine: 1, 2, and 4, 8 with more than 2 cores."""
    return BASE_COUNTS + (WIDE_COUNTS if (os.cpu_count() or 1) > 2 else ())


def _zeros(space: Any) -> np.ndarray:
    """The zero action of the Box `space` (the analytic baseline)."""
    return np.zeros(tuple(space.shape), dtype=space.dtype)


def _timed_steps(step: Callable[[], None], n_steps: int) -> tuple[float, float]:
    """(wall time [s], this process's CPU time [s], all its threads) of `n_steps` `step()`s."""
    t0, c0 = time.perf_counter_ns(), time.process_time_ns()
    for _ in range(n_steps):
        step()
    return (time.perf_counter_ns() - t0) * 1e-9, (time.process_time_ns() - c0) * 1e-9


class _CpuTimed:
    """`target` whose methods named in `timed` add their calling thread's CPU time to ``ns``.

    Every other attribute is the target's. Wraps ``etsc_gym._native`` (``run_ticks``,
    ``run_step``: one env's compiled calls) or a ``BatchStepper`` (``step``).
    """

    def __init__(self, target: Any, timed: tuple[str, ...]) -> None:
        self._target = target
        self.ns = 0
        for name in timed:  # instance attributes: found before __getattr__
            setattr(self, name, self._timer(getattr(target, name)))

    def _timer(self, method: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            t0 = time.thread_time_ns()
            try:
                return method(*args)
            finally:
                self.ns += time.thread_time_ns() - t0

        return call

    def __getattr__(self, name: str) -> Any:
        return getattr(self._target, name)


def free_thread_cores(n_threads: int = 2, megabytes: int = 16, rounds: int = 6) -> float:
    """The cores the machine gives `n_threads` threads of GIL-free work (process CPU / wall).

    Each thread hashes `rounds` x `megabytes` MB with SHA-256 (hashlib releases the GIL for
    large buffers): the control of the vector env's figures, as parallel as threads can be.
    """
    import hashlib
    import threading

    data = b"\0" * (megabytes << 20)

    def work() -> None:
        for _ in range(rounds):
            hashlib.sha256(data).digest()

    threads = [threading.Thread(target=work) for _ in range(n_threads)]
    t0, c0 = time.perf_counter_ns(), time.process_time_ns()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return (time.process_time_ns() - c0) / (time.perf_counter_ns() - t0)


def amdahl(serial: float, cores: int) -> float:
    """Amdahl's speedup on `cores` cores of work whose share `serial` runs on one."""
    return 1.0 / (serial + (1.0 - serial) / cores)


def serial_fraction(n_steps: int) -> dict[str, float]:
    """A 2-env vector step and one env's step, split into the compiled call and the rest.

    CPU time of the stepping thread (``time.thread_time``), so a loaded machine's waits do not
    count; the vector env runs on one thread here, so that all of its step is that thread's.
    ``vector_serial_fraction`` = the vector step's Python part / the whole vector step: the
    share that holds the GIL (``vector_glue_us``, per vector step), with ``vector_amdahl_<p>``
    the speedup it allows on p cores. ``vector_env_*``: the same split of one plain env's step
    (``run_step`` and its Python glue), the per-env path's serial part.
    """
    from etsc_gym.envs.vector import ETSCMarchVectorEnv

    vec = ETSCMarchVectorEnv(2, num_threads=1, backend="native")
    out: dict[str, float] = {}
    if vec._batched is not None:
        vec.reset(seed=0)
        actions = _zeros(vec.action_space)
        vec.step(actions)
        timed = _CpuTimed(vec._batched._batch, ("step",))
        vec._batched._batch = timed
        cpu = 0
        for _ in range(n_steps):
            t0 = time.thread_time_ns()
            vec.step(actions)  # it resets finished envs itself (inside the timing: rare)
            cpu += time.thread_time_ns() - t0
        step_us = cpu * 1e-3 / n_steps
        compiled_us = timed.ns * 1e-3 / n_steps
        share = (step_us - compiled_us) / step_us
        out.update(
            vector_step_us=step_us,
            vector_compiled_us=compiled_us,
            vector_glue_us=step_us - compiled_us,
            vector_serial_fraction=share,
        )
        out.update({f"vector_amdahl_{p}": amdahl(share, p) for p in AMDAHL_CORES})
    vec.close()
    out.update(_env_serial_fraction(n_steps))
    if "vector_serial_fraction" not in out:  # no batched step: the per-env path's
        out.update(
            vector_step_us=2 * out["vector_env_step_us"],
            vector_compiled_us=2 * out["vector_env_compiled_us"],
            vector_glue_us=2 * out["vector_env_glue_us"],
            vector_serial_fraction=out["vector_env_serial_fraction"],
        )
        share = out["vector_serial_fraction"]
        out.update({f"vector_amdahl_{p}": amdahl(share, p) for p in AMDAHL_CORES})
    return out


def _env_serial_fraction(n_steps: int) -> dict[str, float]:
    """One native env's step split into the compiled call (run_step) and the glue [µs/step]."""
    from etsc_gym.envs.march import ETSCMarchEnv
    from etsc_gym.sim import stepping

    env = ETSCMarchEnv(backend="native")
    env.reset(seed=0)
    action = _zeros(env.action_space)
    env.step(action)
    timed = _CpuTimed(stepping.run_module(), ("run_ticks", "run_step"))
    saved = stepping._RUN_MODULE
    stepping._RUN_MODULE = timed
    steps, cpu = 0, 0.0
    try:
        while steps < n_steps:
            t0 = time.thread_time_ns()
            _, _, terminated, truncated, _ = env.step(action)
            cpu += (time.thread_time_ns() - t0) * 1e-9
            steps += 1
            if terminated or truncated:
                env.reset()  # outside the timing
    finally:
        stepping._RUN_MODULE = saved
        env.close()
    step_us = cpu / steps * 1e6
    tick_us = timed.ns * 1e-3 / steps
    return {
        "vector_env_step_us": step_us,
        "vector_env_compiled_us": tick_us,
        "vector_env_glue_us": step_us - tick_us,
        "vector_env_serial_fraction": (step_us - tick_us) / step_us,
    }


def bench_vector(n_steps: int, repeats: int) -> dict[str, Any]:
    """Steps/s of 1 plain env, the threaded vector env (n envs, n threads), SubprocVecEnv(2).

    Args:
        n_steps: vector steps per measurement (the plain env: n_steps steps).
        repeats: measurements per configuration; the figures are their medians.

    Returns:
        ``vector_sps_plain``, ``vector_sps_<n>`` and ``vector_ratio_<n>`` (to the plain env)
        for each n of :func:`vector_counts`, ``vector_sps_subproc_2`` and
        ``vector_ratio_subproc_2``, ``vector_cores_<name>`` (this process's CPU time over wall
        time while it ran: the cores the machine gave it; a loaded machine, or Linux's
        autogroup sharing one session's CPU share, gives fewer than the threads),
        ``vector_free_thread_cores`` (the same for GIL-free threads, :func:`free_thread_cores`,
        one per env of the largest n: the most the vector env could use), the serial
        fraction of :func:`serial_fraction`, and the run's ``vector_steps`` and
        ``vector_repeats``; a string saying why for a figure that could not be measured.
    """
    out: dict[str, Any] = {"vector_steps": n_steps, "vector_repeats": repeats}
    try:
        from etsc_gym.control.native import native_module
        from etsc_gym.envs.march import ETSCMarchEnv
        from etsc_gym.envs.vector import ETSCMarchVectorEnv

        native_module()
    except Exception as exc:  # the env or the compiled module cannot be loaded
        return {**out, "vector_sps_plain": f"unavailable: {exc}"}

    counts = vector_counts()
    plain = ETSCMarchEnv(backend="native")
    plain.reset(seed=0)
    zero = _zeros(plain.action_space)

    def plain_step() -> None:
        _, _, terminated, truncated, _ = plain.step(zero)
        if terminated or truncated:
            plain.reset()

    vectors = {str(n): ETSCMarchVectorEnv(n, num_threads=n, backend="native") for n in counts}
    vectors["2_per_env"] = ETSCMarchVectorEnv(2, num_threads=2, backend="native", batched=False)
    vectors["2_one_thread"] = ETSCMarchVectorEnv(2, num_threads=1, backend="native")
    out["vector_batched"] = vectors["2"].batched
    out["vector_batch_reason"] = vectors["2"].batch_reason
    runs: dict[str, tuple[Callable[[], None], int]] = {"plain": (plain_step, 1)}
    for name, vec in vectors.items():
        vec.reset(seed=0)
        zeros = _zeros(vec.action_space)
        runs[name] = (_stepper(vec, zeros), vec.num_envs)
    subproc = _subproc_pair()
    if isinstance(subproc, str):
        out["vector_sps_subproc_2"] = out["vector_ratio_subproc_2"] = subproc
    else:
        subproc.reset()
        zeros2 = np.stack([zero, zero])
        runs["subproc_2"] = (_stepper(subproc, zeros2), 2)
    samples: dict[str, list[float]] = {name: [] for name in runs}
    cores: dict[str, list[float]] = {name: [] for name in runs}
    cpu_us: dict[str, list[float]] = {name: [] for name in runs}
    free: list[float] = []
    try:
        for step, _ in runs.values():
            step()  # the first step of each outside the timing
        for _ in range(repeats):
            for name, (step, envs) in runs.items():
                wall, cpu = _timed_steps(step, n_steps)
                samples[name].append(envs * n_steps / wall)
                cores[name].append(cpu / wall)
                cpu_us[name].append(cpu * 1e6 / (envs * n_steps))
            free.append(free_thread_cores(max(counts)))
    finally:
        plain.close()
        for vec in vectors.values():
            vec.close()
        if not isinstance(subproc, str):
            subproc.close()
    base = statistics.median(samples["plain"])
    out["vector_sps_plain"] = base
    out["vector_free_thread_cores"] = statistics.median(free)
    for name, values in samples.items():
        if name != "plain":
            out[f"vector_sps_{name}"] = statistics.median(values)
            out[f"vector_ratio_{name}"] = out[f"vector_sps_{name}"] / base
        if name != "subproc_2":  # its workers' CPU time is not this process's
            out[f"vector_cores_{name}"] = statistics.median(cores[name])
            out[f"vector_cpu_us_{name}"] = statistics.median(cpu_us[name])
    out.update(serial_fraction(max(n_steps, 20)))
    return out


def _stepper(vec: Any, actions: np.ndarray) -> Callable[[], None]:
    """One step of the vector env `vec` with `actions` (it resets finished envs itself)."""

    def step() -> None:
        vec.step(actions)

    return step


def _subproc_pair() -> Any:
    """SB3's SubprocVecEnv over 2 native ETSCMarch-v0, or why it cannot be made (a str)."""
    import functools

    try:
        from stable_baselines3.common.vec_env import SubprocVecEnv
    except ImportError as exc:  # SubprocVecEnv is stable-baselines3's: the rl extra
        return f"unavailable: needs the rl extra (no module {exc.name!r})"
    from etsc_gym.bench.environment import make_march_env

    make = functools.partial(make_march_env, "native")
    try:
        return SubprocVecEnv([make, make])
    except Exception as exc:
        return f"unavailable: {exc}"


def format_vector(results: dict[str, Any]) -> list[str]:
    """The report's lines of :func:`bench_vector`'s figures."""
    if not isinstance(results.get("vector_sps_plain"), float):
        return ["", f"threaded vector env: {results.get('vector_sps_plain', 'not run')}"]
    lines = [
        "",
        f"threaded vector env, native (medians of {results['vector_repeats']} x "
        f"{results['vector_steps']} steps)     steps/s   / 1 env   cores used  CPU/env step",
        f"  1 plain env                                {results['vector_sps_plain']:8.0f}"
        f"      1.00      {results['vector_cores_plain']:4.2f}"
        f"     {results['vector_cpu_us_plain']:6.0f} µs",
    ]
    batched = "batched" if results.get("vector_batched") else "per-env path"
    names = [str(n) for n in vector_counts()] + ["2_one_thread", "2_per_env", "subproc_2"]
    labels = {
        "subproc_2": "SubprocVecEnv, 2 envs",
        "2_per_env": "ETSCMarchVectorEnv, 2 envs, per-env path",
        "2_one_thread": f"ETSCMarchVectorEnv, 2 envs, 1 thread ({batched})",
    }
    for name in names:
        sps = results.get(f"vector_sps_{name}")
        label = labels.get(name, f"ETSCMarchVectorEnv, {name} envs ({batched})")
        if isinstance(sps, float):
            ratio = results[f"vector_ratio_{name}"]
            used = results.get(f"vector_cores_{name}")
            shown = f"      {used:4.2f}" if isinstance(used, float) else ""
            cpu = results.get(f"vector_cpu_us_{name}")
            shown += f"     {cpu:6.0f} µs" if isinstance(cpu, float) else ""
            lines.append(f"  {label:<43s}{sps:8.0f}      {ratio:4.2f}{shown}")
        else:
            lines.append(f"  {label:<43s}{sps}")
    if results.get("vector_batch_reason"):
        lines.append(f"  (not batched: {results['vector_batch_reason']})")
    lines.append(
        f"  control: {max(vector_counts())} threads of GIL-free work (SHA-256) got "
        f"{results['vector_free_thread_cores']:.2f} cores"
    )
    share = results["vector_serial_fraction"]
    amdahl_text = ", ".join(f"{p} cores {results[f'vector_amdahl_{p}']:.1f}x" for p in AMDAHL_CORES)
    lines.append(
        f"  2-env vector step (CPU, 1 thread): {results['vector_step_us']:.0f} µs, compiled call "
        f"{results['vector_compiled_us']:.0f} µs, Python {results['vector_glue_us']:.0f} µs: "
        f"serial fraction {share:.3f} (target <= 0.05)"
    )
    lines.append(f"  Amdahl's speedup with that serial fraction: {amdahl_text}")
    if "vector_env_step_us" in results:
        lines.append(
            f"  one env step (CPU): {results['vector_env_step_us']:.0f} µs, compiled call "
            f"{results['vector_env_compiled_us']:.0f} µs, Python glue "
            f"{results['vector_env_glue_us']:.0f} µs (the per-env path's serial part)"
        )
    return lines
