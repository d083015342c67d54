"""The bench's helpers: the machine, timed MuJoCo stepping, resident memory, fresh processes."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from typing import Any


def machine_info() -> dict[str, Any]:
    """Platform, CPU model (from /proc/cpuinfo where available), core count, versions."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import mujoco
    import numpy
    import pinocchio

    return {
        "machine_platform": platform.platform(),
        "machine_cpu": cpu,
        "machine_cores": os.cpu_count() or 0,
        "machine_python": platform.python_version(),
        "version_numpy": numpy.__version__,
        "version_pinocchio": pinocchio.__version__,
        "version_mujoco": mujoco.__version__,
    }


def timed_mujoco(module: Any, sink: list[int]) -> Any:
    """A copy of the ``mujoco`` module whose ``mj_step`` adds its duration to sink[0] [ns]."""
    import types

    shim = types.ModuleType(module.__name__)
    shim.__dict__.update(module.__dict__)
    mj_step = module.mj_step
    clock = time.perf_counter_ns

    def timed_step(model: Any, data: Any) -> None:
        t0 = clock()
        mj_step(model, data)
        sink[0] += clock() - t0

    shim.mj_step = timed_step  # type: ignore[attr-defined]
    return shim


def rss_mb() -> tuple[float, float]:
    """(current, peak) resident memory of this process [MB] from /proc/self/status."""
    values = {"VmRSS": float("nan"), "VmHWM": float("nan")}
    try:
        with open("/proc/self/status", encoding="utf-8") as f:
            for line in f:
                key = line.split(":", 1)[0]
                if key in values:
                    values[key] = float(line.split()[1]) / 1024.0
    except OSError:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        values = {"VmRSS": peak, "VmHWM": peak}
    return values["VmRSS"], values["VmHWM"]


def run_python(code: str, timeout: float = 600.0) -> dict[str, Any]:
    """Run `code` in a fresh interpreter; it prints one JSON object as its last line."""
    return run_python_together(code, 1, timeout)[0]


def run_python_together(code: str, n: int, timeout: float = 600.0) -> list[dict[str, Any]]:
    """Run `code` in `n` fresh interpreters at the same time; their JSON results."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(n)
    ]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(err.strip().splitlines()[-1] if err else "failed")
        results.append(dict(json.loads(out.strip().splitlines()[-1])))
    return results


def number(value: Any) -> float | None:
    """`value` as a float when it is a number (a bool counts as 0/1), else None."""
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)):
        return float(value)
    return None
