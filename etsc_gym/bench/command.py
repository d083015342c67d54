"""``etsc-gym bench``: how fast the controllers, the simulation and the environment run.

:func:`run_bench` runs every section of the package in one run; :func:`add_bench_parser`
registers the ``bench`` sub-command.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from etsc_gym.argtypes import positive_int
from etsc_gym.bench.control import (
    MARCH_DURATION,
    bench_controller,
    bench_native,
    bench_native_qp,
    bench_qp_backends,
)
from etsc_gym.bench.environment import bench_env, bench_humanoid_v5, bench_import, bench_mujoco_raw
from etsc_gym.bench.floor import FLOOR_REPEATS, FLOOR_STEPS, bench_floor
from etsc_gym.bench.instructions import INSTRUCTION_STEPS
from etsc_gym.bench.ppo import PPO_STEPS, bench_ppo
from etsc_gym.bench.report import format_report
from etsc_gym.bench.robots import bench_robots, format_robots
from etsc_gym.bench.timing import machine_info, number
from etsc_gym.bench.vector import bench_vector, format_vector
from etsc_gym.control.config import CONTROLLERS


def run_bench(
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
    ppo_steps: int | None = None,
) -> dict[str, Any]:
    """Measure everything listed in the module docstring in one run; one flat key per figure.

    Args:
        quick: a short version (a few hundred ticks, tens of env steps) for tests.
        progress: optional callable receiving the name of each stage as it starts.
        ppo_steps: also time SB3 PPO training for this many env steps on ETSCMarch-v0 and
            Humanoid-v5 (:func:`etsc_gym.bench.ppo.bench_ppo`, minutes); None: not.
    """
    say = progress if progress is not None else (lambda _msg: None)
    duration = 0.4 if quick else MARCH_DURATION
    results: dict[str, Any] = {"quick": quick}
    results.update(machine_info())
    for kind in CONTROLLERS:
        say(f"{kind} march")
        results.update(bench_controller(kind, duration))
    say("native backend")
    results.update(bench_native(duration))
    results.update(bench_native_qp(0.2 if quick else 10.0))
    say("QP backends in lockstep")
    results.update(bench_qp_backends(0.2 if quick else 10.0))
    say("ETSCMarch-v0")
    for backend in ("python", "native") if results["backend_native"] else ("python",):
        if quick:
            results.update(bench_env(n_steps=30, n_timed=20, n_vec_steps=10, backend=backend))
        else:
            results.update(bench_env(1000, 600, 600, backend=backend))
    if results["backend_native"]:
        say("the floor: 20 mj_step + 10 ticks")
        results.update(bench_floor(20 if quick else FLOOR_STEPS, 2 if quick else FLOOR_REPEATS))
        say("per robot: the env step and its floor")
        results.update(
            bench_robots(
                20 if quick else FLOOR_STEPS,
                2 if quick else FLOOR_REPEATS,
                results.get("floor_env_step_us"),
            )
        )
    say("threaded vector env")
    results.update(bench_vector(10, 2) if quick else bench_vector(300, 5))
    say("references")
    results.update(bench_mujoco_raw(1000 if quick else 20000))
    results.update(bench_humanoid_v5(100 if quick else 3000))
    native_sps = number(results.get("env_sps_1_native"))
    humanoid_sps = number(results.get("humanoid_v5_sps"))
    if native_sps is not None and humanoid_sps:
        results["env_vs_humanoid_native"] = native_sps / humanoid_sps
    if ppo_steps is not None:
        say(f"SB3 PPO training, {ppo_steps} env steps on each env")
        results.update(bench_ppo(ppo_steps))
    say("import etsc_gym")
    results.update(bench_import(2 if quick else 5))
    return results


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.instructions:  # the load-independent mode: instruction counts alone
        from etsc_gym.bench.instructions import bench_instructions, format_instructions

        if not args.json:
            print("... the tick, the env step and its floor under callgrind", file=sys.stderr)
        from etsc_gym.robots import has_example_robot_data

        robots = ["humanoid", *(("g1", "talos") if has_example_robot_data() else ())]
        counts: dict[str, Any] = {}
        for robot in robots:
            counts.update(bench_instructions(2 if args.quick else INSTRUCTION_STEPS, robot))
        if args.json:
            print(json.dumps(counts, indent=2))
        else:
            print("\n\n".join("\n".join(format_instructions(counts, r)) for r in robots))
        return 0
    progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr))
    ppo_steps = args.ppo_steps if args.ppo else None
    results = run_bench(quick=args.quick, progress=progress, ppo_steps=ppo_steps)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print("\n".join([format_report(results), *format_vector(results), *format_robots(results)]))
    return 0


def add_bench_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``bench [--json] [--quick] [--ppo [--ppo-steps N]] [--instructions]``."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "bench",
        help="measure controller tick, simulation and env speed against the targets",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    parser.add_argument("--quick", action="store_true", help="short runs (for tests)")
    parser.add_argument(
        "--ppo",
        action="store_true",
        help="also time SB3 PPO training on ETSCMarch-v0 (native) and Humanoid-v5 "
        "(the rl extra; a few minutes)",
    )
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="count instructions instead of timing: the tick of each controller, the env step "
        "and its floor under valgrind's callgrind (load-independent; about a minute)",
    )
    parser.add_argument(
        "--ppo-steps",
        type=positive_int,
        default=PPO_STEPS,
        metavar="N",
        help=f"env steps PPO trains on each env with --ppo (default {PPO_STEPS})",
    )
    parser.set_defaults(func=_cmd_bench)
    return parser
