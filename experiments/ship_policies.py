r"""Ship each seed's selected policy of an rl-experiment under examples/policies/.

    python experiments/ship_policies.py runs/rl_hard --summary docs/rl/residual/summary.json \
        --prefix hard_ppo_osc --episode 20005

For every seed of the summary, its selected policy file (``seeds[i].selected.path`` in the run
``OUT/seed<k>/``) is exported without its optimizer state (:func:`etsc_gym.rl.export.
export_policy`) into ``examples/policies/<prefix>_seed<k>/``, with a ``policy.json`` naming
where it comes from and one documented test episode (``--episode SEED``, else the first test
episode in which the best baseline fell and the policy did not, else the first one), with the
policy's and the baseline's return, length and fall as the experiment measured them
(``OUT/test_episodes.json``).
``tests/test_rl.py`` replays these episodes.

For a benchmark experiment (a summary with a ``protocol``, e.g. ``docs/rl/summary.json``):

    python experiments/ship_policies.py runs/rl_benchmark --summary docs/rl/summary.json \
        --prefix push_v1_ppo_gains_osc

the documented episode is a test-split episode of the protocol (its ``index`` and seed; the
first where the best analytic agent fell and the policy did not, else the first), read from
the runner's records ``OUT/test/episodes/`` (:func:`etsc_gym.rl.shipped.benchmark_note`);
``tests/test_rl_benchmark.py`` replays it (:func:`etsc_gym.rl.shipped.replay_documented_episode`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from etsc_gym.rl.export import export_policy
from etsc_gym.rl.shipped import benchmark_note

POLICIES = Path(__file__).resolve().parents[1] / "examples" / "policies"


def documented_episode(
    policy: list[dict[str, Any]],
    baseline: list[dict[str, Any]],
    test_seed: int,
    episode_seed: int | None = None,
) -> dict[str, Any]:
    """Episode `episode_seed`, else the first where only the baseline fell (else the first)."""
    if episode_seed is not None:
        index = episode_seed - test_seed
        if not 0 <= index < len(policy):
            raise SystemExit(f"--episode {episode_seed} is not one of the test episodes")
    else:
        index = next(
            (
                i
                for i, (p, b) in enumerate(zip(policy, baseline, strict=True))
                if b["fell"] and not p["fell"]
            ),
            0,
        )
    keys = ("return", "length", "fell")
    return {
        "seed": test_seed + index,
        "policy": {k: policy[index][k] for k in keys},
        "baseline": {k: baseline[index][k] for k in keys},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the experiment's --out directory")
    parser.add_argument("--summary", type=Path, required=True, help="its summary.json")
    parser.add_argument("--prefix", default="hard_ppo_osc", help="policy directory prefix")
    parser.add_argument(
        "--dest", type=Path, default=POLICIES, help=f"where the policies go (default {POLICIES})"
    )
    parser.add_argument(
        "--episode", type=int, default=None, help="document this test episode seed for every policy"
    )
    args = parser.parse_args()
    summary = json.loads(args.summary.read_text())
    if "protocol" in summary:
        if args.episode is not None:
            raise SystemExit("--episode is for experiments without a protocol")
        for row in summary["seeds"]:
            note = benchmark_note(args.out, summary, int(row["seed"]))
            source = args.out / f"seed{row['seed']}" / row["selected"]["path"]
            dest = export_policy(source, args.dest / f"{args.prefix}_seed{row['seed']}", note=note)
            size = sum(p.stat().st_size for p in dest.iterdir()) / 1024
            print(f"{dest} ({size:.0f} kB): {json.dumps(note['documented_episode'])}")
        return
    test = json.loads((args.out / "test_episodes.json").read_text())
    for row in summary["seeds"]:
        seed = row["seed"]
        best = row["best_baseline"]
        source = args.out / f"seed{seed}" / row["selected"]["path"]
        episode = documented_episode(
            test[f"seed{seed}"], test[best], summary["test_seed"], args.episode
        )
        episode["baseline"]["controller"] = best
        note = {
            "env_id": summary["env_id"],
            "training_seed": seed,
            "selected": row["selected"],
            "test_falls": {"policy": row["policy"]["falls"], best: row["baselines"][best]["falls"]},
            "test_episodes": summary["test_episodes"],
            "compute_backend": summary.get("compute_backend"),
            "documented_episode": episode,
        }
        dest = export_policy(source, args.dest / f"{args.prefix}_seed{seed}", note=note)
        size = sum(p.stat().st_size for p in dest.iterdir()) / 1024
        print(f"{dest} ({size:.0f} kB): {json.dumps(episode)}")


if __name__ == "__main__":
    main()
