"""The bench per robot: each robot's tick, env step and floor beside the paper robot's.

For every shipped robot description other than the paper's (``etsc_gym.robots``; G1 and Talos
need the ``robots`` extra), in the same run as the paper robot's figures: the native env step
of ``ETSCMarch-v0`` on that robot and its floor (:func:`etsc_gym.bench.floor.bench_floor`: 10
compiled ticks + 20 ``mj_step`` replayed from the env's own states), the env step's ratio to
the paper robot's, and one env process's RSS. The targets: the G1 env step at most 1.6x and
the Talos one at most 2.2x the paper robot's (nv 35 and 38 against 28: no worse than the
controller's cubic terms imply), each env under 300 MB.
"""

from __future__ import annotations

from typing import Any

from etsc_gym.bench.floor import bench_floor
from etsc_gym.bench.timing import number, run_python

__all__ = ["ROBOT_TARGETS", "bench_robots", "format_robots"]

#: The most each robot's native env step may cost, in multiples of the paper robot's.
ROBOT_TARGETS: dict[str, float] = {"g1": 1.6, "talos": 2.2}


def bench_robots(n_steps: int, repeats: int, paper_step_us: Any) -> dict[str, Any]:
    """``robot_<name>_{env_step_us, floor_us, tick_us, floor_ratio, vs_paper, rss_mb}``.

    Args:
        n_steps: env steps per timed block, as :func:`bench_floor`'s.
        repeats: timed blocks, as :func:`bench_floor`'s.
        paper_step_us: the paper robot's ``floor_env_step_us`` of the same run (the ratio's
            denominator; "unavailable: ..." gives none).

    Each figure is "unavailable: why" when the robots extra or the native module is missing.
    """
    from etsc_gym.robots import has_example_robot_data

    result: dict[str, Any] = {}
    for robot in ROBOT_TARGETS:
        tag = f"robot_{robot}"
        if not has_example_robot_data():
            why = "unavailable: needs the robots extra (pip install -e '.[robots]')"
            result.update({f"{tag}_{k}": why for k in ("env_step_us", "floor_ratio")})
            continue
        floor = bench_floor(n_steps, repeats, robot=robot)
        result[f"{tag}_env_step_us"] = floor["floor_env_step_us"]
        result[f"{tag}_floor_us"] = floor["floor_us"]
        result[f"{tag}_tick_us"] = floor["floor_tick_us"]
        result[f"{tag}_floor_ratio"] = floor["floor_ratio"]
        step, paper = number(floor["floor_env_step_us"]), number(paper_step_us)
        result[f"{tag}_vs_paper"] = step / paper if step is not None and paper else None
        try:
            probe = run_python(
                "import json; from etsc_gym.bench.environment import env_probe; "
                f"print(json.dumps(env_probe({n_steps}, {min(n_steps, 20)}, 'native', "
                f"{robot!r})))"
            )
            result[f"{tag}_rss_mb"] = probe["env_rss_mb"]
        except Exception as exc:  # the subprocess failed: say why, keep the other figures
            result[f"{tag}_rss_mb"] = f"unavailable: {exc}"
    return result


def _fig(value: Any, fmt: str) -> str:
    x = number(value)
    return format(x, fmt) if x is not None else str(value)


def format_robots(results: dict[str, Any]) -> list[str]:
    """The report's lines of :func:`bench_robots`' figures, with the targets."""
    lines = [
        "",
        "per robot (native, ETSCMarch-v0)   env step [µs]  10 ticks  floor ratio  "
        "vs paper (target)  RSS [MB]",
    ]
    for robot, target in ROBOT_TARGETS.items():
        tag = f"robot_{robot}"
        if f"{tag}_tick_us" not in results:
            lines.append(f"  {robot:<8s} {results.get(f'{tag}_env_step_us', 'not run')}")
            continue
        ratio = number(results.get(f"{tag}_vs_paper"))
        verdict = "" if ratio is None else (" ok" if ratio <= target else " MISSED")
        lines.append(
            f"  {robot:<32s} {_fig(results[f'{tag}_env_step_us'], '10.0f')}"
            f"  {_fig(results[f'{tag}_tick_us'], '8.0f')}"
            f"  {_fig(results[f'{tag}_floor_ratio'], '11.2f')}"
            f"  {_fig(results.get(f'{tag}_vs_paper'), '6.2f')} (<= {target}){verdict}"
            f"  {_fig(results.get(f'{tag}_rss_mb'), '8.0f')}"
        )
    return lines
