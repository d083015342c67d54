"""Shipped benchmark policies: the note that documents one test episode, and its replay.

A policy a benchmark RL experiment selected ships as a policy directory
(:func:`etsc_gym.rl.export.export_policy`) with a ``policy.json``: where it comes from, its
and the best analytic agent's test falls, and one *documented episode* of the protocol's test
split with the policy's and the agent's return, length and fall as the experiment's runner
measured them. :func:`replay_documented_episode` runs that episode again with the benchmark
runner, on the compute backend the note names, so a test can check that the shipped files
still act as the experiment measured.
``experiments/ship_policies.py`` writes the directories; ``examples/policies/`` holds them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.agents import PolicyAgent
from etsc_gym.benchmark.protocol import get_protocol
from etsc_gym.benchmark.runner import make_env, run_bench_episode, safe_name

__all__ = ["INFERENCE", "NOTE_FILE", "benchmark_note", "replay_documented_episode", "scored_fields"]

#: The note in a shipped policy directory.
NOTE_FILE = "policy.json"
#: The record fields a documented episode keeps.
EPISODE_KEYS = ("return", "length", "fell")
#: How the notes' figures were measured: the CPU-independent forward pass.
INFERENCE = "etsc_gym.policy.MlpPolicy (float64, fixed-order IEEE arithmetic)"


def _test_records(out: Path, agent: str) -> list[dict[str, Any]]:
    path = out / "test" / "episodes" / f"{safe_name(agent)}.json"
    records: list[dict[str, Any]] = json.loads(path.read_text())["records"]
    return sorted(records, key=lambda r: int(r["index"]))


def benchmark_note(out: Path, summary: dict[str, Any], seed: int) -> dict[str, Any]:
    """The ``policy.json`` of training seed ``seed`` of a benchmark experiment.

    Args:
        out: the experiment's ``--out`` directory (its runner records ``out/test/episodes/``).
        summary: its ``summary.json`` (with a ``protocol``).
        seed: one of its training seeds.

    The test falls and the documented episode come from the records (:func:`scored_fields`).
    """
    from etsc_gym.rl.benchmark_experiment import POLICY_PREFIX

    if "protocol" not in summary:
        raise ValueError("benchmark_note needs the summary of an experiment with a protocol")
    rows = {int(r["seed"]): r for r in summary["seeds"]}
    if seed not in rows:
        raise ValueError(f"seed {seed} is not one of the experiment's seeds {sorted(rows)}")
    row = rows[seed]
    best = summary["best_analytic_agent"]["name"]
    policy = _test_records(out, f"{POLICY_PREFIX}{seed}")
    agent = _test_records(out, best)
    return {
        "protocol": summary["protocol"],
        "protocol_version": summary["protocol_version"],
        "env_id": summary["env_id"],
        "training_seed": seed,
        "timesteps_per_seed": summary["timesteps_per_seed"],
        "selected": dict(row["selected"]),
        "test_episodes": summary["test_episodes"],
        "compute_backend": summary.get("compute_backend"),
        "inference": INFERENCE,
        **scored_fields(policy, agent, best),
    }


def scored_fields(
    policy: list[dict[str, Any]], agent: list[dict[str, Any]], best: str
) -> dict[str, Any]:
    """A note's ``test_falls`` and ``documented_episode`` from the runner's test records.

    The documented episode is the first test episode in which the agent ``best`` fell and the
    policy did not, else the first test episode.
    """
    policy = sorted(policy, key=lambda r: int(r["index"]))
    agent = sorted(agent, key=lambda r: int(r["index"]))
    index = next(
        (i for i, (p, b) in enumerate(zip(policy, agent, strict=True)) if b["fell"] > p["fell"]),
        0,
    )
    return {
        "test_falls": {
            "policy": sum(bool(r["fell"]) for r in policy),
            best: sum(bool(r["fell"]) for r in agent),
        },
        "documented_episode": {
            "split": "test",
            "index": int(policy[index]["index"]),
            "seed": int(policy[index]["seed"]),
            "policy": {k: policy[index][k] for k in EPISODE_KEYS},
            "baseline": {"agent": best, **{k: agent[index][k] for k in EPISODE_KEYS}},
        },
    }


def replay_documented_episode(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run a shipped policy's documented episode again: (its documented fields, the record).

    Raises:
        FileNotFoundError: ``path`` has no ``policy.json``.
        ValueError: the note documents no benchmark episode (an earlier, protocol-less
            experiment's policy) or names another version of the protocol.
    """
    note_path = Path(path) / NOTE_FILE
    if not note_path.is_file():
        raise FileNotFoundError(f"{note_path} is missing: not a shipped policy directory")
    note = json.loads(note_path.read_text())
    if "protocol" not in note:
        raise ValueError(f"{note_path} documents no benchmark episode (it has no 'protocol')")
    protocol = get_protocol(note["protocol"])
    if protocol.version != note["protocol_version"]:
        raise ValueError(
            f"{note_path} was measured on {protocol.name} version {note['protocol_version']}, "
            f"this is version {protocol.version}"
        )
    documented = note["documented_episode"]
    episode = protocol.episodes(documented["split"])[documented["index"]]
    if episode.seed != documented["seed"]:
        raise ValueError(
            f"{note_path}: episode {documented['index']} of {protocol.name}'s "
            f"{documented['split']} split has seed {episode.seed}, the note {documented['seed']}"
        )
    agent = PolicyAgent(str(path))
    env = make_env(agent, protocol, backend=note.get("compute_backend"))
    try:
        record = run_bench_episode(env, protocol, episode, agent.make_policy())
    finally:
        env.close()
    return documented, record
