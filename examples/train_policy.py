"""Train a gains policy with stable-baselines3 from Python, then evaluate it (the rl extra).

    python examples/train_policy.py --timesteps 4096 --out runs/example_gains

The same as ``etsc-gym train --action-mode gains --controller osc ...``: `TrainConfig` holds
every option of the command, `train` writes model.zip, vecnormalize.pkl, checkpoints and the
best model into OUT, and `compare_policy` runs the policy beside every analytic baseline on the
same episodes. A few thousand steps show the loop, not a useful policy (docs/rl.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from etsc_gym.rl.evaluate import compare_policy, markdown_table
from etsc_gym.rl.train import TrainConfig, train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=4096)
    parser.add_argument("--out", type=Path, default=Path("runs/example_gains"))
    parser.add_argument("--episodes", type=int, default=3, help="evaluation episodes")
    args = parser.parse_args()

    config = TrainConfig(
        env_id="ETSCMarchPushHard-v0",
        action_mode="gains",
        controller="osc",
        timesteps=args.timesteps,
        n_envs=1,
        checkpoint_every=args.timesteps,
        eval_every=args.timesteps,
        eval_episodes=2,
    )
    run = train(config, args.out)
    report = compare_policy(run, episodes=args.episodes, seed=1000, progress=True)
    print(markdown_table(report))


if __name__ == "__main__":
    main()
