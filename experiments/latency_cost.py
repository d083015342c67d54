"""What latency costs the analytic baselines: KDC, IDC, OSC with and without it, same seeds.

Runs the baseline action of each controller through two registered envs (by default
``ETSCMarchPush-v0`` and ``ETSCMarchPushLatency-v0``, which adds the delays and the motor lag)
on seeds 0..N-1 and writes, per env and controller: falls, the mean return, the CoM error RMS,
the fraction of ticks with a saturated motor, the smallest σ_min(Ĵ_T) seen and the QP
fallbacks. docs/realism.md shows the table::

    python experiments/latency_cost.py --episodes 30 --json docs/realism/latency_cost.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

import etsc_gym  # noqa: F401  (registers the envs)

CONTROLLERS = ("kdc", "idc", "osc")


def run_episode(env: Any, seed: int) -> dict[str, float]:
    """One baseline episode: its return, fall, CoM RMS and controller-health summary."""
    env.reset(seed=seed)
    action = env.unwrapped.baseline_action()
    total = 0.0
    ticks = saturated = 0
    com_sq = 0.0
    sigma_min = math.inf
    info: dict[str, Any] = {}
    terminated = truncated = False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action)
        n = int(info["ticks"])
        total += float(reward)
        ticks += n
        com_sq += n * info["com_error_rms"] ** 2
        saturated += round(info["torque_saturation_frac"] * n)
        sigma_min = min(sigma_min, float(info["task_jacobian_sigma_min"]))
    return {
        "return": total,
        "fell": float(bool(info["fell"])),
        "com_error_rms_mm": 1000.0 * math.sqrt(com_sq / max(ticks, 1)),
        "saturated_tick_frac": saturated / max(ticks, 1),
        "sigma_min": sigma_min,
        "qp_fallbacks": float(info["qp_fallbacks"]),
    }


def summarize(rows: list[dict[str, float]]) -> dict[str, Any]:
    """Falls with a 95 % Clopper-Pearson interval, means of the rest, the smallest σ_min."""
    n = len(rows)
    falls = int(sum(r["fell"] for r in rows))
    ci = stats.binomtest(falls, n).proportion_ci(0.95)
    out: dict[str, Any] = {"episodes": n, "falls": falls, "fall_ci95": [ci.low, ci.high]}
    for key in ("return", "com_error_rms_mm", "saturated_tick_frac", "qp_fallbacks"):
        out[key] = float(np.mean([r[key] for r in rows]))
    out["sigma_min"] = float(min(r["sigma_min"] for r in rows))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--envs", nargs="+", default=["ETSCMarchPush-v0", "ETSCMarchPushLatency-v0"]
    )
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    results: dict[str, dict[str, Any]] = {}
    for env_id in args.envs:
        for kind in CONTROLLERS:
            env = gym.make(env_id, controller=kind)
            rows = [run_episode(env, seed) for seed in range(args.episodes)]
            env.close()
            results[f"{env_id}/{kind}"] = summarize(rows)
            s = results[f"{env_id}/{kind}"]
            print(
                f"| {env_id} | {kind} | {s['falls']}/{s['episodes']} "
                f"[{s['fall_ci95'][0]:.2f}, {s['fall_ci95'][1]:.2f}] | {s['return']:.1f} | "
                f"{s['com_error_rms_mm']:.2f} | {s['saturated_tick_frac']:.4f} | "
                f"{s['sigma_min']:.4f} | {s['qp_fallbacks']:.2f} |",
                flush=True,
            )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
