"""The three analytic controllers (KDC, IDC, OSC) through ETSCMarch-v0 with the zero residual.

    python examples/evaluate_baselines.py --episode-duration 3.0

Prints the per-controller metrics table of ``etsc-gym evaluate`` (the same function).
"""

from __future__ import annotations

import argparse

from etsc_gym.control.config import PAPER_CONTROLLERS
from etsc_gym.envs.evaluate import evaluate_baseline, format_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode-duration", type=float, default=3.0, help="plan length [s]")
    parser.add_argument("--touchdown-velocity", type=float, default=-0.5, help="touchdown [m/s]")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env_kwargs = {
        "episode_duration": args.episode_duration,
        "touchdown_velocity": args.touchdown_velocity,
    }
    for controller in PAPER_CONTROLLERS:
        results = evaluate_baseline(controller, args.episodes, args.seed, env_kwargs)
        print(f"\n{controller.upper()}")
        print(format_table(results))


if __name__ == "__main__":
    main()
