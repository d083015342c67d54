"""Choosing each seed's policy on the validation episodes (and the baselines' validation)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from etsc_gym.rl.comparison import agent_summary
from etsc_gym.rl.evaluate import Agent, evaluate_agents
from etsc_gym.rl.experiment_config import ExperimentConfig

VALIDATION_FILE = "validation.json"


def _candidate_key(run: Path, path: Path) -> str:
    return str(path.relative_to(run))


def com_held(row: dict[str, Any], com_limit_m: float | None) -> bool:
    """Whether a validation row's mean CoM error is within the limit (always, without one)."""
    return com_limit_m is None or row["com_error_rms_m"] <= com_limit_m


def select_policy(rows: list[dict[str, Any]], com_limit_m: float | None = None) -> dict[str, Any]:
    """The validation row with the fewest falls, then the highest mean return, then earliest.

    Each row has "falls", "return" (mean), "com_error_rms_m" (mean, m) and "order" (its
    position by training progress). With `com_limit_m` only the rows whose CoM error is at most
    that compete; if none is, the row with the lowest CoM error (then earliest) is chosen.
    """
    if com_limit_m is not None:
        held = [r for r in rows if com_held(r, com_limit_m)]
        if not held:
            return min(rows, key=lambda r: (r["com_error_rms_m"], r["order"]))
        rows = held
    return min(rows, key=lambda r: (r["falls"], -r["return"], r["order"]))


def validate_baselines(
    config: ExperimentConfig,
    env_id: str,
    env_kwargs: dict[str, Any],
    backend: str,
    address: str | None,
) -> dict[str, dict[str, Any]]:
    """Every baseline's `agent_summary` on the validation episodes (for "falls_com_held")."""
    results = evaluate_agents(
        {kind: Agent(kind) for kind in config.baselines},
        config.validation_episodes,
        config.validation_seed,
        env_id,
        env_kwargs,
        chunk=config.chunk,
        backend=backend,
        address=address,
        label="validation baseline chunks",
    )
    return {kind: agent_summary(episodes) for kind, episodes in results.items()}


def _load_cache(run: Path, settings: dict[str, int]) -> dict[str, Any]:
    path = run / VALIDATION_FILE
    if path.is_file():
        data = json.loads(path.read_text())
        if data.get("settings") == settings:
            rows: dict[str, Any] = data["rows"]
            return rows
    return {}


def validate_runs(
    runs: list[Path],
    config: ExperimentConfig,
    backend: str,
    address: str | None,
) -> list[list[dict[str, Any]]]:
    """Every policy file of every run on the validation episodes, as one set of parallel jobs.

    Returns one list of rows per run (path, steps, order, falls, mean return, mean CoM error);
    each run's rows are cached in run/validation.json (reused while the validation settings
    and the file's modification time are the same).
    """
    from etsc_gym.policy.files import checkpoint_steps, policy_files, run_config

    settings = {"seed": config.validation_seed, "episodes": config.validation_episodes}
    caches = [_load_cache(run, settings) for run in runs]
    files = [policy_files(run) for run in runs]
    todo: dict[str, Agent] = {}
    where: dict[str, tuple[int, str]] = {}
    for i, run in enumerate(runs):
        if not files[i]:
            raise FileNotFoundError(f"no policy files in {run}")
        train_cfg = run_config(run)
        for path in files[i]:
            key = _candidate_key(run, path)
            cached = caches[i].get(key)
            if cached is not None and cached["mtime"] == path.stat().st_mtime:
                continue
            name = f"{i}:{key}"
            todo[name] = Agent(
                train_cfg.get("controller", "idc"),
                str(path),
                train_cfg.get("action_mode", "residual"),
            )
            where[name] = (i, key)
    if todo:
        first = run_config(runs[0])
        results = evaluate_agents(
            todo,
            config.validation_episodes,
            config.validation_seed,
            first["env_id"],
            first.get("env_kwargs", {}),
            chunk=config.chunk,
            backend=backend,
            address=address,
            label="validation episode chunks",
        )
        for name, episodes in results.items():
            i, key = where[name]
            summary = agent_summary(episodes)
            caches[i][key] = {
                "falls": summary["falls"],
                "return": summary["return"]["mean"],
                "com_error_rms_m": summary["com_error_rms_m"]["mean"],
                "mtime": (runs[i] / key).stat().st_mtime,
            }
        for i, run in enumerate(runs):
            payload = {"settings": settings, "rows": caches[i]}
            (run / VALIDATION_FILE).write_text(json.dumps(payload, indent=2) + "\n")
    out = []
    for i, run in enumerate(runs):
        rows = []
        for order, path in enumerate(files[i]):
            key = _candidate_key(run, path)
            rows.append(
                {"path": key, "steps": checkpoint_steps(path), "order": order}
                | {k: caches[i][key][k] for k in ("falls", "return", "com_error_rms_m")}
            )
        out.append(rows)
    return out


# --------------------------------------------------------------------------------------------
# The experiment
# --------------------------------------------------------------------------------------------
