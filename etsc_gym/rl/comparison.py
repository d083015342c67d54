"""The experiment's statistics: per-agent summaries, paired differences, McNemar, the verdict."""

from __future__ import annotations

import math
from typing import Any

from etsc_gym.rl.evaluate import METRICS, mean_ci, paired_differences


def interval(values: list[float]) -> list[float]:
    """[lo, hi] of the 95 % Student-t interval of the mean (NaN half-width for 1 value)."""
    mean, half = mean_ci(values)
    return [mean - half, mean + half]


def mcnemar_exact(policy_only: int, baseline_only: int) -> float:
    """Two-sided exact McNemar p-value: binomial(n = discordant pairs, 1/2) test.

    policy_only: episodes where only the policy fell; baseline_only: only the baseline fell.
    """
    n = policy_only + baseline_only
    if n == 0:
        return 1.0
    k = min(policy_only, baseline_only)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return float(min(1.0, 2.0 * tail))


def agent_summary(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Falls (count), fall rate and every metric's mean and 95 % half-width over episodes."""
    out: dict[str, Any] = {
        "episodes": len(episodes),
        "falls": int(sum(bool(e["fell"]) for e in episodes)),
        "diverged": int(sum(bool(e.get("diverged", False)) for e in episodes)),
    }
    out["fall_rate"] = out["falls"] / max(len(episodes), 1)
    for key, *_ in METRICS:
        mean, half = mean_ci([float(e[key]) for e in episodes])
        out[key] = {"mean": mean, "ci95": half}
    return out


def best_baseline(summaries: dict[str, dict[str, Any]]) -> str:
    """The baseline with the fewest falls; ties broken by the lower mean CoM error."""
    return min(
        summaries,
        key=lambda k: (summaries[k]["falls"], summaries[k]["com_error_rms_m"]["mean"]),
    )


def _paired(policy: list[dict[str, Any]], others: dict[str, list[dict[str, Any]]]) -> Any:
    """paired_differences of the policy against others, each stat with its [lo, hi]."""
    paired: dict[str, Any] = paired_differences({"policy": policy, **others})
    for stats in paired.values():
        for stat in stats.values():
            stat["interval"] = [stat["mean"] - stat["ci95"], stat["mean"] + stat["ci95"]]
    return paired


def verdict(policy: list[dict[str, Any]], other: list[dict[str, Any]]) -> dict[str, Any]:
    """The target's test of the policy against one agent on the same episodes.

    The paired 95 % intervals of the fall and CoM error differences (policy - other), the
    exact McNemar test on the discordant episodes, and the verdicts: fewer falls resolved
    (the fall interval lies below 0), CoM not resolvably worse (its interval does not lie
    above 0), and both.
    """
    paired = _paired(policy, {"other": other})["other"]
    pairs = [(bool(a["fell"]), bool(b["fell"])) for a, b in zip(policy, other, strict=True)]
    policy_only = sum(a and not b for a, b in pairs)
    other_only = sum(b and not a for a, b in pairs)
    falls_iv = paired["fell"]["interval"]
    com_iv = paired["com_error_rms_m"]["interval"]
    fewer = bool(falls_iv[1] < 0.0)
    com_ok = not bool(com_iv[0] > 0.0)
    return {
        "paired_falls": falls_iv,
        "paired_com_error_m": com_iv,
        "mcnemar": {
            "policy_only_fell": int(policy_only),
            "baseline_only_fell": int(other_only),
            "p_value": mcnemar_exact(int(policy_only), int(other_only)),
        },
        "fewer_falls_resolved": fewer,
        "com_not_resolvably_worse": com_ok,
        "met": fewer and com_ok,
    }


def compare_to_baselines(
    policy: list[dict[str, Any]], baselines: dict[str, list[dict[str, Any]]]
) -> dict[str, Any]:
    """One seed's test comparison: summaries, paired differences, the target's verdict."""
    summaries = {k: agent_summary(v) for k, v in baselines.items()}
    best = best_baseline(summaries)
    against_best = verdict(policy, baselines[best])
    return {
        "policy": agent_summary(policy),
        "baselines": summaries,
        "best_baseline": best,
        "paired_falls_vs_best": against_best["paired_falls"],
        "paired_com_error_vs_best_m": against_best["paired_com_error_m"],
        "paired_vs_baselines": _paired(policy, baselines),
        "mcnemar_vs_best": against_best["mcnemar"],
        "fewer_falls_resolved": against_best["fewer_falls_resolved"],
        "com_not_resolvably_worse": against_best["com_not_resolvably_worse"],
        "target_met": against_best["met"],
    }


# --------------------------------------------------------------------------------------------
# Selection
# --------------------------------------------------------------------------------------------
