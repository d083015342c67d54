"""Your own agent on ETSCMarchPushHard-v0, scored against the analytic OSC on the same episodes.

    python examples/custom_agent.py --episodes 10 --seed 1000

The agent is any callable ``obs -> action``. This one acts in the ``"gains"`` mode (each of the
ten gains is nominal x 4 ** a, a in [-1, 1]) and stiffens the trunk's orientation gains while
the base rotates fast, read from the observation by name (``observation_structure``). Both
agents meet the same seeds, so the same pushes, touchdown speeds and masses.
"""

from __future__ import annotations

import argparse

import numpy as np

from etsc_gym.envs.evaluate import evaluate_baseline, summarize
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.envs.march.spaces import GAIN_NAMES


class TrunkStiffeningAgent:
    """Gains-mode agent: kp_base and kd_base doubled (a = 0.5) while |ω_base| is large."""

    def __init__(self, threshold: float = 0.5) -> None:
        structure = ETSCMarchEnv(action_mode="gains").observation_structure
        self.omega = structure["base_angular_velocity"]
        self.base = [GAIN_NAMES.index("kp_base"), GAIN_NAMES.index("kd_base")]
        self.threshold = threshold

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The gain exponents a for one observation."""
        action = np.zeros(len(GAIN_NAMES), np.float32)  # zero: the nominal gains
        if np.linalg.norm(obs[self.omega]) > self.threshold:  # scaled observation
            action[self.base] = 0.5
        return action


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    args = parser.parse_args()

    env_id, kwargs = "ETSCMarchPushHard-v0", {"action_mode": "gains"}
    agents = {"OSC (nominal gains)": None, "trunk-stiffening agent": TrunkStiffeningAgent()}
    for name, policy in agents.items():
        results = evaluate_baseline(
            "osc", args.episodes, args.seed, kwargs, policy=policy, env_id=env_id, progress=True
        )
        mean = summarize(results)
        print(
            f"{name:24s} falls {sum(r['fell'] for r in results)}/{len(results)}, "
            f"CoM RMS {1000 * mean['com_error_rms_m']:.2f} mm, return {mean['return']:.0f}"
        )


if __name__ == "__main__":
    main()
