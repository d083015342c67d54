r"""Re-measure every shipped policy's documented figures with the CPU-independent forward pass.

    etsc-gym benchmark --split test --out runs/rescore --agent osc \
        $(for d in examples/policies/*/; do echo --agent "$(basename $d)=$d"; done)
    python experiments/rescore_shipped.py runs/rescore

The figures of ``examples/policies/*/policy.json`` were measured with torch's float32
forward pass, whose last bits depend on the CPU's instruction set; the suite now evaluates
every policy with :class:`etsc_gym.policy.MlpPolicy` (the same bits on every x86-64 CPU). For a
benchmark policy (a note with a ``protocol``) the test falls and the documented episode are
rebuilt from the runner's test records in ``RESCORED/episodes/`` (the first episode where
``osc`` falls and the policy does not); for an earlier experiment's policy the documented
episode (its env and seed) is run again, and its ``test_falls`` stay the experiment's
(``test_falls_inference`` says so). The scorecard of that run is
``docs/benchmark/test_policies``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.runner import safe_name
from etsc_gym.envs.evaluate import evaluate_baseline
from etsc_gym.policy.files import run_config
from etsc_gym.policy.sb3 import load_policy
from etsc_gym.rl.shipped import EPISODE_KEYS, INFERENCE, NOTE_FILE, scored_fields

POLICIES = Path(__file__).resolve().parents[1] / "examples" / "policies"


def _records(rescored: Path, name: str) -> list[dict[str, Any]]:
    path = rescored / "episodes" / f"{safe_name(name)}.json"
    records: list[dict[str, Any]] = json.loads(path.read_text())["records"]
    return records


def renote(path: Path, rescored: Path) -> dict[str, Any]:
    """The policy directory's note with its figures measured again (module docs)."""
    note: dict[str, Any] = json.loads((path / NOTE_FILE).read_text())
    if "protocol" in note:
        best = note["documented_episode"]["baseline"]["agent"]
        fields = scored_fields(_records(rescored, path.name), _records(rescored, best), best)
        return {**note, **fields, "inference": INFERENCE}
    config = run_config(path)
    documented = note["documented_episode"]
    [episode] = evaluate_baseline(
        controller=config["controller"],
        seed=int(documented["seed"]),
        policy=load_policy(path),
        env_id=config["env_id"],
        env_kwargs={**config["env_kwargs"], "action_mode": config["action_mode"]},
    )
    policy = {k: episode[k] for k in EPISODE_KEYS}
    return {
        **note,
        "documented_episode": {**documented, "policy": policy},
        "inference": INFERENCE,
        # The experiment's own test episodes are not re-run here: its summary under docs/rl/
        # holds them, measured with torch's forward pass.
        "test_falls_inference": "torch float32 (the experiment's run; CPU-dependent bits)",
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rescored", type=Path, help="the benchmark run's --out directory")
    parser.add_argument("--policies", type=Path, default=POLICIES, help="the policy directories")
    args = parser.parse_args()
    for path in sorted(p for p in args.policies.iterdir() if (p / NOTE_FILE).is_file()):
        note = renote(path, args.rescored)
        (path / NOTE_FILE).write_text(json.dumps(note, indent=2) + "\n")
        print(f"{path.name}: {json.dumps(note['documented_episode'])}")


if __name__ == "__main__":
    main()
