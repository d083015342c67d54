"""A trained residual policy against the three analytic baselines, on the same seeds.

:func:`compare_policy` runs the policy (deterministic, with the normalization statistics it was
trained with) and KDC, IDC and OSC with a zero residual through the same environment with the
same episode seeds, so every agent meets the same pushes, touchdown speeds and randomized
masses. It reports the mean and a 95% confidence interval (Student's t over episodes) of the
return, falls, CoM error, null-space error, foot slip and torque, and writes JSON, Markdown and
a plot.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.control.config import PAPER_CONTROLLERS
from etsc_gym.envs.evaluate import evaluate_baseline
from etsc_gym.envs.march.spaces import constant_action
from etsc_gym.reports import write_report_files

#: (metric key, title, multiplier for display, unit).
METRICS: tuple[tuple[str, str, float, str], ...] = (
    ("return", "return", 1.0, "-"),
    ("fell", "falls", 1.0, "fraction"),
    ("com_error_rms_m", "CoM error RMS", 1000.0, "mm"),
    ("null_error_rms", "null error RMS ‖ė_N‖", 1.0, "1/s"),
    ("foot_slip_max_m", "foot slip max", 1000.0, "mm"),
    ("torque_rms_Nm", "torque RMS", 1.0, "N m"),
)
BASELINES: tuple[str, ...] = PAPER_CONTROLLERS


def mean_ci(values: list[float], confidence: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of the Student-t confidence interval of the mean."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n < 2:
        return float(x.mean()), float("nan")
    from scipy import stats

    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return float(x.mean()), half


def summarize_agents(results: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Per agent and metric: mean, ci95 half-width, and the per-episode values."""
    out: dict[str, dict[str, Any]] = {}
    for agent, episodes in results.items():
        out[agent] = {}
        for key, *_ in METRICS:
            values = [float(e[key]) for e in episodes]
            mean, half = mean_ci(values)
            out[agent][key] = {"mean": mean, "ci95": half, "values": values}
    return out


def paired_differences(
    results: dict[str, list[dict[str, Any]]], agent: str = "policy"
) -> dict[str, dict[str, dict[str, float]]]:
    """Per baseline and metric: mean and ci95 of (agent - baseline) over the shared episodes.

    Every agent meets the same episode seeds (pushes, touchdown speeds, masses), so the
    per-episode differences remove the scenario's own variance from the comparison.
    """
    out: dict[str, dict[str, dict[str, float]]] = {}
    mine = results[agent]
    for other, episodes in results.items():
        if other == agent:
            continue
        out[other] = {}
        for key, *_ in METRICS:
            diff = [float(a[key]) - float(b[key]) for a, b in zip(mine, episodes, strict=True)]
            mean, half = mean_ci(diff)
            out[other][key] = {"mean": mean, "ci95": half}
    return out


@dataclass(frozen=True)
class Agent:
    """One agent of an evaluation: a base controller with a policy, a constant action or neither.

    Neither is the analytic baseline (the mode's baseline action).

    Attributes:
        controller: the analytic base controller (a name of `CONTROLLERS`).
        policy: a run directory or policy file (see `checkpoint_files`), or None.
        action_mode: the env's action mode the policy or the action acts in ("residual" for a
            baseline).
        action: a constant action held at every step, e.g. fixed gain multipliers in the
            "gains" mode (an analytic controller with other gains); None: the policy's action,
            or the mode's baseline action when there is no policy either: numbers in [-1, 1],
            as many as the mode's action dimension (checked on construction).
    """

    controller: str
    policy: str | None = None
    action_mode: str = "residual"
    action: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.action is None:
            return
        if self.policy is not None:
            raise ValueError("Agent: give a policy or a constant action, not both")
        action = constant_action(self.action, self.action_mode, "Agent.action")
        object.__setattr__(self, "action", action)


def _episodes_job(
    agent: Agent, env_id: str, env_kwargs: dict[str, Any], seed: int, episodes: int
) -> list[dict[str, Any]]:
    """Episodes seed .. seed + episodes - 1 of one agent (one Ray task or serial job)."""
    policy: Callable[[np.ndarray], np.ndarray] | None = None
    if agent.policy is not None:
        from etsc_gym.policy.sb3 import load_policy

        policy = load_policy(Path(agent.policy))
    elif agent.action is not None:
        constant = np.asarray(agent.action, dtype=np.float32)

        def constant_policy(obs: np.ndarray) -> np.ndarray:
            return constant

        policy = constant_policy

    from etsc_gym.control.native import resolve_backend

    results = evaluate_baseline(
        controller=agent.controller,
        episodes=episodes,
        seed=seed,
        policy=policy,
        env_id=env_id,
        env_kwargs={**env_kwargs, "action_mode": agent.action_mode},
    )
    backend = resolve_backend()  # the compute backend the env's simulation resolved, too
    return [{**episode, "compute_backend": backend} for episode in results]


def evaluate_agents(
    agents: dict[str, Agent],
    episodes: int,
    seed: int,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    chunk: int = 10,
    backend: str = "serial",
    address: str | None = None,
    label: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, list[dict[str, Any]]]:
    """Every agent on the episodes with seeds seed .. seed + episodes - 1, in chunks.

    The (agent, chunk of at most `chunk` episodes) pairs run as parallel jobs (Ray tasks with
    `backend` "ray" / "auto", see `etsc_gym.jobs`). Each episode is reset with its own
    seed, so the per-episode results are the same for any chunking and backend (tested).
    `progress(done, total)` is called after each job (default: with `label`, a "label: k/n"
    line on stderr). Returns agent name -> per-episode metrics in seed order.
    """
    from etsc_gym.jobs import print_progress, run_jobs

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be an int >= 1, got {chunk!r}")
    kwargs = dict(env_kwargs or {})
    starts = list(range(0, episodes, chunk))
    keys: list[str] = []
    jobs: list[tuple[Any, ...]] = []
    for name, agent in agents.items():
        for start in starts:
            keys.append(name)
            jobs.append((agent, env_id, kwargs, seed + start, min(chunk, episodes - start)))
    results = run_jobs(
        _episodes_job,
        jobs,
        backend=backend,
        address=address,
        progress=progress if progress is not None else print_progress(label) if label else None,
    )
    out: dict[str, list[dict[str, Any]]] = {name: [] for name in agents}
    for name, chunk_result in zip(keys, results, strict=True):
        out[name].extend(chunk_result)
    return out


def compare_policy(
    policy_path: Path,
    episodes: int = 10,
    seed: int = 1000,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    baselines: tuple[str, ...] = BASELINES,
    chunk: int = 10,
    backend: str = "serial",
    address: str | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate a trained policy and the baselines on seeds seed, ..., seed + episodes - 1.

    The environment, action mode and base controller default to the policy's training run.
    `chunk`, `backend` and `address` run the episodes in parallel (see `evaluate_agents`);
    `progress` shows a tqdm bar over the (agent, chunk) jobs on stderr.
    """
    from etsc_gym.policy.files import checkpoint_files, run_config

    checkpoint_files(policy_path)  # a missing file is a FileNotFoundError naming it, here
    train_cfg = run_config(policy_path)
    env_id = env_id or train_cfg.get("env_id", "ETSCMarch-v0")
    kwargs = {**train_cfg.get("env_kwargs", {}), **(env_kwargs or {})}
    mode = train_cfg.get("action_mode", "residual")
    base = train_cfg.get("controller", "idc")
    agents = {"policy": Agent(base, str(policy_path), mode)}
    agents.update({kind: Agent(kind) for kind in baselines})
    from tqdm import tqdm

    bar = tqdm(desc=f"{env_id} policy and baselines", unit="job", disable=not progress)

    def advance(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        results = evaluate_agents(
            agents,
            episodes,
            seed,
            env_id,
            kwargs,
            chunk=chunk,
            backend=backend,
            address=address,
            progress=advance,
        )
    finally:
        bar.close()
    return {
        "env_id": env_id,
        "env_kwargs": kwargs,
        "policy": str(policy_path),
        "policy_base_controller": base,
        "action_mode": mode,
        "episodes": episodes,
        "seeds": [seed + i for i in range(episodes)],
        "summary": summarize_agents(results),
        "paired_vs_policy": paired_differences(results),
        "episodes_detail": results,
    }


def compare_agent(
    spec: str,
    episodes: int = 10,
    seed: int = 0,
    env_id: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    baselines: tuple[str, ...] = PAPER_CONTROLLERS,
) -> dict[str, Any]:
    """Any benchmark agent spec and the baselines on seeds seed, ..., seed + episodes - 1.

    The report has the shape of :func:`compare_policy`'s (the agent in the "policy" column),
    so ``evaluate --agent SPEC --out D`` writes what ``evaluate --policy`` writes. The
    episodes run in this process, one agent after the other.
    """
    from etsc_gym.benchmark.agents import parse_agent

    name, agent = parse_agent(spec)
    env_id = env_id or "ETSCMarch-v0"
    kwargs = dict(env_kwargs or {})
    results = {
        "policy": evaluate_baseline(
            controller=agent.controller,
            episodes=episodes,
            seed=seed,
            policy=agent.make_policy(),
            env_id=env_id,
            env_kwargs={**kwargs, "action_mode": agent.action_mode, **agent.env_kwargs()},
        )
    }
    for kind in baselines:
        results[kind] = evaluate_baseline(
            controller=kind, episodes=episodes, seed=seed, env_id=env_id, env_kwargs=kwargs
        )
    return {
        "env_id": env_id,
        "env_kwargs": kwargs,
        "policy": name,
        "agent_spec": spec,
        "policy_base_controller": agent.controller,
        "action_mode": agent.action_mode,
        "episodes": episodes,
        "seeds": [seed + i for i in range(episodes)],
        "summary": summarize_agents(results),
        "paired_vs_policy": paired_differences(results),
        "episodes_detail": results,
    }


def cmd_evaluate_agent_report(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> int:
    """``etsc-gym evaluate --agent SPEC --out D``: the agent and the baselines, table and files."""
    try:
        report = compare_agent(
            args.agent, args.episodes, args.seed, env_id=args.env, env_kwargs=env_kwargs
        )
    except (ValueError, ImportError, FileNotFoundError) as exc:
        print(f"etsc-gym evaluate: error: {exc}", file=sys.stderr)
        return 2
    print(markdown_table(report))
    for path in write_report(report, Path(args.out)):
        print(f"wrote {path}")
    if args.json is not None:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(report, indent=2))
        print(f"wrote {path}")
    return 0


def policy_label(report: dict[str, Any]) -> str:
    """What the policy acts on, by its action mode: "OSC + residual", "OSC gains", ..."""
    base = str(report["policy_base_controller"]).upper()
    mode = report.get("action_mode", "residual")
    if mode == "gains":
        return f"{base} gains"
    if mode == "select":
        return "controller choice and gains"
    return f"{base} + residual"


def default_report_dir(policy_path: Path) -> Path:
    """Where ``evaluate --policy`` writes without --out: RUN_DIR/eval, or FILE_eval beside a file.

    A policy file (``model.zip``, ``best/best_model.zip``, a checkpoint) gets a directory of its
    own next to it, so the reports of two files of one run do not overwrite each other.
    """
    if policy_path.is_dir():
        return policy_path / "eval"
    return policy_path.with_name(f"{policy_path.stem}_eval")


def _cell(stat: dict[str, float], mult: float) -> str:
    mean, half = stat["mean"] * mult, stat["ci95"] * mult
    return f"{mean:.3f} ± {half:.3f}" if math.isfinite(half) else f"{mean:.3f}"


def markdown_table(report: dict[str, Any]) -> str:
    """The comparison as a Markdown table (mean ± 95% CI half-width over episodes)."""
    summary = report["summary"]
    agents = list(summary)
    names = {"policy": f"policy ({policy_label(report)})"}
    lines = [
        f"Environment `{report['env_id']}`, {report['episodes']} episodes, seeds "
        f"{report['seeds'][0]}..{report['seeds'][-1]} (the same for every agent). "
        "Mean ± 95% confidence half-width (Student t).",
        "",
        "| metric | " + " | ".join(names.get(a, a.upper()) for a in agents) + " |",
        "|---|" + "---|" * len(agents),
    ]
    for key, title, mult, unit in METRICS:
        cells = [_cell(summary[a][key], mult) for a in agents]
        lines.append(f"| {title} [{unit}] | " + " | ".join(cells) + " |")
    paired = report.get("paired_vs_policy")
    if paired:
        others = list(paired)
        lines += [
            "",
            "Policy minus baseline, paired over the same episodes (mean ± 95% half-width; an "
            "interval that excludes 0 is a difference the episodes resolve):",
            "",
            "| metric | " + " | ".join(f"policy - {o.upper()}" for o in others) + " |",
            "|---|" + "---|" * len(others),
        ]
        for key, title, mult, unit in METRICS:
            cells = [_cell(paired[o][key], mult) for o in others]
            lines.append(f"| {title} [{unit}] | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(report: dict[str, Any], path: Path) -> Path:
    """Bar charts with 95% confidence intervals, one panel per metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = report["summary"]
    agents = list(summary)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    colors = {
        "policy": "tab:blue",
        "kdc": "tab:orange",
        "idc": "tab:green",
        "osc": "tab:purple",
        "osc_full": "tab:red",
    }
    for ax, (key, title, mult, unit) in zip(axes.flat, METRICS, strict=True):
        means = [summary[a][key]["mean"] * mult for a in agents]
        errs = [np.nan_to_num(summary[a][key]["ci95"] * mult) for a in agents]
        ax.bar(
            range(len(agents)),
            means,
            yerr=errs,
            capsize=4,
            color=[colors.get(a, "gray") for a in agents],
        )
        ax.set_xticks(
            range(len(agents)), [a.upper() if a != "policy" else "policy" for a in agents]
        )
        ax.set_title(f"{title} [{unit}]", fontsize=10)
    fig.suptitle(f"{report['env_id']}: policy ({policy_label(report)}) vs baselines (95% CI)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(report: dict[str, Any], out_dir: Path) -> list[Path]:
    """evaluation.json, evaluation.md and evaluation.png in out_dir."""
    return write_report_files(
        out_dir,
        "evaluation",
        report,
        markdown_table(report),
        lambda: [plot(report, out_dir / "evaluation.png")],
    )


def cmd_evaluate_policy(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> int:
    """``etsc-gym evaluate --policy PATH``: the policy and the baselines, table and files."""
    policy_path = Path(args.policy)
    report = compare_policy(
        policy_path,
        episodes=args.episodes,
        seed=args.seed,
        env_id=args.env,
        env_kwargs=env_kwargs,
        progress=not getattr(args, "quiet", False),
    )
    print(markdown_table(report))
    out = Path(args.out) if args.out else default_report_dir(policy_path)
    for path in write_report(report, out):
        print(f"wrote {path}")
    return 0
