"""What latency costs each agent on the benchmark: push-v1 against push-latency-v1, paired.

``push-latency-v1`` has ``push-v1``'s episodes (the same seeds, pushes and draws) on the
latency of ``ETSCMarchPushLatency-v0``, so episode ``i`` of an agent's two runs is a pair. From
the episode records of two ``etsc-gym benchmark`` runs (``OUT/episodes/<agent>.json``), per
agent in both (in the order of the push-latency-v1 run's scorecard): the fall rates, their
difference (latency minus none) with the paired bootstrap 95 % interval and the exact McNemar
p of the scorecard
(:func:`etsc_gym.benchmark.scorecard.paired_scores`), and the episodes only one run fell in.
docs/realism.md shows the table::

    etsc-gym benchmark --split test --agent kdc ... --reference osc_tuned --out runs/bench_test
    etsc-gym benchmark --protocol push-latency-v1 --split test --agent kdc ... --out runs/lat
    python experiments/latency_benchmark.py runs/bench_test runs/lat --json OUT.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.scorecard import paired_scores


def load_records(out: Path, protocol: str) -> dict[str, list[dict[str, Any]]]:
    """Agent name -> records of a benchmark run directory (checked to be of ``protocol``)."""
    runs: dict[str, list[dict[str, Any]]] = {}
    paths = sorted((out / "episodes").glob("*.json"))
    card = out / "scorecard.json"
    if card.is_file():  # the scorecard's agent order
        order = list(json.loads(card.read_text())["agents"])
        paths.sort(key=lambda p: order.index(p.stem) if p.stem in order else len(order))
    for path in paths:
        data = json.loads(path.read_text())
        if data["protocol"] != protocol:
            raise SystemExit(f"{path} is a run of {data['protocol']!r}, expected {protocol!r}")
        runs[data["agent"]] = data["records"]
    if not runs:
        raise SystemExit(f"no episode records under {out / 'episodes'}")
    return runs


def compare(
    base: dict[str, list[dict[str, Any]]], latency: dict[str, list[dict[str, Any]]]
) -> dict[str, Any]:
    """Per agent in both runs: fall rates and the paired difference (latency minus none)."""
    out: dict[str, Any] = {}
    for name in [a for a in latency if a in base]:
        p = paired_scores(latency[name], base[name], "push-v1")
        pairs = p["episodes"]
        fell_latency = sum(bool(r["fell"]) for r in latency[name] if "error" not in r)
        fell_base = sum(bool(r["fell"]) for r in base[name] if "error" not in r)
        out[name] = {
            "episodes": pairs,
            "falls_push_v1": fell_base,
            "falls_push_latency_v1": fell_latency,
            "fall_rate_push_v1": fell_base / len(base[name]),
            "fall_rate_push_latency_v1": fell_latency / len(latency[name]),
            "falls_diff": p["falls_diff"],
            "falls_diff_ci": p["falls_diff_ci"],
            "only_latency_fell": p["only_agent_fell"],
            "only_push_v1_fell": p["only_reference_fell"],
            "mcnemar_p": p["mcnemar_p"],
        }
    return out


def table(rows: dict[str, Any]) -> str:
    """The comparison as a Markdown table."""
    lines = [
        "| agent | push-v1 fall rate [%] | push-latency-v1 fall rate [%] | difference [pp] "
        "(paired 95 %) | only with / only without latency fell | McNemar p |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lo, hi = r["falls_diff_ci"]
        lines.append(
            f"| {name} | {100 * r['fall_rate_push_v1']:.1f} | "
            f"{100 * r['fall_rate_push_latency_v1']:.1f} | {100 * r['falls_diff']:+.1f} "
            f"[{100 * lo:+.1f}, {100 * hi:+.1f}] | {r['only_latency_fell']} / "
            f"{r['only_push_v1_fell']} | {r['mcnemar_p']:.2g} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Command line: the two run directories, optionally --json."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("push_v1", type=Path, help="the push-v1 run's --out directory")
    parser.add_argument("push_latency_v1", type=Path, help="the push-latency-v1 run's --out")
    parser.add_argument("--json", type=Path, default=None, help="write the comparison here")
    args = parser.parse_args()
    rows = compare(
        load_records(args.push_v1, "push-v1"),
        load_records(args.push_latency_v1, "push-latency-v1"),
    )
    print(table(rows))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
