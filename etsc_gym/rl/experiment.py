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

With a ``protocol`` in the config the experiment runs on that benchmark instead (its training
distribution, learning curves on its validation split, test on its test split, against the best
analytic agent): :mod:`etsc_gym.rl.benchmark_experiment`.

The config is JSON (see ``experiments/rl_experiment.json``): ``{"train": {TrainConfig fields},
"seeds": [0, 1, 2], "validation_seed": 10000, "validation_episodes": 20, "test_seed": 20000,
"test_episodes": 100, ...}``; see :class:`ExperimentConfig`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from etsc_gym.rl.comparison import agent_summary, best_baseline, compare_to_baselines, verdict
from etsc_gym.rl.evaluate import Agent, evaluate_agents
from etsc_gym.rl.experiment_config import ExperimentConfig, reference_agent
from etsc_gym.rl.experiment_summary import write_summary
from etsc_gym.rl.experiment_train import train_stage
from etsc_gym.rl.selection import com_held, select_policy, validate_baselines, validate_runs

if TYPE_CHECKING:
    pass

TEST_FILE = "test_episodes.json"


def run_experiment(
    config: ExperimentConfig,
    out: Path,
    summary_dir: Path | None = None,
    backend: str = "auto",
    address: str | None = None,
    train_only: bool = False,
    session_seeds: Sequence[int] | None = None,
    store: Path | None = None,
) -> dict[str, Any]:
    """Train, select, test and report (module docs); returns the summary.

    Args:
        config: the experiment.
        out: the runs (out/seed<k>/) and the per-episode details.
        summary_dir: where summary.json, summary.md and the plots go (default out).
        backend: "auto", "ray" or "serial" (see `etsc_gym.jobs.run_jobs`).
        address: join this Ray cluster instead of starting a local one.
        train_only: stop after training (e.g. to evaluate later on another machine).
        session_seeds: only these of the config's seeds (a protocol's experiment across
            sessions: see `etsc_gym.rl.benchmark_experiment.run_benchmark_experiment`).
        store: the committed directory of finished seeds (a protocol's experiment only).
    """
    from etsc_gym.control.native import BACKEND_ENV
    from etsc_gym.jobs import resolve_backend

    backend = resolve_backend(backend, address)
    if config.protocol is not None:
        from etsc_gym.rl.benchmark_experiment import run_benchmark_experiment

        return run_benchmark_experiment(
            config,
            out,
            summary_dir,
            backend=backend,
            address=address,
            train_only=train_only,
            session_seeds=session_seeds,
            store=store,
        )
    if session_seeds is not None or store is not None:
        raise ValueError(
            "seeds and store (--seeds, --store) split the benchmark experiment across "
            "sessions: they need a config with a 'protocol' (e.g. experiments/rl_benchmark.json)"
        )
    summary_dir = summary_dir or out
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    train_config, compute_backend, runs = train_stage(config, out, backend, address)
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
