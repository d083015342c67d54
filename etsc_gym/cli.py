"""The ``etsc-gym`` command line: info, compare, evaluate, train, bench.

Each sub-command imports its machinery lazily, so ``etsc-gym info`` stays fast and never loads
torch or stable-baselines3.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence


def _cmd_info(args: argparse.Namespace) -> int:
    from etsc_gym.model import load_robot

    summary = load_robot().summary()
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"MJCF            {summary['mjcf']}")
    print(f"nq, nv          {summary['nq']}, {summary['nv']}  (6 floating + {summary['n_joints']} joints)")
    print(
        f"total mass      {summary['total_mass']:.2f} kg   (paper text: {summary['paper_total_mass']:.0f} kg; "
        "Table 1 sums to more)"
    )
    print(f"standing height {summary['height']:.3f} m    (paper: {summary['paper_height']} m)")
    print("joints (paper index, name, torque limit [N m]):")
    for joint in summary["joints"]:
        print(f"  {joint['paper_index']:2d}  {joint['name']:<22s} {joint['torque_limit']:6.1f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``etsc-gym``."""
    parser = argparse.ArgumentParser(
        prog="etsc-gym",
        description="Humanoid balance control in the extended task space (KDC, IDC, OSC).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser("info", help="print the robot model summary")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=_cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``etsc-gym`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
