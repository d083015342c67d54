"""The RL commands of ``etsc-gym``: train and rl-experiment (the rl extra; imported lazily).

Importing this module imports neither torch nor stable-baselines3: each command imports its
machinery when it runs, and says in one line which extra is missing.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from etsc_gym.argtypes import (
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    unit_float,
)
from etsc_gym.extras import missing_rl_extra


def _env_kwarg(text: str) -> tuple[str, object]:
    """KEY=VALUE with VALUE parsed as JSON (numbers, lists, null) or taken as a string."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def _cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    try:
        from etsc_gym.policy.files import MODEL_FILE, NORMALIZE_FILE
        from etsc_gym.rl.train import TrainConfig, train, train_seeds
    except ImportError as exc:  # the rl extra is missing
        return missing_rl_extra("train", exc)
    try:
        budget_flags = [
            flag
            for flag, value in (
                ("--budget-lr", args.budget_lr),
                ("--budget-method", args.budget_method),
                ("--budget-gains", args.budget_gains),
                ("--budget-lambda-max", args.budget_lambda_max),
            )
            if value is not None
        ]
        if budget_flags and args.com_budget is None:
            raise ValueError(
                f"{', '.join(budget_flags)} need{'s' * (len(budget_flags) == 1)} --com-budget"
            )
        if args.budget_lr is not None and args.budget_method == "pid":
            raise ValueError(
                "--budget-lr is RCPO's ascent rate: with --budget-method pid set --budget-gains"
            )
        if args.budget_gains is not None and args.budget_method != "pid":
            raise ValueError("--budget-gains are the PID's gains: they need --budget-method pid")
        config = TrainConfig(
            env_id=args.env,
            algo=args.algo,
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            vec_env=args.vec_env,
            seed=args.seed,
            action_mode=args.action_mode,
            controller=args.controller,
            env_kwargs=dict(args.env_kwarg),
            checkpoint_every=args.checkpoint_every,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            learning_rate=args.learning_rate,
            lr_schedule=args.lr_schedule,
            target_kl=args.target_kl,
            initial_action=None if args.initial_action is None else tuple(args.initial_action),
            com_budget=args.com_budget,
            budget_lr=args.budget_lr,
            budget_method=args.budget_method,
            budget_gains=None if args.budget_gains is None else tuple(args.budget_gains),
            budget_lambda_max=args.budget_lambda_max,
        )
        if args.seeds is None and (
            args.address is not None or args.serial or args.cpus_per_seed is not None
        ):
            raise ValueError("--address, --serial and --cpus-per-seed need --seeds")
        if args.cpus_per_seed is not None and not args.cpus_per_seed > 0:
            raise ValueError(f"--cpus-per-seed must be > 0, got {args.cpus_per_seed}")
        if args.seeds is not None and args.resume:
            raise ValueError("--resume continues one run: it cannot be combined with --seeds")
        if args.seeds is not None:
            jobs = _job_backend(args.serial, args.address)
    except ValueError as exc:
        print(f"etsc-gym train: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.seeds is not None:
        runs = train_seeds(
            config,
            args.seeds,
            out,
            backend=jobs,
            address=args.address,
            cpus_per_seed=args.cpus_per_seed,
        )
        for run in runs:
            print(f"wrote {run / MODEL_FILE} and {run / NORMALIZE_FILE}")
        print(f"evaluate one: etsc-gym evaluate --policy {runs[0]} --episodes 10")
        return 0
    out = train(
        config,
        out,
        resume=Path(args.resume) if args.resume else None,
        progress_bar=not args.no_progress,
    )
    print(f"wrote {out / MODEL_FILE} and {out / NORMALIZE_FILE}")
    print(f"evaluate it: etsc-gym evaluate --policy {out} --episodes 10")
    return 0


class _RemovedBackendFlag(argparse.Action):
    """``--backend`` of train / rl-experiment (auto|ray|serial) was replaced by ``--serial``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        parser.error(
            "--backend was removed: the jobs run on Ray by default (--address joins a cluster), "
            "--serial runs them in this process without Ray, as in `etsc-gym sweep`; the "
            "simulations' compute backend (python|native) is ETSC_GYM_BACKEND (or an "
            "experiment config's compute_backend)"
        )


def _add_removed_backend_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", action=_RemovedBackendFlag, help=argparse.SUPPRESS)


def _job_backend(serial: bool, address: str | None) -> str:
    """The job runner of --serial / --address: "serial", or "ray" (ValueError without Ray)."""
    from etsc_gym.jobs import resolve_backend

    if serial and address is not None:
        raise ValueError("--serial runs without Ray; drop --address")
    if serial:
        return "serial"
    try:
        return resolve_backend("ray", address)
    except ValueError as exc:
        raise ValueError(
            "the jobs run on Ray: pip install 'etsc-gym[sweep]' (or run them with --serial)"
        ) from exc


def _cmd_rl_experiment(args: argparse.Namespace) -> int:
    from pathlib import Path

    try:
        from etsc_gym.rl.experiment import run_experiment
        from etsc_gym.rl.experiment_config import ExperimentConfig
        from etsc_gym.rl.experiment_summary import markdown_summary
    except ImportError as exc:  # the rl extra is missing
        return missing_rl_extra("rl-experiment", exc)
    store = Path(args.store) if args.store else None
    try:
        config = ExperimentConfig.from_json(Path(args.config))
        if (args.seeds is not None or store is not None) and config.protocol is None:
            raise ValueError(
                f"--seeds and --store split a benchmark experiment across sessions: "
                f"{args.config} has no 'protocol' (e.g. experiments/rl_benchmark.json has)"
            )
        if args.seeds is not None:
            from etsc_gym.rl.experiment_store import check_seeds

            check_seeds(config, args.seeds)
        if store is not None:
            if args.train_only:
                raise ValueError("--train-only stops before the learning curves --store keeps")
            from etsc_gym.rl.experiment_store import check_store, ignored_by_git

            check_store(config, store)
            if ignored_by_git(store):
                print(
                    f"etsc-gym rl-experiment: warning: git ignores {store}, so the seeds stored "
                    "there will not be committed (a new machine will not see them); choose a "
                    "directory git keeps, e.g. experiments/runs/<name>/",
                    file=sys.stderr,
                )
        jobs = _job_backend(args.serial, args.address)
    except (ValueError, TypeError) as exc:
        print(f"etsc-gym rl-experiment: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    summary = run_experiment(
        config,
        out,
        summary_dir=Path(args.summary_dir) if args.summary_dir else None,
        backend=jobs,
        address=args.address,
        train_only=args.train_only,
        session_seeds=args.seeds,
        store=store,
    )
    if args.train_only:
        print(f"trained {', '.join(summary['runs'])}")
        return 0
    if "pending_seeds" in summary:  # a session's share: these seeds done, others to come
        for seed, run in summary["runs"].items():
            curve = ", ".join(
                f"{r['steps']}: {r['falls']}" for r in summary["learning_curve"][seed]
            )
            print(f"seed {seed}: {run} (validation falls by steps: {curve})")
        pending = " ".join(str(s) for s in summary["pending_seeds"])
        print(
            f"pending seeds {pending}: run again with --seeds {pending}"
            + (f" --store {store}" if store is not None else f" --out {out}")
            + "; the selection, the test and the summary follow once every seed is done"
        )
        return 0
    print(markdown_summary(summary))
    print(f"wrote {Path(args.summary_dir or out) / 'summary.json'}")
    return 0


def register(sub: Any) -> None:
    """Add ``train`` and ``rl-experiment`` to the sub-command parsers `sub`."""
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.rl.choices import ALGORITHMS, LR_SCHEDULES, VEC_ENVS

    tr = sub.add_parser(
        "train",
        help="train a residual policy with stable-baselines3 (rl extra)",
        description="Train a policy on an analytic controller (a residual, its gains, or the "
        "controller choice) with stable-baselines3: SubprocVecEnv, VecNormalize, checkpoints, "
        "an evaluation callback keeping the best model. Needs the rl extra.",
    )
    tr.add_argument("--env", default="ETSCMarchPush-v0", help="registered environment id")
    tr.add_argument("--algo", choices=ALGORITHMS, default="ppo", help="stable-baselines3 algorithm")
    tr.add_argument(
        "--timesteps", type=positive_int, default=200_000, help="environment steps in all"
    )
    tr.add_argument("--n-envs", type=positive_int, default=2, help="parallel envs (see --vec-env)")
    tr.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="subproc",
        help="how the --n-envs > 1 envs run: SubprocVecEnv (a process each), DummyVecEnv (one "
        "after the other) or ThreadedVecEnv (threads in this process)",
    )
    tr.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        help="seed of the policy, the envs and their episodes",
    )
    tr.add_argument(
        "--seeds",
        type=nonnegative_int,
        nargs="+",
        default=None,
        help="train one run per seed into OUT/seed<k>/, in parallel on Ray (sweep extra)",
    )
    tr.add_argument(
        "--serial",
        action="store_true",
        help="with --seeds: train the seeds one after the other in this process, without Ray",
    )
    tr.add_argument(
        "--address",
        default=None,
        help="with --seeds: join this Ray cluster ('auto': a `ray start` one here; default: "
        "a new local Ray)",
    )
    _add_removed_backend_flag(tr)
    tr.add_argument(
        "--cpus-per-seed",
        type=positive_float,
        default=None,
        help="with --seeds: CPUs each Ray task requests (default --n-envs)",
    )
    tr.add_argument(
        "--action-mode",
        choices=["residual", "gains", "select"],  # spaces.ACTION_MODES (slow to import here)
        default="residual",
        help="what the policy acts on: a residual on the reference acceleration, the "
        "controller's gains, or the controller choice and gains",
    )
    tr.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="idc",
        help="the analytic base controller the policy acts on",
    )
    tr.add_argument(
        "--env-kwarg",
        type=_env_kwarg,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra env argument (repeatable; JSON value)",
    )
    tr.add_argument(
        "--learning-rate",
        type=positive_float,
        default=3e-4,
        help="the optimizer's (initial) learning rate",
    )
    tr.add_argument(
        "--lr-schedule",
        choices=LR_SCHEDULES,
        default="constant",
        help="linear: from --learning-rate down to 0 at the end of --timesteps",
    )
    tr.add_argument(
        "--target-kl",
        type=positive_float,
        default=None,
        help="PPO: stop an update early above this KL (default: never)",
    )
    tr.add_argument(
        "--initial-action",
        type=unit_float,
        nargs="+",
        default=None,
        metavar="A",
        help="start the policy at this constant action (e.g. gain exponents) instead of zero",
    )
    tr.add_argument(
        "--com-budget",
        type=positive_float,
        default=None,
        metavar="D",
        help="train under a budget D [m] on the mean per-step CoM error: reward r - λ c, λ "
        "moved after each rollout (docs/rl.md, 'Training under a CoM budget')",
    )
    tr.add_argument(
        "--budget-lr",
        type=positive_float,
        default=None,
        help="with --com-budget (rcpo): λ's ascent rate [reward/m^2] (default 1000)",
    )
    tr.add_argument(
        "--budget-method",
        choices=["rcpo", "pid"],  # budget.BUDGET_METHODS (it imports stable-baselines3)
        default=None,
        help="with --com-budget: rcpo (dual ascent, default) or pid (PID Lagrangian)",
    )
    tr.add_argument(
        "--budget-gains",
        type=nonnegative_float,
        nargs=3,
        default=None,
        metavar=("KP", "KI", "KD"),
        help="with --budget-method pid: the PID's gains [reward/m^2] (default 5000 1000 0)",
    )
    tr.add_argument(
        "--budget-lambda-max",
        type=positive_float,
        default=None,
        metavar="L",
        help="with --com-budget: λ's ceiling [reward/m] (default 100)",
    )
    tr.add_argument("--out", default="runs/residual", help="output directory")
    tr.add_argument("--resume", default=None, help="run directory or checkpoint .zip to resume")
    tr.add_argument(
        "--checkpoint-every", type=positive_int, default=25_000, help="steps per checkpoint"
    )
    tr.add_argument("--eval-every", type=positive_int, default=25_000, help="steps per evaluation")
    tr.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=4,
        help="episodes of each evaluation that picks the best model",
    )
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=_cmd_train)

    ex = sub.add_parser(
        "rl-experiment",
        help="train seeds, select on validation, test against every baseline (rl extra)",
        description=(
            "The residual-RL experiment of docs/rl.md in one command: train every seed (Ray "
            "tasks), select each seed's checkpoint on the validation episodes, evaluate the "
            "selected policies and every analytic baseline on the held-out test episodes, "
            "write summary.json, summary.md and plots. Seeds already trained are kept. With a "
            "'protocol' in the config (experiments/rl_benchmark.json) every stage runs on the "
            "benchmark: learning curves and selection on its validation split, the test on its "
            "test split against the best analytic agent; finished episodes are kept too."
        ),
    )
    ex.add_argument("--config", required=True, help="experiment config (JSON)")
    ex.add_argument("--out", default="runs/rl_experiment", help="runs and per-episode details")
    ex.add_argument(
        "--summary-dir", default=None, help="where summary.json, .md and plots go (default OUT)"
    )
    ex.add_argument(
        "--serial", action="store_true", help="run every job in this process, without Ray"
    )
    ex.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster ('auto': a `ray start` one here; default: a new local Ray)",
    )
    _add_removed_backend_flag(ex)
    ex.add_argument("--train-only", action="store_true", help="stop after training")
    ex.add_argument(
        "--seeds",
        type=nonnegative_int,
        nargs="+",
        default=None,
        metavar="K",
        help="train and score only these of the config's seeds (one session's share; the "
        "others are left alone); selection, test and summary run once every seed is trained "
        "in OUT or stored in --store (default: all seeds)",
    )
    ex.add_argument(
        "--store",
        default=None,
        metavar="DIR",
        help="a committed directory of finished seeds (e.g. experiments/runs/rl_benchmark/): "
        "each seed finished here is stored in DIR/seed<k>/ (its learning curve and exported "
        "policy files), a stored seed is never trained again, and the final stages run from "
        "it on a fresh clone (docs/rl.md, 'Running an experiment across sessions')",
    )
    ex.set_defaults(func=_cmd_rl_experiment)
