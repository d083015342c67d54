"""Random actions in ETSCMarch-v0: the env loop, the info terms, resets on a fall.

    python examples/random_agent.py --steps 200 --action-mode residual --scale 0.3

``--scale`` multiplies the uniform random actions (1.0 uses the whole box; the default 0.3 is
a perturbation the controller mostly survives).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import etsc_gym  # noqa: F401  (registers ETSCMarch-v0)
from etsc_gym.control.config import CONTROLLERS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="env steps (50 Hz)")
    parser.add_argument(
        "--action-mode", choices=["residual", "gains", "select"], default="residual"
    )
    parser.add_argument("--controller", choices=CONTROLLERS, default="idc")
    parser.add_argument("--scale", type=float, default=0.3, help="action magnitude in [0, 1]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make("ETSCMarch-v0", action_mode=args.action_mode, controller=args.controller)
    rng = np.random.default_rng(args.seed)
    env.reset(seed=args.seed)
    episode_return, episodes, falls = 0.0, 0, 0
    for step in range(args.steps):
        shape = env.action_space.shape
        action = (args.scale * rng.uniform(-1.0, 1.0, shape)).astype(np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        episode_return += float(reward)
        if step % 50 == 0 or terminated or truncated:
            terms = "  ".join(f"{k[7:]} {info[k]:+.3f}" for k in info if k.startswith("reward_"))
            print(
                f"t={info['time']:5.2f} s  reward {reward:+.3f} ({terms})  "
                f"controller {info['controller']}  slip {1000 * info['foot_slip']:.2f} mm"
            )
        if terminated or truncated:
            episodes += 1
            falls += int(terminated)
            print(
                f"episode {episodes}: return {episode_return:.2f}, "
                f"{'fell' if terminated else 'time limit'}"
            )
            episode_return = 0.0
            env.reset()
    env.close()
    print(f"{args.steps} steps, {episodes} finished episodes, {falls} falls")


if __name__ == "__main__":
    main()
