"""The residual-RL experiment: train seeds, select on validation, test against every baseline.

One command reproduces it (``etsc-gym rl-experiment --config CONFIG.json``):

1. **train** every training seed (an independent SB3 run into ``out/seed<k>/``, in parallel as
   Ray tasks, see :func:`etsc_gym.rl.train.train_seeds`); a seed already trained is kept;
2. **select** each seed's policy among all its policy files (every checkpoint, the training's
   best model, the final model) on the validation episodes (seeds ``validation_seed`` ..
   ``validation_seed + validation_episodes - 1``, disjoint from the test seeds): fewest falls,
   ties broken by the higher mean return, then by the earlier checkpoint (``selection``
   "falls"); or the same among the candidates whose mean validation CoM error is at most the
   best baseline's on the same episodes ("falls_com_held", the target's two halves);
3. **test** every seed's selected policy and every analytic baseline (zero residual) on the
   same held-out test episodes (seeds ``test_seed`` ..), as parallel Ray tasks over episode
   chunks (per-episode results are the same as a serial run);
4. **report**: per seed, the policy's and every baseline's metrics (mean, 95 % Student-t
   half-width), the paired differences against every baseline, the best baseline (fewest test
   falls, ties: lower CoM error), the paired 95 % interval of the fall difference against it,
   an exact McNemar test on the discordant episodes, and whether the issue's target is met
   (the fall interval lies below 0 and the CoM error interval does not lie above 0). Written
   as ``summary.json``, ``summary.md`` and plots into the summary directory, the per-episode
   details into ``out/``.

The config is JSON (see ``examples/rl_experiment.json``): ``{"train": {TrainConfig fields},
"seeds": [0, 1, 2], "validation_seed": 10000, "validation_episodes": 20, "test_seed": 20000,
"test_episodes": 100, ...}``; see :class:`ExperimentConfig`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.rl.evaluate import METRICS, Agent, evaluate_agents, mean_ci, paired_differences

SUMMARY_FILE = "summary.json"
#: How each seed's policy is chosen on the validation episodes (`select_policy`).
SELECTION_RULES: tuple[str, ...] = ("falls", "falls_com_held")
VALIDATION_FILE = "validation.json"
TEST_FILE = "test_episodes.json"


def _int_at_least(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ValueError(f"ExperimentConfig.{name} must be an int >= {lo}, got {value!r}")
    return value


@dataclass(frozen=True)
class ExperimentConfig:
    """The whole experiment.

    Attributes:
        train: the training run of every seed, as `TrainConfig` keyword arguments (JSON form;
            its `seed` is replaced by each of `seeds`).
        seeds: the training seeds.
        validation_seed, validation_episodes: the selection episodes' seeds.
        test_seed, test_episodes: the held-out test episodes' seeds (disjoint from validation).
        baselines: the analytic controllers compared (default: every name of `CONTROLLERS`).
            The best of them on the test episodes is the one the issue's target is judged
            against.
        references: further analytic agents tested on the same episodes and compared with
            every seed's policy, without entering the choice of the best baseline: name ->
            ``{"controller": kind, "action_mode": mode, "action": [...], "description": text}``,
            a constant action held at every step (e.g. hand-tuned gain multipliers in the
            "gains" mode; see `Agent`). "description" is optional.
        selection: how each seed's policy is chosen on the validation episodes, one of
            `SELECTION_RULES`: "falls", the fewest falls; "falls_com_held", the fewest falls
            among the candidates whose mean CoM error is at most that of the best baseline
            (fewest falls) on the same validation episodes, which are then run for every
            baseline too (see `select_policy`).
        chunk: episodes per evaluation job.
        cpus_per_seed: CPUs each training task requests from Ray (None: the run's n_envs).
        compute_backend: the simulations' backend, "python" or "native" (see
            `etsc_gym.control.native`): `run_experiment` sets ``ETSC_GYM_BACKEND`` to it before
            any job starts, so a local Ray instance's workers inherit it (the workers of a
            cluster joined with an address must have it set themselves; every evaluated
            episode records the backend it ran on and a mismatch is an error). None: whatever
            ``ETSC_GYM_BACKEND`` says (else `DEFAULT_BACKEND` of that module).
        description: free text, copied into the summary.
    """

    train: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0, 1, 2)
    validation_seed: int = 10_000
    validation_episodes: int = 20
    test_seed: int = 20_000
    test_episodes: int = 100
    baselines: tuple[str, ...] = ()
    references: dict[str, dict[str, Any]] = field(default_factory=dict)
    selection: str = "falls"
    chunk: int = 10
    cpus_per_seed: float | None = None
    compute_backend: str | None = None
    description: str = ""

    def __post_init__(self) -> None:
        from etsc_gym.control.config import CONTROLLERS
        from etsc_gym.rl.train import config_from_dict

        object.__setattr__(self, "seeds", tuple(self.seeds))
        object.__setattr__(self, "baselines", tuple(self.baselines) or tuple(CONTROLLERS))
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"ExperimentConfig.seeds must be distinct ints, got {self.seeds!r}")
        for s in self.seeds:
            _int_at_least("seeds", s, 0)
        _int_at_least("validation_seed", self.validation_seed, 0)
        _int_at_least("test_seed", self.test_seed, 0)
        _int_at_least("validation_episodes", self.validation_episodes, 1)
        _int_at_least("test_episodes", self.test_episodes, 2)
        _int_at_least("chunk", self.chunk, 1)
        if self.selection not in SELECTION_RULES:
            raise ValueError(
                f"ExperimentConfig.selection must be one of {SELECTION_RULES}, "
                f"got {self.selection!r}"
            )
        val = range(self.validation_seed, self.validation_seed + self.validation_episodes)
        test = range(self.test_seed, self.test_seed + self.test_episodes)
        if val.start < test.stop and test.start < val.stop:
            raise ValueError(
                f"validation seeds {val.start}..{val.stop - 1} overlap the test seeds "
                f"{test.start}..{test.stop - 1}: they must be disjoint"
            )
        bad = [b for b in self.baselines if b not in CONTROLLERS]
        if bad:
            raise ValueError(f"unknown baselines {bad}; valid: {CONTROLLERS}")
        if not isinstance(self.references, dict):
            raise ValueError(
                f"ExperimentConfig.references must be a JSON object, got {self.references!r}"
            )
        for name in self.references:
            reference_agent(name, self.references[name], self.baselines)
        if self.cpus_per_seed is not None and not (
            isinstance(self.cpus_per_seed, (int, float))
            and math.isfinite(self.cpus_per_seed)
            and self.cpus_per_seed > 0
        ):
            raise ValueError(
                f"ExperimentConfig.cpus_per_seed must be None or > 0, got {self.cpus_per_seed!r}"
            )
        from etsc_gym.control.native import BACKENDS as COMPUTE_BACKENDS

        if self.compute_backend is not None and self.compute_backend not in COMPUTE_BACKENDS:
            raise ValueError(
                f"ExperimentConfig.compute_backend must be None or one of {COMPUTE_BACKENDS}, "
                f"got {self.compute_backend!r}"
            )
        config_from_dict(self.train)  # validates the training run

    @classmethod
    def from_json(cls, path: Path) -> ExperimentConfig:
        """Read a config file; unknown keys raise a TypeError naming them."""
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict):
            raise ValueError(f"{path}: the experiment config must be a JSON object")
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise TypeError(f"{path}: unknown experiment keys {unknown}; valid: {sorted(valid)}")
        return cls(**data)

    def to_json(self) -> dict[str, Any]:
        """The JSON form (what from_json reads)."""
        data = dataclasses.asdict(self)
        data["seeds"] = list(self.seeds)
        data["baselines"] = list(self.baselines)
        return data


REFERENCE_KEYS: tuple[str, ...] = ("controller", "action_mode", "action", "description")


def reference_agent(name: str, spec: Any, baselines: tuple[str, ...] = ()) -> Agent:
    """The `Agent` of one entry of `ExperimentConfig.references` (ValueError naming the fault)."""
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.envs.march.spaces import ACTION_MODES

    if not isinstance(name, str) or not name or name in baselines or name.startswith("seed"):
        raise ValueError(
            f"reference name {name!r} must be a non-empty string that is neither a baseline "
            f"{baselines} nor starts with 'seed' (the policies' names)"
        )
    if not isinstance(spec, dict):
        raise ValueError(f"reference {name!r} must be a JSON object, got {spec!r}")
    unknown = sorted(set(spec) - set(REFERENCE_KEYS))
    missing = [k for k in ("controller", "action_mode", "action") if k not in spec]
    if unknown or missing:
        raise ValueError(
            f"reference {name!r}: unknown keys {unknown}, missing keys {missing}; "
            f"valid: {list(REFERENCE_KEYS)} (description optional)"
        )
    if spec["controller"] not in CONTROLLERS:
        raise ValueError(
            f"reference {name!r}: controller must be one of {CONTROLLERS}, "
            f"got {spec['controller']!r}"
        )
    if spec["action_mode"] not in ACTION_MODES:
        raise ValueError(
            f"reference {name!r}: action_mode must be one of {ACTION_MODES}, "
            f"got {spec['action_mode']!r}"
        )
    if not isinstance(spec["action"], (list, tuple)):
        raise ValueError(f"reference {name!r}: action must be a list, got {spec['action']!r}")
    return Agent(spec["controller"], None, spec["action_mode"], tuple(spec["action"]))


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------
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
    from etsc_gym.rl.train import checkpoint_steps, policy_files, run_config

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
def run_experiment(
    config: ExperimentConfig,
    out: Path,
    summary_dir: Path | None = None,
    backend: str = "auto",
    address: str | None = None,
    train_only: bool = False,
) -> dict[str, Any]:
    """Train, select, test and report (module docs); returns the summary.

    Args:
        config: the experiment.
        out: the runs (out/seed<k>/) and the per-episode details.
        summary_dir: where summary.json, summary.md and the plots go (default out).
        backend: "auto", "ray" or "serial" (see `etsc_gym.rl.parallel.run_jobs`).
        address: join this Ray cluster instead of starting a local one.
        train_only: stop after training (e.g. to evaluate later on another machine).
    """
    from etsc_gym.control.native import BACKEND_ENV
    from etsc_gym.control.native import resolve_backend as resolve_compute_backend
    from etsc_gym.rl.parallel import resolve_backend
    from etsc_gym.rl.train import config_from_dict, train_seeds

    backend = resolve_backend(backend, address)
    if config.compute_backend is not None:
        os.environ[BACKEND_ENV] = config.compute_backend  # before Ray starts its workers
    compute_backend = resolve_compute_backend()
    summary_dir = summary_dir or out
    out.mkdir(parents=True, exist_ok=True)
    (out / "experiment_config.json").write_text(json.dumps(config.to_json(), indent=2) + "\n")
    train_config = config_from_dict(config.train)
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    runs = train_seeds(
        train_config,
        list(config.seeds),
        out,
        backend=backend,
        address=address,
        skip_done=True,
        cpus_per_seed=config.cpus_per_seed,
    )
    timings["train_s"] = time.perf_counter() - t0
    if train_only:
        return {"runs": [str(r) for r in runs], "timings_s": timings}

    t0 = time.perf_counter()
    validation = dict(zip(config.seeds, validate_runs(runs, config, backend, address), strict=True))
    selection: dict[str, Any] = {"rule": config.selection}
    com_limit = None
    if config.selection == "falls_com_held":
        val_baselines = validate_baselines(
            config, train_config.env_id, train_config.env_kwargs, backend, address
        )
        best_val = best_baseline(val_baselines)
        com_limit = float(val_baselines[best_val]["com_error_rms_m"]["mean"])
        selection.update(
            baseline=best_val,
            com_limit_m=com_limit,
            baselines={
                kind: {"falls": v["falls"], "com_error_rms_m": v["com_error_rms_m"]["mean"]}
                for kind, v in val_baselines.items()
            },
        )
    selected = {seed: select_policy(rows, com_limit) for seed, rows in validation.items()}
    timings["validation_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    agents: dict[str, Agent] = {
        f"seed{seed}": Agent(
            train_config.controller, str(run / selected[seed]["path"]), train_config.action_mode
        )
        for seed, run in zip(config.seeds, runs, strict=True)
    }
    agents.update({kind: Agent(kind) for kind in config.baselines})
    agents.update({name: reference_agent(name, spec) for name, spec in config.references.items()})
    test = evaluate_agents(
        agents,
        config.test_episodes,
        config.test_seed,
        train_config.env_id,
        train_config.env_kwargs,
        chunk=config.chunk,
        backend=backend,
        address=address,
        label="test episode chunks",
    )
    timings["test_s"] = time.perf_counter() - t0
    ran_on = sorted({str(e.get("compute_backend")) for eps in test.values() for e in eps})
    if ran_on != [compute_backend]:
        raise RuntimeError(
            f"the test episodes ran on the compute backends {ran_on}, expected "
            f"[{compute_backend!r}] (a Ray cluster's workers need {BACKEND_ENV} set)"
        )
    (out / TEST_FILE).write_text(json.dumps(test, indent=2) + "\n")

    baselines = {kind: test[kind] for kind in config.baselines}
    seeds = []
    for seed, run in zip(config.seeds, runs, strict=True):
        row: dict[str, Any] = {
            "seed": seed,
            "run": str(run),
            "selected": selected[seed],
            "com_held_on_validation": com_held(selected[seed], com_limit),
            "validation": validation[seed],
        }
        row.update(compare_to_baselines(test[f"seed{seed}"], baselines))
        row["vs_references"] = {
            name: verdict(test[f"seed{seed}"], test[name]) for name in config.references
        }
        seeds.append(row)
    references = {
        name: {"spec": spec, "test": agent_summary(test[name])}
        for name, spec in config.references.items()
    }
    summary: dict[str, Any] = {
        "env_id": train_config.env_id,
        "env_kwargs": train_config.env_kwargs,
        "test_episodes": config.test_episodes,
        "test_seed": config.test_seed,
        "validation_episodes": config.validation_episodes,
        "validation_seed": config.validation_seed,
        "baselines": list(config.baselines),
        "selection": selection,
        "seeds": seeds,
        "target_met_every_seed": all(s["target_met"] for s in seeds),
        "references": references,
        "beats_references_every_seed": {
            name: all(s["vs_references"][name]["met"] for s in seeds) for name in references
        },
        "config": config.to_json(),
        "parallel": backend,
        "compute_backend": compute_backend,
        "timings_s": timings,
    }
    write_summary(summary, summary_dir)
    return summary


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------
def _pm(stat: dict[str, float], mult: float = 1.0, digits: int = 2) -> str:
    mean, half = stat["mean"] * mult, stat["ci95"] * mult
    if not math.isfinite(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def _iv(values: list[float], mult: float = 1.0, digits: int = 2) -> str:
    lo, hi = (v * mult for v in values)
    return f"[{lo:+.{digits}f}, {hi:+.{digits}f}]"


def _label(row: dict[str, Any]) -> str:
    """A seed row's name in tables and plots: its "label" if it has one, else "seed <k>"."""
    return str(row.get("label", f"seed {row['seed']}"))


def markdown_summary(summary: dict[str, Any]) -> str:
    """The summary's tables in Markdown."""
    n = summary["test_episodes"]
    s0 = summary["test_seed"]
    base = summary["baselines"]
    lines = [
        f"`{summary['env_id']}`: each training seed's policy, selected on "
        f"{summary['validation_episodes']} validation episodes (seeds "
        f"{summary['validation_seed']}..), against every analytic baseline on the same {n} "
        f"held-out test episodes (seeds {s0}..{s0 + n - 1}). Falls are counts out of {n}; "
        "intervals are paired 95 % Student-t intervals of policy minus the best baseline "
        "(fewest test falls).",
        *_markdown_selection(summary),
        "",
        "| seed | selected | val falls | val CoM RMS [mm] | policy falls | "
        + " | ".join(f"{b.upper()} falls" for b in base)
        + " | best | Δ falls vs best | McNemar p | Δ CoM RMS vs best [mm] | target |",
        "|---|---|---|---|---|" + "---|" * len(base) + "---|---|---|---|---|",
    ]
    for s in summary["seeds"]:
        cells = [
            _label(s),
            f"`{s['selected']['path']}`",
            str(s["selected"]["falls"]),
            f"{1e3 * s['selected']['com_error_rms_m']:.2f}",
            str(s["policy"]["falls"]),
            *(str(s["baselines"][b]["falls"]) for b in base),
            s["best_baseline"].upper(),
            _iv(s["paired_falls_vs_best"], digits=3),
            f"{s['mcnemar_vs_best']['p_value']:.3f}",
            _iv(s["paired_com_error_vs_best_m"], 1000.0),
            "met" if s["target_met"] else "not met",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Mean ± 95 % half-width over the test episodes:",
        "",
        "| metric | "
        + " | ".join(_label(s) for s in summary["seeds"])
        + " | "
        + " | ".join(b.upper() for b in base)
        + " |",
        "|---|" + "---|" * (len(summary["seeds"]) + len(base)),
    ]
    first = summary["seeds"][0]
    for key, title, mult, unit in METRICS:
        cells = [_pm(s["policy"][key], mult) for s in summary["seeds"]]
        cells += [_pm(first["baselines"][b][key], mult) for b in base]
        lines.append(f"| {title} [{unit}] | " + " | ".join(cells) + " |")
    lines += _markdown_references(summary)
    t = summary.get("timings_s", {})
    if t:
        lines += ["", "Wall time: " + ", ".join(f"{k[:-2]} {v / 60:.1f} min" for k, v in t.items())]
    if "compute_backend" in summary:
        lines += [
            "",
            f"Compute backend: {summary['compute_backend']}; jobs: {summary.get('parallel', '?')}",
        ]
    return "\n".join(lines) + "\n"


def _markdown_selection(summary: dict[str, Any]) -> list[str]:
    """The selection rule in a sentence (none for the plain "falls" rule)."""
    selection = summary.get("selection", {})
    if selection.get("rule") != "falls_com_held":
        return []
    held = sum(bool(s["com_held_on_validation"]) for s in summary["seeds"])
    return [
        "",
        "Each seed's policy is the one with the fewest validation falls among its checkpoints "
        f"whose mean validation CoM error is at most {1e3 * selection['com_limit_m']:.2f} mm, "
        f"{selection['baseline'].upper()}'s (the best baseline on the validation episodes); "
        f"{held} of {len(summary['seeds'])} seeds had such a checkpoint (a seed without one "
        "takes its lowest CoM error).",
    ]


def _markdown_references(summary: dict[str, Any]) -> list[str]:
    """The references' table (none: no lines)."""
    references = summary.get("references", {})
    if not references:
        return []
    n = summary["test_episodes"]
    lines = [
        "",
        "References (not among the baselines the target is judged against), on the same test "
        "episodes; each seed's policy against each:",
        "",
        "| reference | agent | falls | CoM RMS [mm] | seed | Δ falls (paired 95 %) | "
        "McNemar p | Δ CoM RMS [mm] | fewer falls, CoM not worse |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ref in references.items():
        spec = ref["spec"]
        agent = f"{spec['controller']}, {spec['action_mode']} {list(spec['action'])}"
        for i, s in enumerate(summary["seeds"]):
            v = s["vs_references"][name]
            head = (
                [
                    name,
                    agent,
                    f"{ref['test']['falls']}/{n}",
                    _pm(ref["test"]["com_error_rms_m"], 1e3),
                ]
                if i == 0
                else ["", "", "", ""]
            )
            cells = [
                *head,
                _label(s),
                _iv(v["paired_falls"], digits=3),
                f"{v['mcnemar']['p_value']:.3f}",
                _iv(v["paired_com_error_m"], 1000.0),
                "yes" if v["met"] else "no",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def plot_summary(summary: dict[str, Any], summary_dir: Path) -> list[Path]:
    """summary_falls.png (test falls with 95 % intervals) and validation_curve.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    n = summary["test_episodes"]
    base = summary["baselines"]
    first = summary["seeds"][0]
    references = summary.get("references", {})
    names = [_label(s) for s in summary["seeds"]] + [b.upper() for b in base] + list(references)
    stats = (
        [s["policy"]["fell"] for s in summary["seeds"]]
        + [first["baselines"][b]["fell"] for b in base]
        + [ref["test"]["fell"] for ref in references.values()]
    )
    fig, ax = plt.subplots(figsize=(1.2 * len(names) + 2, 3.5))
    colors = (
        ["tab:blue"] * len(summary["seeds"])
        + ["tab:gray"] * len(base)
        + ["tab:green"] * len(references)
    )
    ax.bar(
        range(len(names)),
        [st["mean"] for st in stats],
        yerr=[np.nan_to_num(st["ci95"]) for st in stats],
        capsize=4,
        color=colors,
    )
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel(f"fall rate over {n} test episodes")
    ax.set_title(f"{summary['env_id']}: selected policies vs baselines (95 % CI)", fontsize=10)
    fig.tight_layout()
    paths.append(summary_dir / "summary_falls.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for s in summary["seeds"]:
        rows = [r for r in s["validation"] if r["steps"] is not None]
        if not rows:
            continue
        steps = [r["steps"] for r in rows]
        axes[0].plot(steps, [r["falls"] for r in rows], "o-", label=_label(s))
        axes[1].plot(steps, [r["return"] for r in rows], "o-", label=_label(s))
    axes[0].set_ylabel(f"falls / {summary['validation_episodes']} validation episodes")
    axes[1].set_ylabel("mean validation return")
    for ax in axes:
        ax.set_xlabel("training steps (checkpoint)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(summary_dir / "validation_curve.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_summary(summary: dict[str, Any], summary_dir: Path) -> list[Path]:
    """summary.json, summary.md and (with matplotlib) the plots in summary_dir."""
    summary_dir.mkdir(parents=True, exist_ok=True)
    paths = [summary_dir / SUMMARY_FILE, summary_dir / "summary.md"]
    paths[0].write_text(json.dumps(summary, indent=2) + "\n")
    paths[1].write_text(markdown_summary(summary))
    try:
        paths += plot_summary(summary, summary_dir)
    except ImportError as exc:  # matplotlib is the "plots" extra
        print(f"plots skipped: {exc}", file=sys.stderr)
    return paths
