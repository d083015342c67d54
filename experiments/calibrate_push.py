r"""The calibration of push-v1's impulse levels: falls of the analytic controllers per impulse.

    python experiments/calibrate_push.py --impulses 5 10 15 20 25 30 40 \
        --phases double_support mid_swing
    python experiments/calibrate_push.py --impulses 7 9 11 13

Runs replicate 0 of every cell of a calibration protocol (4 directions, the given impulses and
phases, 3.0 s episodes, push-v1's draws) on the validation seeds for KDC, IDC, OSC and
osc_full at nominal gains, and prints the falls per impulse (the table of docs/benchmark.md).
"""

from __future__ import annotations

import argparse

from etsc_gym.benchmark import AnalyticAgent, Protocol, run_agents
from etsc_gym.benchmark.protocol import PHASES
from etsc_gym.control.config import CONTROLLERS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--impulses", type=float, nargs="+", default=[7.0, 9.0, 11.0, 13.0])
    parser.add_argument("--phases", nargs="+", default=[p[0] for p in PHASES])
    parser.add_argument("--serial", action="store_true", help="without Ray")
    args = parser.parse_args()
    protocol = Protocol(
        name="calibration",
        version=0,
        impulses_Ns=tuple(args.impulses),
        directions=4,
        phases=tuple(args.phases),
        episode_duration=3.0,
    )
    first = [e.index for e in protocol.episodes("validation") if e.replicate == 0]
    agents = {kind: AnalyticAgent(kind) for kind in CONTROLLERS}
    records = run_agents(agents, protocol, "validation", indices=first, serial=args.serial)
    print("| impulse [N s] | " + " | ".join(CONTROLLERS) + " |")
    print("|---|" + "---|" * len(CONTROLLERS))
    for j in protocol.impulses_Ns:
        cells = []
        for kind in CONTROLLERS:
            sel = [r for r in records[kind] if r["impulse_Ns"] == j]
            cells.append(f"{sum(bool(r['fell']) for r in sel)}/{len(sel)}")
        print(f"| {j:g} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
