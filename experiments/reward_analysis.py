"""The reward terms of an env for the analytic baselines and for random residual actions.

    python experiments/reward_analysis.py --episodes 20 --seed 0 --out runs/reward_analysis.json

For each agent (every baseline with the zero residual; uniform random residuals on [-1, 1]^28
on IDC; Gaussian residuals of std 0.135, PPO's initial exploration, on IDC) the episodes with
seeds seed .. seed + episodes - 1 of ETSCMarchPush-v0 are run and every step's
``info["reward_<term>"]`` is kept. Prints per agent: episode length, falls, return, the mean
per-step value of each term over the steps where the robot is standing, the fraction of
standing steps with a negative reward, and the same figures for a proposed reward evaluated
from the same steps (see docs/rl.md, "The reward"): ``healthy_reward`` while standing, the
CoM term, and each penalty saturated as w x / (1 + x) of its step-mean normalized quantity x,
so that the penalties' sum never exceeds the healthy reward.

The proposal is defined on the step means of today's per-tick quantities (what the env's
pure reward function receives), so this evaluation is exact, not an approximation.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import etsc_gym  # noqa: F401  (registers the environments)

#: Today's default weights (ETSCMarchEnv kwargs) of the terms the info reports.
TODAY = {"com": 1.0, "slip": 0.1, "null": 0.1, "torque": 0.1, "healthy": 1.0}
#: The proposal: healthy reward, CoM weight, penalty weights (their sum < healthy).
PROPOSAL = {"healthy": 5.0, "com": 1.0, "slip": 1.0, "null": 1.0, "torque": 1.0}


def proposed_reward(info: dict[str, Any], standing: bool) -> float:
    """The proposal from one step's info (today's weights divided out to get x per term)."""
    if not standing:
        return 0.0
    reward = PROPOSAL["healthy"] + PROPOSAL["com"] * info["reward_com"] / TODAY["com"]
    for term in ("slip", "null", "torque"):
        x = -float(info[f"reward_{term}"]) / TODAY[term]  # step mean of the normalized quantity
        reward -= PROPOSAL[term] * x / (1.0 + x)
    return reward


def run(agent: str, episodes: int, seed: int) -> list[dict[str, Any]]:
    """Per-episode records: length, fell, return, per-step terms and proposed rewards."""
    controller = agent if agent in ("kdc", "idc", "osc", "osc_full") else "idc"
    env = gym.make("ETSCMarchPush-v0", controller=controller)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(episodes):
        env.reset(seed=seed + i)
        done = False
        steps: list[dict[str, float]] = []
        fell = False
        while not done:
            if agent == "uniform":
                action = rng.uniform(-1.0, 1.0, 28).astype(np.float32)
            elif agent == "gauss":
                action = np.clip(rng.normal(0.0, 0.135, 28), -1, 1).astype(np.float32)
            else:
                action = np.zeros(28, np.float32)
            _, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            fell = bool(terminated)
            row = {k: float(info[k]) for k in info if k.startswith("reward_")}
            row["reward"] = float(reward)
            row["standing"] = float(not terminated)
            row["proposed"] = proposed_reward(info, not terminated)
            steps.append(row)
        out.append({"length": len(steps), "fell": fell, "steps": steps})
    env.close()
    return out


def summarize(records: list[dict[str, Any]]) -> dict[str, float]:
    """Means over episodes and over standing steps."""
    standing = [s for r in records for s in r["steps"] if s["standing"]]
    terms = [k for k in standing[0] if k.startswith("reward_")]
    summary = {
        "length": float(np.mean([r["length"] for r in records])),
        "falls": float(sum(r["fell"] for r in records)),
        "return": float(np.mean([sum(s["reward"] for s in r["steps"]) for r in records])),
        "proposed_return": float(
            np.mean([sum(s["proposed"] for s in r["steps"]) for r in records])
        ),
        "per_step": float(np.mean([s["reward"] for s in standing])),
        "proposed_per_step": float(np.mean([s["proposed"] for s in standing])),
        "negative_steps": float(np.mean([s["reward"] < 0 for s in standing])),
        "proposed_min_step": float(min(s["proposed"] for s in standing)),
    }
    for k in terms:
        summary[k] = float(np.mean([s[k] for s in standing]))
        summary[k + "_min"] = float(min(s[k] for s in standing))
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--agents", nargs="+", default=["kdc", "idc", "osc", "uniform", "gauss"])
    parser.add_argument("--out", type=Path, default=Path("runs/reward_analysis.json"))
    args = parser.parse_args()
    table = {}
    for agent in args.agents:
        table[agent] = summarize(run(agent, args.episodes, args.seed))
        print(agent, json.dumps({k: round(v, 3) for k, v in table[agent].items()}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"episodes": args.episodes, "seed": args.seed, **table}))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
