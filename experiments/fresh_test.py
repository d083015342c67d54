r"""Score a stored benchmark experiment's selected policies on episodes no split has used.

    python experiments/fresh_test.py --summary docs/rl/residual_l300/summary.json \
        --out runs/fresh_l300 --write docs/rl/residual_l300/fresh

An experiment's test split chose nothing within that experiment, but a series of experiments
reads the same test split, and the next configuration is chosen after reading it. This runs
the protocol's test grid (the same cells and pushes, two seeds per cell; new draws of the
reset noise, masses and friction) with the seed base ``--seed-base`` (default 3,000,000:
training seeds stay below 1,000,000, validation starts at 1,000,000, test at 2,000,000), so
its episodes are ones that no selection, summary or document has seen. Scored, as the
experiment's test stage scores them: each seed's selected checkpoint (from the summary and its
store) and the summary's best analytic agent (built from the summary's config as the
experiment builds it); the scorecard (paired intervals against the best agent, the
common-episode CoM, the probability of improvement) goes to ``--write``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from etsc_gym.benchmark.agents import Agent, PolicyAgent
from etsc_gym.benchmark.protocol import Protocol, get_protocol
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.scorecard import build_scorecard, write_scorecard
from etsc_gym.rl.benchmark_experiment import POLICY_PREFIX, analytic_candidates
from etsc_gym.rl.experiment_config import ExperimentConfig
from etsc_gym.rl.experiment_store import stored_run

ROOT = Path(__file__).resolve().parents[1]


def fresh_protocol(base: Protocol, seed_base: int) -> Protocol:
    """`base` with its test episodes on seeds from `seed_base`, disjoint from every split's."""
    fresh = dataclasses.replace(
        base,
        name=f"{base.name}-fresh",
        seed_base=tuple((s, seed_base if s == "test" else b) for s, b in base.seed_base),
    )
    new = {e.seed for e in fresh.episodes("test")}
    for split, _ in base.seed_base:
        if new & {e.seed for e in base.episodes(split)}:
            raise ValueError(f"seed base {seed_base} overlaps the {split} split's seeds")
    if min(new) < base.min_split_seed():
        raise ValueError(f"seed base {seed_base} is below the splits' first seed (training seeds)")
    return fresh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", type=Path, required=True, help="a store-backed summary.json")
    parser.add_argument("--out", type=Path, required=True, help="episode records (resumable)")
    parser.add_argument("--write", type=Path, required=True, help="scorecard directory")
    parser.add_argument("--seed-base", type=int, default=3_000_000, help="first episode seed")
    parser.add_argument("--serial", action="store_true", help="run without Ray")
    args = parser.parse_args()

    summary = json.loads(args.summary.read_text())
    if "store" not in summary:
        parser.error(f"{args.summary} has no 'store' (only a stored experiment names its files)")
    protocol = fresh_protocol(get_protocol(summary["protocol"]), args.seed_base)
    store = ROOT / summary["store"]["dir"]
    agents: dict[str, Agent] = {
        f"{POLICY_PREFIX}{s['seed']}": PolicyAgent(
            str(stored_run(store, s["seed"]) / s["selected"]["path"])
        )
        for s in summary["seeds"]
    }
    best = summary["best_analytic_agent"]["name"]
    agents[best] = analytic_candidates(ExperimentConfig(**summary["config"]))[best]
    records = run_agents(agents, protocol, "test", out=args.out, serial=args.serial)
    card = build_scorecard(
        protocol,
        "test",
        records,
        reference=best,
        agent_specs={name: agent.describe() for name, agent in agents.items()},
    )
    card["fresh"] = {"experiment": str(args.summary), "seed_base": args.seed_base}
    for path in write_scorecard(card, args.write):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
