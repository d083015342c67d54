"""The ``etsc-gym`` command line and its parser.

This module holds ``info`` and ``evaluate``; each other group of sub-commands lives
beside its machinery and registers its parsers here: ``etsc_gym.study.cli`` (compare, sweep),
``etsc_gym.rl.cli`` (train, rl-experiment), ``etsc_gym.bench`` (bench),
``etsc_gym.benchmark.cli`` (benchmark, tune). Each sub-command imports its machinery lazily,
so ``etsc-gym info`` stays fast and never loads torch or stable-baselines3.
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
)
from etsc_gym.extras import extra_error, missing_extra, missing_rl_extra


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
            return extra_error("evaluate --policy", "rl", module)
    elif args.out is not None and args.agent is None:
        print(
            f"{prefix} --out is for the reports of --policy and --agent; for a baseline use --json",
            file=sys.stderr,
        )
        return 2
    if args.video is not None:
        module = missing_extra("video")
        if module is not None:  # checked before any episode runs
            return extra_error("evaluate --video", "video", module)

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
    if args.agent is not None and args.out is not None:  # the agent beside the baselines
        from etsc_gym.rl.evaluate import cmd_evaluate_agent_report

        return cmd_evaluate_agent_report(args, env_kwargs)
    if args.agent is not None:  # any agent spec of etsc-gym benchmark
        from etsc_gym.benchmark.cli import cmd_evaluate_agent

        return cmd_evaluate_agent(args, env_kwargs)
    if args.policy is not None:  # a trained policy: the rl extra's evaluation
        try:
            from etsc_gym.rl.evaluate import cmd_evaluate_policy
        except ImportError as exc:  # the rl extra is missing
            return missing_rl_extra("evaluate --policy", exc)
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``etsc-gym``."""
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
    from etsc_gym.study.cli import register as register_study

    register_study(sub)  # etsc-gym compare, etsc-gym sweep
    add_evaluate_parser(sub)

    from etsc_gym.bench import add_bench_parser

    add_bench_parser(sub)
    from etsc_gym.rl.cli import register as register_rl

    register_rl(sub)  # etsc-gym train, etsc-gym rl-experiment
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
