"""Run a protocol's episodes for agents: Ray tasks or serially, resumable, one record each.

:func:`run_agents` splits each agent's episodes of a split into chunks, runs each chunk as a
job (:func:`etsc_gym.jobs.run_jobs`: a Ray task, local by default or on a cluster, or
in this process) and writes each finished chunk into ``OUT/episodes/<agent>.json`` at once
(atomically). A new run with the same ``OUT`` skips the episodes already there (an episode
that raised is tried again). Every episode is the env reset with its own seed and
randomization (:meth:`etsc_gym.benchmark.protocol.Protocol.randomization`), so its record
does not depend on the chunking, the worker or the backend: Ray and serial runs give bitwise
the same records, hence the same scorecard.
"""

from __future__ import annotations

import json
import os
import re
import sys
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.agents import Agent, agent_json, check_agent_robot
from etsc_gym.benchmark.protocol import BenchEpisode, Protocol

__all__ = ["ENV_ID", "METRIC_KEYS", "run_agents", "run_bench_episode", "safe_name"]

#: The environment of every protocol episode.
ENV_ID = "ETSCMarch-v0"
#: Per-episode metrics kept in a record (etsc_gym.envs.evaluate.run_episode's).
METRIC_KEYS: tuple[str, ...] = (
    "fell",
    "diverged",
    "length",
    "return",
    "duration_s",
    "com_error_rms_m",
    "null_error_rms",
    "foot_slip_max_m",
    "torque_rms_Nm",
    "qp_failures",
    "torque_saturation_frac",
    "torque_over_limit_max_Nm",
    "task_jacobian_sigma_min",
    "qp_iterations_mean",
    "qp_kkt_residual_max",
)


def safe_name(name: str) -> str:
    """A file name for an agent name (characters other than [A-Za-z0-9._-] become '_')."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def make_env(agent: Agent, protocol: Protocol, backend: str | None = None) -> Any:
    """The agent's env for the protocol's episodes (protocol kwargs + the agent's own).

    ``backend`` is the env's compute backend ("native" or "python"; None: the env's default,
    ``ETSC_GYM_BACKEND`` else native).
    """
    import gymnasium as gym

    from etsc_gym.envs.registration import register_envs

    register_envs()
    return gym.make(
        ENV_ID,
        controller=agent.controller,
        action_mode=agent.action_mode,
        backend=backend,
        **protocol.env_kwargs(),
        **agent.env_kwargs(),
    )


def run_bench_episode(
    env: Any, protocol: Protocol, episode: BenchEpisode, policy: Callable[..., Any] | None
) -> dict[str, Any]:
    """One protocol episode in ``env``: its record (episode fields + metrics)."""
    from etsc_gym.envs.evaluate import run_episode

    env.unwrapped.randomization = protocol.randomization(episode)
    metrics = run_episode(env, policy, episode.seed)
    record: dict[str, Any] = {
        k: v for k, v in episode.to_json().items() if k not in ("split", "replicate")
    }
    record.update({k: metrics[k] for k in METRIC_KEYS})
    return record


def _episodes_job(agent: Agent, protocol: Protocol, split: str, indices: list[int]) -> list[dict]:
    """Run the split's episodes ``indices`` for one agent (a Ray task or a serial job)."""
    episodes = protocol.episodes(split)
    env = make_env(agent, protocol)
    out = []
    try:
        policy = agent.make_policy()
        for i in indices:
            try:
                out.append(run_bench_episode(env, protocol, episodes[i], policy))
            except Exception as exc:  # a failure is a record, never the end of the run
                out.append(
                    {
                        **episodes[i].to_json(),
                        "error": f"{type(exc).__name__}: {exc}",
                        "traceback": traceback.format_exc(limit=5),
                    }
                )
    finally:
        env.close()
    return out


def _load(path: Path, header: dict[str, Any]) -> dict[int, dict[str, Any]]:
    if not path.is_file():
        return {}
    data = json.loads(path.read_text())
    for key, value in header.items():
        if data.get(key) != value:
            raise ValueError(
                f"{path} holds another run ({key} = {data.get(key)!r}, this run {value!r}); "
                "use another --out"
            )
    return {int(r["index"]): r for r in data["records"] if "error" not in r}


def _save(path: Path, header: dict[str, Any], records: dict[int, dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {**header, "records": [records[i] for i in sorted(records)]}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=1) + "\n")
    os.replace(tmp, path)


def run_agents(
    agents: Mapping[str, Agent],
    protocol: Protocol,
    split: str,
    out: Path | None = None,
    limit: int | None = None,
    serial: bool = False,
    address: str | None = None,
    workers: int | None = None,
    chunk: int = 8,
    progress: bool = True,
    indices: list[int] | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """The records of every agent on the split's episodes (the first ``limit`` ones).

    ``indices`` selects other episodes of the split instead (e.g. a tuning subset).

    Returns agent name -> records in episode order (an episode that raised has an ``error``
    field instead of metrics). With ``out`` the records are saved and a re-run resumes.
    """
    from etsc_gym.jobs import run_jobs

    total = protocol.n_episodes(split)
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit must be an int >= 1, got {limit!r}")
    n = total if limit is None else min(limit, total)
    wanted = list(range(n)) if indices is None else sorted(set(indices))
    if wanted and not 0 <= wanted[0] <= wanted[-1] < total:
        raise ValueError(f"episode indices must be in [0, {total}), got {indices!r}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk!r}")
    for name, agent in agents.items():
        check_agent_robot(name, agent, protocol.robot)  # before any episode runs
    done: dict[str, dict[int, dict[str, Any]]] = {}
    headers: dict[str, dict[str, Any]] = {}
    jobs: list[tuple[Any, ...]] = []
    owners: list[str] = []
    for name, agent in agents.items():
        header = {
            "protocol": protocol.name,
            "protocol_version": protocol.version,
            "split": split,
            "agent": name,
            "agent_spec": json.loads(agent_json(agent)),
        }
        headers[name] = header
        path = None if out is None else out / "episodes" / f"{safe_name(name)}.json"
        done[name] = {} if path is None else _load(path, header)
        todo = [i for i in wanted if i not in done[name]]
        for start in range(0, len(todo), chunk):
            jobs.append((agent, protocol, split, todo[start : start + chunk]))
            owners.append(name)

    bar: Any = None
    if progress and jobs:
        from tqdm import tqdm

        bar = tqdm(total=sum(len(j[3]) for j in jobs), desc="episodes", unit="ep", file=sys.stderr)

    def save(i: int, records: list[dict[str, Any]]) -> None:
        name = owners[i]
        for r in records:
            done[name][int(r["index"])] = r
        if out is not None:
            path = out / "episodes" / f"{safe_name(name)}.json"
            _save(path, headers[name], done[name])
        if bar is not None:
            bar.update(len(records))

    try:
        run_jobs(
            _episodes_job,
            jobs,
            backend="serial" if serial else "ray",
            address=address,
            on_result=save,
            num_cpus=workers,
        )
    finally:
        if bar is not None:
            bar.close()
    keep = set(wanted)
    return {name: [done[name][i] for i in sorted(done[name]) if i in keep] for name in agents}
