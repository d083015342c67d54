"""The ``etsc-gym benchmark``, ``tune`` and ``front`` sub-commands (and ``evaluate --agent``).

:func:`register` adds the three sub-commands to the ``etsc-gym`` parser; :func:`cmd_evaluate_agent`
is ``etsc-gym evaluate --agent SPEC``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from etsc_gym.argtypes import nonnegative_int, positive_float, positive_int, ray_flags_problem

__all__ = ["cmd_benchmark", "cmd_evaluate_agent", "cmd_front", "cmd_tune", "register"]

#: The reference of ``etsc-gym benchmark`` when --reference is not given: the best analytic
#: agent (the fewest falls of every baseline and preset) on push-v1's validation split.
DEFAULT_REFERENCE = "osc"


def _error(command: str, message: str) -> int:
    print(f"etsc-gym {command}: error: {message}", file=sys.stderr)
    return 2


def _agents(specs: list[str]) -> dict[str, Any]:
    from etsc_gym.benchmark.agents import parse_agent

    agents: dict[str, Any] = {}
    for spec in specs:
        name, agent = parse_agent(spec)
        if name in agents:
            raise ValueError(f"two agents are named {name!r}; name them with NAME=SPEC")
        agents[name] = agent
    return agents


def cmd_benchmark(args: argparse.Namespace) -> int:
    """``etsc-gym benchmark``: score agents on a protocol split, write the scorecard."""
    from etsc_gym.benchmark.protocol import get_protocol
    from etsc_gym.benchmark.runner import run_agents
    from etsc_gym.benchmark.scorecard import build_scorecard, markdown, write_scorecard

    command = "benchmark"
    problem = ray_flags_problem(args.serial, args.address, args.workers)
    if problem:
        return _error(command, problem)
    try:
        protocol = get_protocol(args.protocol)
        agents = _agents(args.agent)
        reference = args.reference
        if reference is not None and reference not in agents:
            ref = _agents([reference])
            reference = next(iter(ref))
            agents = {**ref, **agents} if reference not in agents else agents
    except (ValueError, ImportError) as exc:
        return _error(command, str(exc))
    out = Path(args.out)
    n = protocol.n_episodes(args.split) if args.limit is None else args.limit
    print(
        f"benchmark: {len(agents)} agent(s) x {min(n, protocol.n_episodes(args.split))} "
        f"{args.split} episodes of {protocol.name} -> {out}",
        file=sys.stderr,
    )
    start = time.perf_counter()
    try:
        records = run_agents(
            agents,
            protocol,
            args.split,
            out=out,
            limit=args.limit,
            serial=args.serial,
            address=args.address,
            workers=args.workers,
            progress=not args.quiet,
        )
    except (ValueError, ImportError, ConnectionError) as exc:
        return _error(command, str(exc))
    card = build_scorecard(
        protocol,
        args.split,
        records,
        reference=reference,
        agent_specs={name: a.describe() for name, a in agents.items()},
        limit=args.limit,
    )
    paths = write_scorecard(card, out)
    print(markdown(card))
    print(f"({time.perf_counter() - start:.0f} s) wrote " + ", ".join(str(p) for p in paths))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """``etsc-gym tune``: search constant gains on the validation split (CMA-ES, per limit)."""
    from etsc_gym.benchmark.tune import TUNED_GAINS, TuneSettings, tune_limits

    command = "tune"
    problem = ray_flags_problem(args.serial, args.address, args.workers)
    if problem:
        return _error(command, problem)
    ratios = list(args.max_com_ratio)
    try:
        settings = TuneSettings(
            controller=args.controller,
            protocol=args.protocol,
            split=args.split,
            budget=args.budget,
            episodes=args.episodes,
            max_com_ratio=ratios[0],
            seed=args.seed,
            gains=TUNED_GAINS if args.gains is None else tuple(args.gains),
            sigma0=args.sigma0,
        )
        results = tune_limits(
            settings,
            ratios,
            Path(args.out),
            address=args.address,
            workers=args.workers,
            serial=args.serial,
            install=args.install,
            limit_names=True if args.limit_names else None,
        )
    except (ValueError, ImportError, ConnectionError) as exc:
        return _error(command, str(exc))
    for preset, path in results:
        search = preset.search or {}
        best, nominal = search.get("best", {}), search.get("nominal", {})
        print(
            f"{preset.name} (CoM limit {search.get('settings', {}).get('max_com_ratio')}): "
            f"{best.get('falls')} falls / {settings.episodes} episodes (nominal "
            f"{nominal.get('falls')}), {search.get('outcome')}, action {list(preset.action)}; "
            f"wrote {path}"
        )
    return 0


def cmd_front(args: argparse.Namespace) -> int:
    """``etsc-gym front``: the controller and its per-limit presets on a split (front.json)."""
    from etsc_gym.benchmark.front import FrontSettings, run_front

    command = "front"
    problem = ray_flags_problem(args.serial, args.address, args.workers)
    if problem:
        return _error(command, problem)
    start = time.perf_counter()
    try:
        settings = FrontSettings(
            controller=args.controller, protocol=args.protocol, split=args.split, limit=args.limit
        )
        front, paths = run_front(
            settings,
            Path(args.out),
            episodes_out=Path(args.episodes_out),
            serial=args.serial,
            address=args.address,
            workers=args.workers,
            progress=not args.quiet,
        )
    except (ValueError, ImportError, ConnectionError) as exc:
        return _error(command, str(exc))
    from etsc_gym.benchmark.front import markdown_front

    print(markdown_front(front))
    print(f"({time.perf_counter() - start:.0f} s) wrote " + ", ".join(str(p) for p in paths))
    return 0


def cmd_evaluate_agent(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> int:
    """``etsc-gym evaluate --agent SPEC``: the agent's episodes through the env, a table.

    With ``--json F`` the episodes and their means are written to F, as for a baseline.
    """
    from etsc_gym.benchmark.agents import parse_agent
    from etsc_gym.envs.evaluate import evaluate_baseline, format_table, summarize

    try:
        name, agent = parse_agent(args.agent)
        kwargs = {**env_kwargs, "action_mode": agent.action_mode, **agent.env_kwargs()}
        results = evaluate_baseline(
            controller=agent.controller,
            episodes=args.episodes,
            seed=args.seed,
            env_kwargs=kwargs,
            policy=agent.make_policy(),
            env_id=args.env or "ETSCMarch-v0",
        )
    except (ValueError, ImportError) as exc:
        return _error("evaluate", str(exc))
    env_id = args.env or "ETSCMarch-v0"
    print(f"{env_id}, agent {name}, {args.episodes} episode(s)")
    print(format_table(results))
    if args.json is not None:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "env_id": env_id,
            "agent": name,
            "agent_spec": args.agent,
            "agent_description": agent.describe(),
            "controller": agent.controller,
            "env_kwargs": kwargs,
            "seed": args.seed,
            "episodes": results,
            "mean": summarize(results),
        }
        path.write_text(json.dumps(payload, indent=2))
        print(f"wrote {path}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``benchmark``, ``tune`` and ``front`` to the ``etsc-gym`` sub-parsers."""
    from etsc_gym.benchmark.agents import SPEC_HELP
    from etsc_gym.benchmark.protocol import PROTOCOLS, SPLITS
    from etsc_gym.benchmark.tune import TUNED_GAINS
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.envs.march.spaces import GAIN_NAMES

    b = subparsers.add_parser(
        "benchmark",
        help="score agents on the push-recovery protocol (scorecard JSON, Markdown, figures)",
        description=(
            "Run every agent on the episodes of a protocol split (Ray tasks, local by default; "
            "resumable into the same --out) and write OUT/scorecard.json, scorecard.md and "
            "figures. docs/benchmark.md defines the protocol."
        ),
    )
    b.add_argument("--agent", action="append", required=True, help=SPEC_HELP)
    b.add_argument(
        "--reference",
        default=DEFAULT_REFERENCE,
        help=f"agent spec of the paired comparisons (default {DEFAULT_REFERENCE}: the best "
        "analytic agent on push-v1's validation split)",
    )
    b.add_argument("--split", choices=SPLITS, default="test", help="the episodes to score")
    b.add_argument("--protocol", default="push-v1", help=f"one of {sorted(PROTOCOLS)}")
    b.add_argument("--out", default="runs/benchmark", help="episodes and scorecard directory")
    b.add_argument("--address", default=None, help="join this Ray cluster (default: local Ray)")
    b.add_argument(
        "--workers", type=positive_int, default=None, help="CPUs of the local Ray instance"
    )
    b.add_argument("--serial", action="store_true", help="run in this process, without Ray")
    b.add_argument(
        "--limit", type=positive_int, default=None, help="score only the first N episodes"
    )
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_benchmark)

    t = subparsers.add_parser(
        "tune",
        help="tune an analytic controller's constant gains on the validation split",
        description=(
            "Search the constant gains (gains-mode exponents) that minimise the falls on the "
            "first --episodes episodes of a protocol split, with the mean CoM error held "
            "within --max-com-ratio of the nominal gains', with Optuna's CMA-ES sampler, the "
            "trials as Ray tasks (or --serial). Writes OUT/<controller>_tuned.json (a preset "
            "with its search record), or with several limits OUT/<controller>_tuned_c<100 R>"
            ".json per limit; OUT/evaluations.jsonl lets an interrupted run resume. A robot "
            "protocol (--protocol g1-push-v1) tunes that robot's gains: the names start with "
            "<robot>_ (g1_osc_tuned) and the preset only loads in that robot's env."
        ),
    )
    t.add_argument(
        "--controller",
        choices=CONTROLLERS,
        required=True,
        help="the controller whose gains to tune",
    )
    t.add_argument(
        "--split", choices=SPLITS, default="validation", help="the episodes the search runs on"
    )
    t.add_argument(
        "--protocol",
        default="push-v1",
        help=f"one of {sorted(PROTOCOLS)}; its robot is the preset's robot",
    )
    t.add_argument(
        "--budget", type=positive_int, default=24, help="trials (the nominal gains included)"
    )
    t.add_argument(
        "--episodes", type=positive_int, default=48, help="episodes per trial (the first N)"
    )
    t.add_argument(
        "--max-com-ratio",
        type=positive_float,
        nargs="+",
        default=[1.1],
        metavar="R",
        help="a trial's mean CoM error must be at most R times the nominal gains' (default "
        "1.1); several limits run one search each, in one command, each winner named "
        "<controller>_tuned_c<100 R>",
    )
    t.add_argument(
        "--gains",
        nargs="+",
        default=None,
        metavar="GAIN",
        help=f"the gains searched: 'all' or names of {list(GAIN_NAMES)} (default "
        f"{' '.join(TUNED_GAINS)}; the others stay nominal)",
    )
    t.add_argument(
        "--sigma0",
        type=positive_float,
        default=0.3,
        help="CMA-ES's initial step in the exponents' range scaled to [0, 1] (default 0.3: a "
        "standard deviation of 0.6 per exponent)",
    )
    t.add_argument(
        "--limit-names",
        action="store_true",
        help="name the preset <controller>_tuned_c<100 R> also for a single --max-com-ratio",
    )
    t.add_argument("--seed", type=nonnegative_int, default=0, help="the CMA-ES sampler's seed")
    t.add_argument("--out", default="runs/tune", help="the search's episodes, log and preset files")
    t.add_argument(
        "--install", action="store_true", help="also register the preset (write it into etsc_gym)"
    )
    t.add_argument("--address", default=None, help="join this Ray cluster (default: local Ray)")
    t.add_argument(
        "--workers", type=positive_int, default=None, help="concurrent trials (local Ray CPUs)"
    )
    t.add_argument("--serial", action="store_true", help="trials in this process, without Ray")
    t.set_defaults(func=cmd_tune)

    f = subparsers.add_parser(
        "front",
        help="score a controller and its per-CoM-limit tuned presets: falls against CoM error",
        description=(
            "Score the nominal CONTROLLER agent and every registered <controller>_tuned_c<N> "
            "preset (etsc-gym tune --max-com-ratio ...) on a protocol split with the benchmark "
            "runner (resumable into --episodes-out) and write OUT/front.json, front.md, "
            "front.png (falls against the CoM error) and the scorecard. docs/benchmark.md, "
            "'The analytic front'."
        ),
    )
    f.add_argument("--controller", choices=CONTROLLERS, required=True, help="the controller")
    f.add_argument("--split", choices=SPLITS, default="test", help="the episodes to score")
    f.add_argument("--protocol", default="push-v1", help=f"one of {sorted(PROTOCOLS)}")
    f.add_argument("--out", default="runs/front", help="front.json, front.md, front.png")
    f.add_argument(
        "--episodes-out",
        default="runs/front",
        help="where the episode records go (a re-run resumes; default runs/front)",
    )
    f.add_argument(
        "--limit", type=positive_int, default=None, help="score only the first N episodes"
    )
    f.add_argument("--address", default=None, help="join this Ray cluster (default: local Ray)")
    f.add_argument(
        "--workers", type=positive_int, default=None, help="CPUs of the local Ray instance"
    )
    f.add_argument("--serial", action="store_true", help="run in this process, without Ray")
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.set_defaults(func=cmd_front)
