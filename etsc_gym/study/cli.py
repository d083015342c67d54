"""The study's commands of ``etsc-gym``: compare (the paper's study) and sweep (robustness)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from etsc_gym.argtypes import (
    negative_float,
    positive_float,
    positive_int,
    ray_flags_problem,
)


def _cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from etsc_gym.study.compare import StudyConfig, run_study
    from etsc_gym.study.report import claim_verdicts

    try:
        config = StudyConfig(
            controllers=tuple(args.controllers),
            duration=args.duration,
            touchdown_velocity=args.touchdown_velocity,
            log_coupling=not args.no_coupling,
            jobs=args.jobs,
            robot=args.robot,
        )
    except (ValueError, ImportError, FileNotFoundError) as exc:
        print(f"etsc-gym compare: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    summary = run_study(config, out, show_progress=not args.quiet)
    for kind, m in summary["controllers"].items():
        print(
            f"{kind.upper()}: fell={m['fell']} CoM RMS {1000 * m['com_error_rms_m']:.3f} mm, "
            f"null ‖V̂ė_N‖ RMS {m['null_error_rms']:.4f} rad/s, landing peak "
            f"{m['null_error_peak_after_landing']:.4f} rad/s, "
            f"slip {1000 * m['foot_slip_max_m']:.3f} mm, "
            f"QP failures {m['qp_failures']}"
        )
    for where, holds in claim_verdicts(summary):
        print(
            f"paper {where}: {'holds' if holds else 'does not hold' if holds is False else 'n/a'}"
        )
    print(f"wrote {out / 'metrics.json'}, {out / 'metrics.md'} and figures in {out}")
    return 0


#: SweepGrid fields and the sweep's flags, for the error messages.
_SWEEP_FLAGS = {
    "controllers": "--controllers",
    "touchdown_velocities": "--touchdown-velocity",
    "pushes": "--push",
    "seeds": "--seeds",
    "duration": "--duration",
    "mass_randomization": "--mass-randomization",
    "friction_range": "--friction-range",
}


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from etsc_gym.study.sweep import run_sweep
    from etsc_gym.study.sweep_grid import SweepGrid
    from etsc_gym.study.sweep_report import cell_summary, group_cells

    prefix = "etsc-gym sweep: error:"
    problem = ray_flags_problem(args.serial, args.address, args.workers)
    if problem:
        print(f"{prefix} {problem}", file=sys.stderr)
        return 2
    try:
        grid = SweepGrid(
            controllers=tuple(args.controllers),
            touchdown_velocities=tuple(args.touchdown_velocity),
            pushes=tuple(args.push),
            seeds=args.seeds,
            duration=args.duration,
            mass_randomization=args.mass_randomization,
            friction_range=None if args.friction_range is None else tuple(args.friction_range),
        )
    except (TypeError, ValueError) as exc:
        message = str(exc)
        for field, flag in _SWEEP_FLAGS.items():
            message = message.replace(f"SweepGrid.{field}", flag)
        print(f"{prefix} {message}", file=sys.stderr)
        return 2
    out = Path(args.out)
    print(
        f"sweep: {grid.n_runs} simulations ({grid.n_cells} cells x {grid.seeds} seeds) -> {out}",
        file=sys.stderr,
    )
    try:
        records = run_sweep(
            grid,
            out,
            address=args.address,
            workers=args.workers,
            serial=args.serial,
            progress=not args.quiet,
        )
    except (ImportError, ValueError, ConnectionError) as exc:
        print(f"{prefix} {exc}", file=sys.stderr)
        return 2
    for (c, v, f), rs in group_cells(grid.to_json(), records).items():
        s = cell_summary(rs)
        errors = f", {s['errors']} errors" if s["errors"] else ""
        print(f"{c.upper():>8s} {v:+.2f} m/s {f:6.1f} N: survived {s['survived']}/{s['n']}{errors}")
    print(f"wrote {out / 'sweep.json'}, {out / 'sweep.md'} and the figures in {out}")
    return 0


def _add_controllers(parser: Any) -> None:
    """The ``--controllers`` flag of compare and sweep: any of the controllers, all by default."""
    from etsc_gym.control.config import CONTROLLERS

    parser.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLERS),
        choices=CONTROLLERS,
        help="controllers to simulate",
    )


def register(sub: Any) -> None:
    """Add ``compare`` and ``sweep`` to the sub-command parsers `sub`."""
    cmp_ = sub.add_parser(
        "compare",
        help="run the paper's comparison study (KDC, IDC, OSC)",
    )
    _add_controllers(cmp_)
    cmp_.add_argument(
        "--duration", type=positive_float, default=10.0, help="simulated seconds [s], >= 2"
    )
    cmp_.add_argument(
        "--touchdown-velocity",
        type=negative_float,
        default=None,
        help="swing-foot impact speed [m/s], < 0 (default: the robot's plan, -0.5 for the paper's)",
    )
    cmp_.add_argument(
        "--robot",
        default="humanoid",
        help="the robot: humanoid (the paper's), g1, talos (the robots extra) or a "
        "description file",
    )
    cmp_.add_argument("--out", default="results", help="output directory")
    cmp_.add_argument("--jobs", type=positive_int, default=2, help="parallel processes")
    cmp_.add_argument("--no-coupling", action="store_true", help="skip logging ‖Λ̃_N‖, ‖Γ̃_N‖")
    cmp_.add_argument("--quiet", action="store_true", help="no progress bar")
    cmp_.set_defaults(func=_cmd_compare)

    from etsc_gym.study.sweep_grid import DEFAULT_PUSHES, DEFAULT_TOUCHDOWN_VELOCITIES

    # The grid's own checks (SweepGrid) name the flag and the valid range of its axes.
    sw = sub.add_parser(
        "sweep",
        help="robustness map: controllers x touchdown speed x push x seeds (Ray)",
    )
    _add_controllers(sw)
    sw.add_argument(
        "--touchdown-velocity",
        type=float,
        nargs="+",
        default=list(DEFAULT_TOUCHDOWN_VELOCITIES),
        metavar="V",
        help="swing-foot touchdown speeds [m/s], each < 0",
    )
    sw.add_argument(
        "--push",
        type=float,
        nargs="+",
        default=list(DEFAULT_PUSHES),
        metavar="N",
        help="largest push force of a cell [N] (each push: N x U(0.5, 1)); 0: no pushes",
    )
    sw.add_argument("--seeds", type=positive_int, default=10, help="seeds per cell")
    sw.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run [s]")
    sw.add_argument(
        "--mass-randomization",
        type=float,
        default=0.05,
        metavar="X",
        help="scale each body's mass and inertia by U(1 - X, 1 + X), X in [0, 0.5); 0: nominal",
    )
    sw.add_argument(
        "--friction-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="floor and sole friction U(LO, HI) (default: nominal 1.0)",
    )
    sw.add_argument("--out", default="results/sweep", help="output directory (resumed if present)")
    sw.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster ('auto': a `ray start` one here; default: a new local Ray)",
    )
    sw.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="CPUs of the local Ray instance (default: all)",
    )
    sw.add_argument("--serial", action="store_true", help="run in this process, without Ray")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)
