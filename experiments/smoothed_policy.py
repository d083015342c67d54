r"""Is a gains policy's CoM cost its chatter? The policy with its actions low-pass filtered.

    python experiments/smoothed_policy.py runs/rl_sac/seed2/checkpoints/model_50000_steps.zip \
        --alpha 0.5 0.8 --episodes 100 --seed 40000 --out runs/smoothed_policy.json

For each --alpha the policy acts through a first-order filter, a_t = alpha a_(t-1) + (1 - alpha)
pi(o_t) (a_0 = pi(o_0) in every episode; alpha 0 is the policy itself), on the same episodes,
and is compared with the unfiltered policy by the experiment's paired test (`verdict`). If the
CoM error falls to the baseline's while the falls stay, the cost is the step-to-step chatter of
the gains; if it stays, it is in the schedule itself.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.envs.evaluate import evaluate_baseline
from etsc_gym.policy.files import run_config
from etsc_gym.policy.sb3 import load_policy
from etsc_gym.rl.comparison import agent_summary, verdict


class SmoothedPolicy:
    """The policy's actions through a_t = alpha a_(t-1) + (1 - alpha) pi(o_t)."""

    def __init__(self, path: Path, alpha: float) -> None:
        if not 0.0 <= alpha < 1.0:
            raise SystemExit(f"--alpha must be in [0, 1), got {alpha}")
        self.policy = load_policy(path)
        self.alpha = alpha
        self.last: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The filtered action for this observation (the unfiltered one at an episode's start)."""
        action = np.clip(self.policy(obs), -1.0, 1.0)
        if self.last is not None:
            action = self.alpha * self.last + (1.0 - self.alpha) * action
        self.last = action
        return action.astype(np.float32)


def episodes(path: Path, alpha: float, n: int, seed: int) -> list[dict[str, Any]]:
    """The filtered policy's per-episode metrics on episodes seed .. seed + n - 1."""
    config = run_config(path)
    policy = SmoothedPolicy(path, alpha)
    results = []
    for i in range(n):  # one episode per call: the filter starts afresh in each
        policy.last = None
        results += evaluate_baseline(
            controller=config["controller"],
            episodes=1,
            seed=seed + i,
            policy=policy,
            env_id=config["env_id"],
            env_kwargs={**config.get("env_kwargs", {}), "action_mode": config["action_mode"]},
        )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path, help="a policy file or run directory")
    parser.add_argument("--alpha", type=float, nargs="+", default=[0.5, 0.8])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=40_000, help="first episode seed")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    args = parser.parse_args()

    plain = episodes(args.policy, 0.0, args.episodes, args.seed)
    plain_falls = agent_summary(plain)["falls"]
    rows = []
    for alpha in args.alpha:
        filtered = episodes(args.policy, alpha, args.episodes, args.seed)
        summary, versus = agent_summary(filtered), verdict(filtered, plain)
        rows.append(
            {
                "alpha": alpha,
                "falls": summary["falls"],
                "com_error_rms_mm": 1e3 * summary["com_error_rms_m"]["mean"],
                "paired_falls_vs_unfiltered": versus["paired_falls"],
                "paired_com_error_vs_unfiltered_mm": [
                    1e3 * v for v in versus["paired_com_error_m"]
                ],
            }
        )
        lo, hi = rows[-1]["paired_com_error_vs_unfiltered_mm"]
        f_lo, f_hi = versus["paired_falls"]
        print(
            f"alpha {alpha:g}: falls {summary['falls']}/{args.episodes} (unfiltered "
            f"{plain_falls}; Δ [{f_lo:+.3f}, {f_hi:+.3f}]), CoM RMS "
            f"{rows[-1]['com_error_rms_mm']:.2f} mm (Δ [{lo:+.2f}, {hi:+.2f}] mm)"
        )
    if args.out is not None:
        payload = {"policy": str(args.policy), "episodes": args.episodes, "seed": args.seed}
        args.out.write_text(json.dumps({**payload, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
