"""The ``etsc-gym`` command line: info, compare, sweep, evaluate, train, rl-experiment, bench.

Each sub-command imports its machinery lazily, so ``etsc-gym info`` stays fast and never loads
torch or stable-baselines3.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from etsc_gym.argtypes import (
    negative_float,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
    ray_flags_problem,
    unit_float,
)

#: How each optional extra is installed (torch first: a CPU build, not SB3's CUDA default).
EXTRA_INSTALL: dict[str, str] = {
    "rl": "pip install torch==2.13.0 && pip install -e '.[rl]'",
    "sweep": "pip install -e '.[sweep]'",
    "video": "pip install -e '.[video]'",
    "plots": "pip install -e '.[plots]'",
}

#: The modules each extra brings, checked before a command that needs them starts working.
EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "rl": ("torch", "stable_baselines3"),
    "sweep": ("ray",),
    "video": ("imageio",),
    "plots": ("matplotlib",),
}


def missing_extra(extra: str) -> str | None:
    """The first module of `extra` that cannot be imported, or None when all of them can."""
    import importlib.util

    for module in EXTRA_MODULES[extra]:
        if importlib.util.find_spec(module) is None:
            return module
    return None


def _extra_error(command: str, extra: str, module: str) -> int:
    """One line saying that `command` needs `extra` and how to install it; the exit code 2."""
    print(
        f"etsc-gym {command}: error: needs the {extra} extra (no module {module!r}): "
        f"{EXTRA_INSTALL[extra]}",
        file=sys.stderr,
    )
    return 2


def _missing_rl_extra(command: str, exc: ImportError) -> int:
    """Say that `command` needs the rl extra (torch, stable-baselines3); the exit code 2."""
    return _extra_error(command, "rl", exc.name or str(exc))


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: ...)" after every option's help unless it says its default itself.

    Flags (default False), options without a default (None) and help texts that already name
    their default are left as written.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if (
            "default" in text
            or action.default is None
            or action.default is False
            or action.default is argparse.SUPPRESS
        ):
            return text
        return super()._get_help_string(action)


def _cmd_info(args: argparse.Namespace) -> int:
    from etsc_gym.model import load_robot

    summary = load_robot().summary()
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"MJCF            {summary['mjcf']}")
    print(
        f"nq, nv          {summary['nq']}, {summary['nv']}  "
        f"(6 floating + {summary['n_joints']} joints)"
    )
    print(
        f"total mass      {summary['total_mass']:.2f} kg   "
        f"(paper text: {summary['paper_total_mass']:.0f} kg; "
        "Table 1 sums to more)"
    )
    print(f"standing height {summary['height']:.3f} m    (paper: {summary['paper_height']} m)")
    print("joints (paper index, name, torque limit [N m]):")
    for joint in summary["joints"]:
        print(f"  {joint['paper_index']:2d}  {joint['name']:<22s} {joint['torque_limit']:6.1f}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from etsc_gym.study.compare import StudyConfig, run_study
    from etsc_gym.study.report import claim_verdicts

    try:
        config = StudyConfig(
            controllers=tuple(args.controllers),
            duration=args.duration,
            touchdown_velocity=args.touchdown_velocity,
            log_coupling=not args.no_coupling,
            jobs=args.jobs,
        )
    except ValueError as exc:
        print(f"etsc-gym compare: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    summary = run_study(config, out, show_progress=not args.quiet)
    for kind, m in summary["controllers"].items():
        print(
            f"{kind.upper()}: fell={m['fell']} CoM RMS {1000 * m['com_error_rms_m']:.3f} mm, "
            f"null ‖V̂ė_N‖ RMS {m['null_error_rms']:.4f} rad/s, landing peak "
            f"{m['null_error_peak_after_landing']:.4f} rad/s, "
            f"slip {1000 * m['foot_slip_max_m']:.3f} mm, "
            f"QP failures {m['qp_failures']}"
        )
    for where, holds in claim_verdicts(summary):
        print(
            f"paper {where}: {'holds' if holds else 'does not hold' if holds is False else 'n/a'}"
        )
    print(f"wrote {out / 'metrics.json'}, {out / 'metrics.md'} and figures in {out}")
    return 0


#: SweepGrid fields and the sweep's flags, for the error messages.
_SWEEP_FLAGS = {
    "controllers": "--controllers",
    "touchdown_velocities": "--touchdown-velocity",
    "pushes": "--push",
    "seeds": "--seeds",
    "duration": "--duration",
    "mass_randomization": "--mass-randomization",
    "friction_range": "--friction-range",
}


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from etsc_gym.study.sweep import run_sweep
    from etsc_gym.study.sweep_grid import SweepGrid
    from etsc_gym.study.sweep_report import cell_summary, group_cells

    prefix = "etsc-gym sweep: error:"
    problem = ray_flags_problem(args.serial, args.address, args.workers)
    if problem:
        print(f"{prefix} {problem}", file=sys.stderr)
        return 2
    try:
        grid = SweepGrid(
            controllers=tuple(args.controllers),
            touchdown_velocities=tuple(args.touchdown_velocity),
            pushes=tuple(args.push),
            seeds=args.seeds,
            duration=args.duration,
            mass_randomization=args.mass_randomization,
            friction_range=None if args.friction_range is None else tuple(args.friction_range),
        )
    except (TypeError, ValueError) as exc:
        message = str(exc)
        for field, flag in _SWEEP_FLAGS.items():
            message = message.replace(f"SweepGrid.{field}", flag)
        print(f"{prefix} {message}", file=sys.stderr)
        return 2
    out = Path(args.out)
    print(
        f"sweep: {grid.n_runs} simulations ({grid.n_cells} cells x {grid.seeds} seeds) -> {out}",
        file=sys.stderr,
    )
    try:
        records = run_sweep(
            grid,
            out,
            address=args.address,
            workers=args.workers,
            serial=args.serial,
            progress=not args.quiet,
        )
    except (ImportError, ValueError, ConnectionError) as exc:
        print(f"{prefix} {exc}", file=sys.stderr)
        return 2
    for (c, v, f), rs in group_cells(grid.to_json(), records).items():
        s = cell_summary(rs)
        errors = f", {s['errors']} errors" if s["errors"] else ""
        print(f"{c.upper():>8s} {v:+.2f} m/s {f:6.1f} N: survived {s['survived']}/{s['n']}{errors}")
    print(f"wrote {out / 'sweep.json'}, {out / 'sweep.md'} and the figures in {out}")
    return 0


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
        from etsc_gym.rl.train import MODEL_FILE, NORMALIZE_FILE, TrainConfig, train, train_seeds
    except ImportError as exc:  # the rl extra is missing
        return _missing_rl_extra("train", exc)
    try:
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


def _cmd_evaluate(args: argparse.Namespace) -> int:
    prefix = "etsc-gym evaluate: error:"
    if args.agent is not None and (args.policy is not None or args.controller is not None):
        print(
            f"{prefix} --agent names the whole agent (controller, gains or policy); it cannot "
            "be combined with --policy or --controller",
            file=sys.stderr,
        )
        return 2
    if args.policy is not None:
        # The policy acts on its training controller; the paper's baselines run beside it.
        given = [
            flag
            for flag, value in (
                ("--controller", args.controller),
                ("--video", args.video),
                ("--json", args.json),
            )
            if value is not None
        ]
        if given:
            print(
                f"{prefix} {', '.join(given)} cannot be combined with --policy: the policy runs "
                "on the controller it was trained with, beside the paper's baselines (KDC, IDC, "
                "OSC), and the report goes to --out (evaluation.json, .md, .png)",
                file=sys.stderr,
            )
            return 2
        module = missing_extra("rl")
        if module is not None:
            return _extra_error("evaluate --policy", "rl", module)
    elif args.out is not None:
        print(f"{prefix} --out is for --policy reports; for a baseline use --json", file=sys.stderr)
        return 2
    if args.video is not None:
        module = missing_extra("video")
        if module is not None:  # checked before any episode runs
            return _extra_error("evaluate --video", "video", module)

    # Only the options given on the command line override the registered spec's kwargs.
    env_kwargs: dict[str, Any] = {
        key: value
        for key, value in (
            ("episode_duration", args.episode_duration),
            ("touchdown_velocity", args.touchdown_velocity),
            ("reset_noise_scale", args.reset_noise_scale),
        )
        if value is not None
    }
    if args.agent is not None:  # any agent spec of etsc-gym benchmark
        from etsc_gym.benchmark.cli import cmd_evaluate_agent

        return cmd_evaluate_agent(args, env_kwargs)
    if args.policy is not None:  # a trained policy: the rl extra's evaluation
        try:
            from etsc_gym.rl.evaluate import cmd_evaluate_policy
        except ImportError as exc:  # the rl extra is missing
            return _missing_rl_extra("evaluate --policy", exc)
        try:
            return cmd_evaluate_policy(args, env_kwargs)
        except ValueError as exc:  # a bad env argument: the message names it and its range
            print(f"{prefix} {exc}", file=sys.stderr)
            return 2
    from pathlib import Path

    from etsc_gym.envs.evaluate import evaluate_baseline, format_table, summarize

    controller = args.controller or DEFAULT_EVALUATE_CONTROLLER
    env_id = args.env or DEFAULT_EVALUATE_ENV
    if args.video is not None:
        env_kwargs.update(width=args.width, height=args.height)
    try:
        results = evaluate_baseline(
            controller=controller,
            episodes=args.episodes,
            seed=args.seed,
            env_kwargs=env_kwargs,
            video_path=args.video,
            env_id=env_id,
            progress=not args.quiet,
        )
    except ValueError as exc:  # a bad env argument: the message names it and its range
        print(f"{prefix} {exc}", file=sys.stderr)
        return 2
    print(f"{env_id}, {controller.upper()} baseline (zero residual), {args.episodes} episode(s)")
    print(format_table(results))
    if args.video is not None:
        print(f"wrote video {results[0]['video']}")
    if args.json is not None:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "env_id": env_id,
            "controller": controller,
            "env_kwargs": env_kwargs,
            "seed": args.seed,
            "episodes": results,
            "mean": summarize(results),
        }
        path.write_text(json.dumps(payload, indent=2))
        print(f"wrote {path}")
    return 0


#: What ``evaluate`` runs without --env / --controller (and without --policy).
DEFAULT_EVALUATE_ENV = "ETSCMarch-v0"
DEFAULT_EVALUATE_CONTROLLER = "idc"


def add_evaluate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``evaluate`` sub-command on an ``argparse`` sub-parsers object.

    The command's function is set as ``func`` (``args.func(args)`` returns the exit code).
    """
    p: argparse.ArgumentParser = subparsers.add_parser(
        "evaluate",
        help="run an analytic baseline (or a trained policy) through the env, print metrics",
        description=(
            "Run the analytic baseline (zero residual) through an etsc-gym environment, or, "
            "with --policy, a trained policy and the paper's baselines (KDC, IDC, OSC) on the "
            "same seeds."
        ),
        formatter_class=_HelpFormatter,
    )
    p.add_argument(
        "--env",
        default=None,
        help=f"registered environment id (default: {DEFAULT_EVALUATE_ENV}; with --policy the "
        "policy's training env)",
    )
    from etsc_gym.control.config import CONTROLLERS

    p.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default=None,
        help=f"the analytic baseline to run (default: {DEFAULT_EVALUATE_CONTROLLER}); not with "
        "--policy, which runs on its training controller beside the paper's baselines",
    )
    p.add_argument(
        "--policy",
        default=None,
        help="a trained run directory or policy file (model.zip, best/best_model.zip, a "
        "checkpoint); needs the rl extra",
    )
    p.add_argument(
        "--out",
        default=None,
        help="with --policy: directory for evaluation.json, .md and .png (default: "
        "RUN_DIR/eval for a run directory, FILE_eval beside a policy file)",
    )
    p.add_argument("--agent", default=None, help="an agent spec of `etsc-gym benchmark`")
    p.add_argument("--episodes", type=positive_int, default=1, help="number of episodes")
    p.add_argument(
        "--seed", type=nonnegative_int, default=0, help="seed of the first episode (then +1)"
    )
    p.add_argument(
        "--episode-duration",
        type=positive_float,
        default=None,
        help="length of the march plan [s] (default: the env's)",
    )
    p.add_argument(
        "--touchdown-velocity",
        type=negative_float,
        default=None,
        help="swing-foot touchdown speed [m/s], < 0 (default: the env's)",
    )
    p.add_argument(
        "--reset-noise-scale",
        type=nonnegative_float,
        default=None,
        help="joint angle/velocity noise at reset [rad, rad/s] (default: the env's; 0: every "
        "episode identical)",
    )
    p.add_argument(
        "--video",
        default=None,
        help="write a video of the episodes (.mp4 or .gif; needs the video extra)",
    )
    p.add_argument("--width", type=positive_int, default=640, help="video width [px]")
    p.add_argument("--height", type=positive_int, default=480, help="video height [px]")
    p.add_argument("--json", default=None, help="write the metrics as JSON to this path")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_evaluate)
    return p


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
    from etsc_gym.rl.parallel import resolve_backend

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
        return _missing_rl_extra("rl-experiment", exc)
    try:
        config = ExperimentConfig.from_json(Path(args.config))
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
    )
    if args.train_only:
        print(f"trained {', '.join(summary['runs'])}")
        return 0
    print(markdown_summary(summary))
    print(f"wrote {Path(args.summary_dir or out) / 'summary.json'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``etsc-gym``."""
    from etsc_gym.control.config import CONTROLLERS

    parser = argparse.ArgumentParser(
        prog="etsc-gym",
        description="Humanoid balance control in the extended task space (KDC, IDC, OSC).",
        formatter_class=_HelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    info = sub.add_parser(
        "info", help="print the robot model summary", formatter_class=_HelpFormatter
    )
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=_cmd_info)

    cmp_ = sub.add_parser(
        "compare",
        help="run the paper's comparison study (KDC, IDC, OSC)",
        formatter_class=_HelpFormatter,
    )
    cmp_.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLERS),
        choices=CONTROLLERS,
        help="controllers to simulate",
    )
    cmp_.add_argument(
        "--duration", type=positive_float, default=10.0, help="simulated seconds [s], >= 2"
    )
    cmp_.add_argument(
        "--touchdown-velocity",
        type=negative_float,
        default=-0.5,
        help="swing-foot impact speed [m/s], < 0",
    )
    cmp_.add_argument("--out", default="results", help="output directory")
    cmp_.add_argument("--jobs", type=positive_int, default=2, help="parallel processes")
    cmp_.add_argument("--no-coupling", action="store_true", help="skip logging ‖Λ̃_N‖, ‖Γ̃_N‖")
    cmp_.add_argument("--quiet", action="store_true", help="no progress bar")
    cmp_.set_defaults(func=_cmd_compare)

    from etsc_gym.study.sweep_grid import DEFAULT_PUSHES, DEFAULT_TOUCHDOWN_VELOCITIES

    # The grid's own checks (SweepGrid) name the flag and the valid range of its axes.
    sw = sub.add_parser(
        "sweep",
        help="robustness map: controllers x touchdown speed x push x seeds (Ray)",
        formatter_class=_HelpFormatter,
    )
    sw.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLERS),
        choices=CONTROLLERS,
        help="controllers to simulate",
    )
    sw.add_argument(
        "--touchdown-velocity",
        type=float,
        nargs="+",
        default=list(DEFAULT_TOUCHDOWN_VELOCITIES),
        metavar="V",
        help="swing-foot touchdown speeds [m/s], each < 0",
    )
    sw.add_argument(
        "--push",
        type=float,
        nargs="+",
        default=list(DEFAULT_PUSHES),
        metavar="N",
        help="largest push force of a cell [N] (each push: N x U(0.5, 1)); 0: no pushes",
    )
    sw.add_argument("--seeds", type=positive_int, default=10, help="seeds per cell")
    sw.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run [s]")
    sw.add_argument(
        "--mass-randomization",
        type=float,
        default=0.05,
        metavar="X",
        help="scale each body's mass and inertia by U(1 - X, 1 + X), X in [0, 0.5); 0: nominal",
    )
    sw.add_argument(
        "--friction-range",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="floor and sole friction U(LO, HI) (default: nominal 1.0)",
    )
    sw.add_argument("--out", default="results/sweep", help="output directory (resumed if present)")
    sw.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster ('auto': a `ray start` one here; default: a new local Ray)",
    )
    sw.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="CPUs of the local Ray instance (default: all)",
    )
    sw.add_argument("--serial", action="store_true", help="run in this process, without Ray")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=_cmd_sweep)

    add_evaluate_parser(sub)

    from etsc_gym.bench import add_bench_parser

    add_bench_parser(sub)

    tr = sub.add_parser(
        "train",
        help="train a residual policy with stable-baselines3 (rl extra)",
        description="Train a policy on an analytic controller (a residual, its gains, or the "
        "controller choice) with stable-baselines3: SubprocVecEnv, VecNormalize, checkpoints, "
        "an evaluation callback keeping the best model. Needs the rl extra.",
        formatter_class=_HelpFormatter,
    )
    tr.add_argument("--env", default="ETSCMarchPush-v0", help="registered environment id")
    tr.add_argument(
        "--algo", choices=["ppo", "sac"], default="ppo", help="stable-baselines3 algorithm"
    )
    tr.add_argument(
        "--timesteps", type=positive_int, default=200_000, help="environment steps in all"
    )
    tr.add_argument("--n-envs", type=positive_int, default=2, help="parallel envs (see --vec-env)")
    tr.add_argument(
        "--vec-env",
        choices=["subproc", "dummy", "threaded"],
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
        choices=["residual", "gains", "select"],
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
        choices=["constant", "linear"],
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
        formatter_class=_HelpFormatter,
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
    ex.set_defaults(func=_cmd_rl_experiment)
    from etsc_gym.benchmark.cli import register as register_benchmark

    register_benchmark(sub)  # etsc-gym benchmark, etsc-gym tune
    for command in sub.choices.values():  # every sub-command shows its defaults
        command.formatter_class = _HelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``etsc-gym`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except FileNotFoundError as exc:  # a wrong path: say which, without a traceback
        print(f"etsc-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
