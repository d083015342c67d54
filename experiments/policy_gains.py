r"""Does a gains policy use the state? It against its own average gains held constant.

    python experiments/policy_gains.py examples/policies/hard_ppo_gains_osc_seed0 \
        --episodes 100 --seed 20000 --out runs/policy_gains.json

For each policy trained in the env's "gains" mode: run it on the episodes (seeds --seed ..)
recording its actions, average them (over every step of every episode) into one constant gains
action, run that constant (an analytic controller with fixed gains, `Agent.action`) on the same
episodes, and compare the two with the experiment's paired test (`verdict`). If the policy
falls resolvably less than its own mean gains, it gains from adapting them to the state; if
not, what it learned is a retuning of the fixed gains. Also printed: each gain's mean
multiplier and the spread (standard deviation over steps) of its exponent.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.envs.evaluate import evaluate_baseline
from etsc_gym.envs.march.spaces import GAIN_NAMES
from etsc_gym.policy.files import run_config
from etsc_gym.policy.sb3 import load_policy
from etsc_gym.rl.comparison import agent_summary, verdict
from etsc_gym.rl.evaluate import Agent, evaluate_agents


def policy_episodes(path: Path, episodes: int, seed: int) -> tuple[list[Any], np.ndarray]:
    """The policy's per-episode metrics and every action it took, (steps, 10)."""
    config = run_config(path)
    if config.get("action_mode") != "gains":
        raise SystemExit(f"{path}: trained in action mode {config.get('action_mode')!r}, not gains")
    trained = load_policy(path)
    actions: list[np.ndarray] = []

    def policy(obs: np.ndarray) -> np.ndarray:
        action = trained(obs)
        actions.append(np.clip(action, -1.0, 1.0))  # what the env applies
        return action

    results = evaluate_baseline(
        controller=config["controller"],
        episodes=episodes,
        seed=seed,
        policy=policy,
        env_id=config["env_id"],
        env_kwargs={**config.get("env_kwargs", {}), "action_mode": "gains"},
    )
    return results, np.asarray(actions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", type=Path, nargs="+", help="gains-mode policy directories")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20_000, help="first episode seed")
    parser.add_argument("--serial", action="store_true", help="run the constants without Ray")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    args = parser.parse_args()

    rows = []
    for path in args.policies:
        config = run_config(path)
        results, actions = policy_episodes(path, args.episodes, args.seed)
        mean = actions.mean(axis=0)
        constant = Agent(config["controller"], action_mode="gains", action=tuple(mean))
        const_results = evaluate_agents(
            {"constant": constant},
            args.episodes,
            args.seed,
            config["env_id"],
            config.get("env_kwargs", {}),
            backend="serial" if args.serial else "auto",
        )["constant"]
        row = {
            "policy": str(path),
            "mean_action": mean.tolist(),
            "action_std": actions.std(axis=0).tolist(),
            "policy_test": agent_summary(results),
            "constant_test": agent_summary(const_results),
            "policy_vs_constant": verdict(results, const_results),
        }
        rows.append(row)
        v = row["policy_vs_constant"]
        print(
            f"{path}: policy falls {row['policy_test']['falls']}/{args.episodes}, its mean gains "
            f"held constant {row['constant_test']['falls']}/{args.episodes}; Δ falls "
            f"[{v['paired_falls'][0]:+.3f}, {v['paired_falls'][1]:+.3f}], McNemar p "
            f"{v['mcnemar']['p_value']:.3f}, Δ CoM RMS [{1e3 * v['paired_com_error_m'][0]:+.2f}, "
            f"{1e3 * v['paired_com_error_m'][1]:+.2f}] mm"
        )
        gain_range = float(config.get("env_kwargs", {}).get("gain_range", 4.0))
        for name, m, s in zip(GAIN_NAMES, mean, row["action_std"], strict=True):
            print(f"    {name:8s} x{gain_range**m:5.2f} (exponent {m:+.2f} ± {s:.2f})")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        payload = {"episodes": args.episodes, "seed": args.seed, "rows": rows}
        args.out.write_text(json.dumps(payload, indent=2) + "\n")


if __name__ == "__main__":
    main()
