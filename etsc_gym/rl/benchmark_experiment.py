"""The RL experiment on a benchmark protocol: learning curves, selection and test on its splits.

``etsc-gym rl-experiment --config CONFIG.json`` runs it when the config names a ``protocol``
(see :class:`etsc_gym.rl.experiment_config.ExperimentConfig`; ``experiments/rl_benchmark.json``
is the real one). Its stages, each kept when already done (a re-run with the same ``--out``
resumes):

1. **train** every seed on the protocol's training distribution (``ETSCMarch-v0`` with the
   protocol's env kwargs, one chest push per episode drawn from the grid's ranges, seeds below
   the splits'; :func:`etsc_gym.rl.train.train_seeds`, Ray tasks), a checkpoint every
   ``train.checkpoint_every`` steps;
2. **curve**: every checkpoint of every seed, every baseline and every reference on the first
   ``validation_limit`` validation episodes with the benchmark runner
   (:func:`etsc_gym.benchmark.runner.run_agents`: Ray tasks over episode chunks, resumable);
   the best analytic agent is the candidate with the fewest falls (ties: the lower mean CoM
   error); each seed's policy is its checkpoint chosen by the config's ``selection`` rule
   (:func:`etsc_gym.rl.selection.select_policy`; "falls_com_held" keeps the checkpoints whose
   mean CoM error is at most the best analytic agent's);
3. **test**: the selected policies and the best analytic agent on the first ``test_limit``
   test episodes (None: the whole split);
4. **report**: the test scorecard against the best analytic agent
   (:func:`etsc_gym.benchmark.scorecard.build_scorecard`: per seed the paired bootstrap
   interval of the fall difference, of the CoM error difference on all episodes
   (``paired_com_error_vs_best_m``) and on the episodes neither fell on
   (``paired_com_error_common_vs_best_m``, the one the verdict uses:
   ``com_not_resolvably_worse`` when its interval does not lie above 0), McNemar's exact test;
   over the seeds the probability of improvement over the grid cells with its stratified
   bootstrap interval), the verdict per seed and over the seeds, the time of every stage
   (summed over the sittings of a resumed run, ``OUT/timings.json``), written by
   :func:`etsc_gym.rl.benchmark_summary.write_benchmark_summary`.

Across sessions (``--seeds K ... --store DIR``): a call trains and scores only the seeds given
(stages 1 and 2 without the analytic agents), stores each finished seed in ``DIR/seed<k>/``
(:mod:`etsc_gym.rl.experiment_store`: its curve and its exported policy files, committed to
git) and stops; the call that finds every seed trained or stored selects from the stored
curves, tests the stored policy files and reports, so a fresh clone with an empty ``--out``
finishes the experiment.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.agents import Agent, AnalyticAgent, PolicyAgent
from etsc_gym.benchmark.protocol import Protocol, get_protocol
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.scorecard import build_scorecard, paired_scores
from etsc_gym.rl.experiment_config import ExperimentConfig, preset_reference
from etsc_gym.rl.experiment_store import (
    StoredSeed,
    check_seeds,
    check_store,
    curve_settings,
    is_trained,
    load_stored,
    rewrite_curve,
    store_seed,
)
from etsc_gym.rl.selection import com_held, select_policy

__all__ = [
    "POLICY_PREFIX",
    "analytic_candidates",
    "best_analytic",
    "budget_trajectory",
    "curve_rows",
    "curve_trend",
    "front_verdict",
    "run_benchmark_experiment",
]

#: The wall time of every stage [s], summed over the sittings of a resumed run (in OUT).
TIMINGS_FILE = "timings.json"
#: The test scorecard's name of seed k's selected policy: POLICY_PREFIX + k (a seed group).
POLICY_PREFIX = "policy_seed"


def analytic_candidates(config: ExperimentConfig) -> dict[str, AnalyticAgent]:
    """The baselines and the references as benchmark agents (the best analytic's candidates)."""
    out: dict[str, AnalyticAgent] = {kind: AnalyticAgent(kind) for kind in config.baselines}
    for name, spec in config.references.items():
        if "preset" in spec:
            preset = preset_reference(name, spec, config.baselines)
            from etsc_gym.control.presets import load_preset

            out[name] = AnalyticAgent(load_preset(preset).controller, preset=preset)
        else:
            out[name] = AnalyticAgent(
                spec["controller"], spec["action_mode"], tuple(spec["action"])
            )
    return out


def _mean(records: list[dict[str, Any]], key: str) -> float:
    ok = [float(r[key]) for r in records if "error" not in r]
    return sum(ok) / len(ok) if ok else float("nan")


def validation_row(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Falls, episodes, errors, mean return and mean CoM error [m] of validation records."""
    ok = [r for r in records if "error" not in r]
    return {
        "episodes": len(ok),
        "errors": len(records) - len(ok),
        "falls": sum(bool(r["fell"]) for r in ok),
        "return": _mean(records, "return"),
        "com_error_rms_m": _mean(records, "com_error_rms_m"),
    }


def best_analytic(rows: dict[str, dict[str, Any]]) -> str:
    """The candidate with the fewest validation falls; ties: the lower mean CoM error."""
    return min(rows, key=lambda n: (rows[n]["falls"], rows[n]["com_error_rms_m"]))


def curve_rows(run: Path) -> list[tuple[int, Path]]:
    """(steps, checkpoint file) of every checkpoint of a run, by steps (the learning curve)."""
    from etsc_gym.policy.files import checkpoint_steps

    found = [(checkpoint_steps(p), p) for p in (run / "checkpoints").glob("model_*_steps.zip")]
    rows = sorted((s, p) for s, p in found if s is not None)
    if not rows:
        raise FileNotFoundError(f"no checkpoints model_<N>_steps.zip in {run / 'checkpoints'}")
    return rows


def curve_trend(curve: list[dict[str, Any]]) -> dict[str, Any]:
    """Do more steps still help? Theil-Sen slopes of a learning curve, with 95 % intervals.

    The slope of the validation fall rate [percentage points per 10^5 env steps] over the
    whole curve and over its second half (the checkpoints from the middle one on), each with
    scipy's 95 % interval (:func:`scipy.stats.theilslopes`), and Kendall's tau of falls
    against steps over the whole curve with its two-sided p. A second-half interval that
    holds 0 says the curve has flattened at this budget; one below 0 says it still falls.
    Fewer than 3 points give None for that part.
    """
    from scipy import stats

    def slope(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
        if len(rows) < 3:
            return None
        x = [r["steps"] / 1e5 for r in rows]
        y = [100.0 * r["falls"] / max(r["episodes"], 1) for r in rows]
        if len(set(y)) == 1:
            return {"pp_per_1e5_steps": 0.0, "ci95": [0.0, 0.0], "points": len(rows)}
        res = stats.theilslopes(y, x, alpha=0.95)
        return {
            "pp_per_1e5_steps": float(res.slope),
            "ci95": [float(res.low_slope), float(res.high_slope)],
            "points": len(rows),
        }

    tau: dict[str, Any] | None = None
    if len(curve) >= 3 and len({r["falls"] for r in curve}) > 1:
        res = stats.kendalltau([r["steps"] for r in curve], [r["falls"] for r in curve])
        tau = {"tau": float(res.statistic), "p": float(res.pvalue)}
    return {
        "whole": slope(curve),
        "second_half": slope(curve[(len(curve) - 1) // 2 :]),
        "kendall_falls_vs_steps": tau,
    }


def front_verdict(paired: dict[str, Any]) -> dict[str, Any]:
    """A policy against one front point (paired scores, policy minus point): met or not, why.

    Met when the falls are resolvably fewer (the paired 95 % interval of the fall-rate
    difference lies below 0) or when the point's CoM error is resolvably better on the episodes
    both survive (the interval of that difference lies above 0: the point buys its falls with
    better tracking, so fewer falls are not asked of the policy).
    """
    ci = paired["falls_diff_ci"]
    fewer = ci is not None and ci[1] < 0
    common = paired["com_error_rms_common_m"]
    point_better = common["diff_ci"] is not None and common["diff_ci"][0] > 0
    return {
        "falls_diff": paired["falls_diff"],
        "falls_diff_ci": ci,
        "mcnemar_p": paired["mcnemar_p"],
        "com_error_common_m": {
            "episodes": common["episodes"],
            "diff": common["diff"],
            "ci": common["diff_ci"],
        },
        "fewer_falls_resolved": bool(fewer),
        "point_com_resolvably_better": bool(point_better),
        "met": bool(fewer or point_better),
    }


#: At most this many rows of a run's multiplier trajectory go into the summary.
BUDGET_ROWS = 100


def budget_trajectory(run: Path, budget_m: float | None) -> dict[str, Any] | None:
    """A run's CoM budget and its multiplier λ's trajectory from budget.csv (None: no budget).

    The trajectory is thinned to at most `BUDGET_ROWS` evenly spaced updates (the last one
    kept); the means are over all updates of the run's last tenth.
    """
    from etsc_gym.rl.budget import BUDGET_FILE, read_budget_rows

    path = Path(run) / BUDGET_FILE
    if budget_m is None or not path.is_file():
        return None
    rows = read_budget_rows(path)
    if not rows:
        return None
    step = max(1, math.ceil(len(rows) / BUDGET_ROWS))
    kept = rows[::step]
    if kept[-1] is not rows[-1]:
        kept.append(rows[-1])
    tail = rows[-max(1, len(rows) // 10) :]
    return {
        "budget_m": budget_m,
        "updates": len(rows),
        "final_lambda": rows[-1]["lambda"],
        "max_lambda": max(r["lambda"] for r in rows),
        "last_tenth_mean_lambda": sum(r["lambda"] for r in tail) / len(tail),
        "last_tenth_mean_cost_m": sum(r["cost"] for r in tail) / len(tail),
        "trajectory": [
            {"steps": int(r["steps"]), "lambda": r["lambda"], "cost_m": r["cost"]} for r in kept
        ],
    }


def _curve_name(seed: int, steps: int) -> str:
    return f"seed{seed}_at_{steps}"


def run_benchmark_experiment(
    config: ExperimentConfig,
    out: Path,
    summary_dir: Path | None = None,
    backend: str = "ray",
    address: str | None = None,
    train_only: bool = False,
    progress: bool = True,
    session_seeds: Sequence[int] | None = None,
    store: Path | None = None,
) -> dict[str, Any]:
    """Train, score the curves, select, test and report (module docs); returns the summary.

    With `session_seeds` only those are trained and scored; the selection, test and report follow
    only once every seed of the config is trained in `out` or stored in `store`, else the
    return is a progress report with ``pending_seeds`` (nothing written to `summary_dir`).

    Args:
        config: the experiment (its ``protocol`` set).
        out: the runs (out/seed<k>/), the runner's episodes (out/validation/, out/test/).
        summary_dir: where summary.json, summary.md and the figures go (default out).
        backend: "ray" or "serial" (resolved by the caller).
        address: join this Ray cluster instead of starting a local one.
        train_only: stop after training.
        progress: the runner's progress bars.
        session_seeds: the seeds of this call, among the config's (default: all of them).
        store: a committed directory of finished seeds (:mod:`etsc_gym.rl.experiment_store`):
            a seed stored there is never trained again, and every seed finished here is
            stored there.
    """
    from etsc_gym.rl.benchmark_summary import write_benchmark_summary
    from etsc_gym.rl.experiment_train import train_stage
    from etsc_gym.rl.train import seed_dir

    if config.protocol is None:
        raise ValueError("run_benchmark_experiment needs a config with a protocol")
    protocol: Protocol = get_protocol(config.protocol)
    summary_dir = summary_dir or out
    out.mkdir(parents=True, exist_ok=True)
    serial = backend == "serial"
    timings_file = out / TIMINGS_FILE
    earlier: dict[str, float] = (
        json.loads(timings_file.read_text()) if timings_file.is_file() else {}
    )
    timings: dict[str, float] = {}

    def stage_done(name: str, t0: float) -> None:
        # The stage's wall time summed over the sittings of a resumed run.
        timings[name] = float(earlier.get(name, 0.0)) + time.perf_counter() - t0
        timings_file.write_text(json.dumps({**earlier, **timings}, indent=2) + "\n")

    wanted = check_seeds(config, session_seeds)
    if store is not None and train_only:
        raise ValueError("--train-only stops before the learning curves that --store keeps")
    stored = check_store(config, store) if store is not None else []

    t0 = time.perf_counter()
    train_config, compute_backend, trained = train_stage(
        config, out, backend, address, seeds=[s for s in wanted if s not in stored]
    )
    stage_done("train_s", t0)
    sitting = {"train_s": time.perf_counter() - t0}
    if train_only:
        return {"runs": [str(r) for r in trained], "timings_s": timings}
    # Every seed trained here or stored: the whole experiment; else only this call's seeds.
    finished = all(s in stored or is_trained(seed_dir(out, s)) for s in config.seeds)
    handled = list(config.seeds) if finished else wanted

    # ---------------------------------------------------------------- curves on validation
    t0 = time.perf_counter()
    settings = curve_settings(config, compute_backend)
    run_of: dict[int, Path] = {}
    curves: dict[int, list[dict[str, Any]]] = {}
    kept: dict[int, StoredSeed] = {}
    for seed in handled:
        run_of[seed] = seed_dir(out, seed)
        if store is not None and seed in stored:
            kept[seed] = load_stored(config, store, seed, settings)
            run_of[seed] = kept[seed].run
            stored_curve = kept[seed].curve
            if stored_curve is not None:
                curves[seed] = stored_curve
    candidates = analytic_candidates(config)
    checkpoints = {seed: curve_rows(run_of[seed]) for seed in handled if seed not in curves}
    agents: dict[str, Agent] = dict(candidates) if finished else {}
    for seed, rows in checkpoints.items():
        for steps, path in rows:
            agents[_curve_name(seed, steps)] = PolicyAgent(str(path))
    val_limit = config.validation_limit
    validation = run_agents(
        agents,
        protocol,
        "validation",
        out=out / "validation",
        limit=val_limit,
        serial=serial,
        address=address,
        chunk=config.chunk,
        progress=progress,
    )
    for seed, rows in checkpoints.items():
        curves[seed] = [
            {
                "steps": steps,
                "path": str(path.relative_to(run_of[seed])),
                "order": order,
                **validation_row(validation[_curve_name(seed, steps)]),
            }
            for order, (steps, path) in enumerate(rows)
        ]
    stage_done("curve_s", t0)
    sitting["curve_s"] = time.perf_counter() - t0
    sittings = {seed: k.timings_s for seed, k in kept.items()}
    if store is not None:  # keep every seed finished here; tests replay the stored files
        for seed in handled:
            if seed in kept and seed in checkpoints:  # scored again under new settings
                rewrite_curve(store, seed, curves[seed], settings)
            elif seed not in kept:
                run_of[seed] = store_seed(
                    run_of[seed], store, seed, curves[seed], settings, sitting
                )
                sittings[seed] = sitting
    if not finished:
        pending = [s for s in config.seeds if s not in stored and not is_trained(seed_dir(out, s))]
        return {
            "seeds": wanted,
            "pending_seeds": pending,
            "runs": {seed: str(run_of[seed]) for seed in wanted},
            "learning_curve": {
                seed: [
                    {k: r[k] for k in ("steps", "falls", "episodes", "com_error_rms_m")}
                    for r in curves[seed]
                ]
                for seed in wanted
            },
            "store": None if store is None else str(store),
            "timings_s": timings,
        }
    runs = [run_of[seed] for seed in config.seeds]

    val_candidates = {name: validation_row(validation[name]) for name in candidates}
    best = best_analytic(val_candidates)
    com_limit = (
        float(val_candidates[best]["com_error_rms_m"])
        if config.selection == "falls_com_held"
        else None
    )
    selected = {seed: select_policy(curves[seed], com_limit) for seed in config.seeds}

    # ---------------------------------------------------------------- test
    t0 = time.perf_counter()
    test_agents: dict[str, Agent] = {
        f"{POLICY_PREFIX}{seed}": PolicyAgent(str(runs[i] / selected[seed]["path"]))
        for i, seed in enumerate(config.seeds)
    }
    test_agents[best] = candidates[best]
    for name in config.front:
        test_agents[name] = candidates[name]
    test = run_agents(
        test_agents,
        protocol,
        "test",
        out=out / "test",
        limit=config.test_limit,
        serial=serial,
        address=address,
        chunk=config.chunk,
        progress=progress,
    )
    stage_done("test_s", t0)

    # ---------------------------------------------------------------- report
    t0 = time.perf_counter()
    card = build_scorecard(
        protocol,
        "test",
        test,
        reference=best,
        agent_specs={name: a.describe() for name, a in test_agents.items()},
        limit=config.test_limit,
    )
    (out / "test_scorecard.json").write_text(json.dumps(card, indent=2) + "\n")
    seeds = []
    for i, seed in enumerate(config.seeds):
        name = f"{POLICY_PREFIX}{seed}"
        paired = card["paired"][name]
        fewer = paired["falls_diff_ci"] is not None and paired["falls_diff_ci"][1] < 0
        # The CoM like for like: on the test episodes neither the policy nor the best agent
        # fell on (an episode's CoM RMS runs to its end, so a push survived only by the policy
        # adds error the agent never has); no such episode: not shown, so not met.
        common = paired["com_error_rms_common_m"]
        com_ok = common["diff_ci"] is not None and common["diff_ci"][0] <= 0
        vs_front = {
            point: front_verdict(paired_scores(test[name], test[point], point))
            for point in config.front
        }
        front_met = all(v["met"] for v in vs_front.values())
        seeds.append(
            {
                "seed": seed,
                "run": str(runs[i]),
                "selected": selected[seed],
                "com_held_on_validation": com_held(selected[seed], com_limit),
                "validation": curves[seed],
                "learning_curve": [
                    {k: r[k] for k in ("steps", "falls", "episodes", "com_error_rms_m")}
                    for r in curves[seed]
                ],
                "curve_trend": curve_trend(curves[seed]),
                "policy": card["agents"][name],
                "best_baseline": best,
                "paired_falls_vs_best": {
                    "diff": paired["falls_diff"],
                    "ci": paired["falls_diff_ci"],
                },
                "paired_com_error_vs_best_m": {
                    "diff": paired["com_error_rms_m_diff"],
                    "ci": paired["com_error_rms_m_diff_ci"],
                },
                "paired_com_error_common_vs_best_m": {
                    "episodes": common["episodes"],
                    "policy": common["agent"],
                    "best": common["reference"],
                    "diff": common["diff"],
                    "ci": common["diff_ci"],
                },
                "mcnemar_vs_best": {
                    "only_policy_fell": paired["only_agent_fell"],
                    "only_best_fell": paired["only_reference_fell"],
                    "p": paired["mcnemar_p"],
                },
                "paired_vs_best": paired,
                "fewer_falls_resolved": bool(fewer),
                "com_not_resolvably_worse": bool(com_ok),
                "vs_front": vs_front,
                "front_met": front_met,
                "target_met": bool(fewer and com_ok and front_met),
                "budget": budget_trajectory(runs[i], train_config.com_budget),
            }
        )
    group = card["groups"].get(POLICY_PREFIX.removesuffix("_seed"))
    aggregate: dict[str, Any] | None = None
    if group is not None:
        aggregate = {
            "method": (
                "probability of improvement P(policy > best analytic agent) (Agarwal et al. "
                "2021): the mean over the test split's grid cells of the Mann-Whitney U / (m n) "
                "of the seeds' and the agent's cell survival rates, with a stratified "
                "percentile bootstrap 95 % interval (seeds resampled within each cell); IQM "
                "of the cell survival over (seed, cell)"
            ),
            "tasks": "grid cells",
            **group,
            "above_half": bool(group["prob_improvement_ci"][0] > 0.5),
        }
    references = {
        name: {
            "spec": candidates[name].describe(),
            "validation": val_candidates[name],
        }
        for name in candidates
    }
    target_every_seed = all(s["target_met"] for s in seeds)
    front_every_seed = {p: all(s["vs_front"][p]["met"] for s in seeds) for p in config.front}
    summary: dict[str, Any] = {
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "env_id": train_config.env_id,
        "env_kwargs": train_config.env_kwargs_full(),
        "timesteps_per_seed": train_config.timesteps,
        "checkpoint_every": train_config.checkpoint_every,
        "test_episodes": card["episodes"],
        "test_seed": dict(protocol.seed_base)["test"],
        "test_limit": config.test_limit,
        "validation_episodes": len(validation[best]),
        "validation_seed": dict(protocol.seed_base)["validation"],
        "validation_limit": val_limit,
        "baselines": list(config.baselines),
        "selection": {
            "rule": config.selection,
            "candidates": "the checkpoints of the learning curve",
            "com_limit_m": com_limit,
        },
        "best_analytic_agent": {
            "name": best,
            "rule": "fewest validation falls, ties: lower mean CoM error",
            "spec": candidates[best].describe(),
            "validation": val_candidates[best],
            "test": card["agents"][best],
        },
        "seeds": seeds,
        "target_met_every_seed": target_every_seed,
        "aggregate": aggregate,
        "target_met": bool(target_every_seed and aggregate is not None and aggregate["above_half"]),
        "references": references,
        # A front point that is also the best analytic agent keeps the stricter criterion.
        "beats_references_every_seed": {
            **front_every_seed,
            best: target_every_seed,
        },
        "front": {
            "rule": (
                "a seed meets a point when its test falls are fewer (paired bootstrap 95 % "
                "interval of policy minus point below 0) or the point's CoM error is resolvably "
                "better on the episodes both survive (that interval above 0)"
            ),
            "points": {
                p: {
                    "spec": candidates[p].describe(),
                    "validation": val_candidates[p],
                    "test": card["agents"][p],
                    "met_every_seed": front_every_seed[p],
                }
                for p in config.front
            },
        },
        "config": config.to_json(),
        "parallel": backend,
        "compute_backend": compute_backend,
        "timings_s": timings,
    }
    stage_done("report_s", t0)
    if store is not None:
        summary["store"] = {
            "dir": str(store),
            "sittings_s": {str(s): sittings[s] for s in config.seeds},
        }
    write_benchmark_summary(summary, summary_dir)
    return summary
