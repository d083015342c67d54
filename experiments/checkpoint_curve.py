"""Every checkpoint of a training run on the same held-out episodes: the learning curve.

    python experiments/checkpoint_curve.py runs/push_ppo_seed0 --episodes 30 --seed 1000

For each ``checkpoints/model_<N>_steps.zip`` (with its normalization statistics) the
deterministic policy runs the episodes with seeds seed .. seed + episodes - 1 of the run's
environment; prints mean return and falls with 95% confidence half-widths, and writes
``checkpoint_curve.json`` (and ``.png`` with matplotlib) into the run directory. Needs the
``rl`` extra. ``--reference DIR/evaluation.json`` (from ``etsc-gym evaluate --policy`` on the
same seeds) draws the analytic baselines as horizontal lines; ``--replot`` redraws from the
JSON without evaluating again.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from etsc_gym.policy.files import run_config
from etsc_gym.rl.evaluate import Agent, evaluate_agents, mean_ci


def _steps(checkpoint: Path) -> int:
    """The step count N of a model_<N>_steps.zip checkpoint."""
    return int(re.findall(r"\d+", checkpoint.stem)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="run directory of etsc-gym train")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--reference", type=Path, default=None, help="an evaluation.json")
    parser.add_argument("--replot", action="store_true", help="redraw checkpoint_curve.json")
    parser.add_argument(
        "--serial",
        action="store_true",
        help="run the episodes in this process (default: parallel Ray tasks when Ray is installed)",
    )
    args = parser.parse_args()
    out = args.run / "checkpoint_curve.json"
    if args.replot:
        plot(args.run, json.loads(out.read_text())["rows"], args.reference)
        return

    config = run_config(args.run)
    checkpoints = sorted((args.run / "checkpoints").glob("model_*_steps.zip"), key=_steps)
    if not checkpoints:
        raise SystemExit(f"no checkpoints in {args.run / 'checkpoints'}")
    agents = {
        str(_steps(path)): Agent(
            config.get("controller", "idc"), str(path), config.get("action_mode", "residual")
        )
        for path in checkpoints
    }
    results = evaluate_agents(
        agents,
        args.episodes,
        args.seed,
        config["env_id"],
        config.get("env_kwargs", {}),
        backend="serial" if args.serial else "auto",
    )
    rows = []
    for key, episodes in results.items():
        steps = int(key)
        ret = mean_ci([e["return"] for e in episodes])
        falls = mean_ci([float(e["fell"]) for e in episodes])
        rows.append({"steps": steps, "return": ret, "falls": falls})
        print(f"{steps:>8d} steps  return {ret[0]:7.1f} ± {ret[1]:5.1f}  falls {falls[0]:.3f}")

    out.write_text(json.dumps({"seeds": [args.seed, args.seed + args.episodes - 1], "rows": rows}))
    print(f"wrote {out}")
    plot(args.run, rows, args.reference)


def plot(run: Path, rows: list[dict], reference: Path | None) -> None:
    """checkpoint_curve.png: return and falls per checkpoint, baselines as lines if given."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.5))
    steps = [r["steps"] for r in rows]
    ax1.errorbar(steps, [r["return"][0] for r in rows], [r["return"][1] for r in rows], capsize=3)
    ax1.set(xlabel="training steps", ylabel="return", title="held-out return (95% CI)")
    ax2.errorbar(steps, [r["falls"][0] for r in rows], [r["falls"][1] for r in rows], capsize=3)
    ax2.set(xlabel="training steps", ylabel="fall fraction", title="held-out falls (95% CI)")
    if reference is not None:
        summary = json.loads(reference.read_text())["summary"]
        for kind, color in (("kdc", "tab:orange"), ("idc", "tab:green"), ("osc", "tab:purple")):
            if kind in summary:
                for ax, key in ((ax1, "return"), (ax2, "fell")):
                    ax.axhline(summary[kind][key]["mean"], color=color, ls="--", label=kind.upper())
        ax2.legend(fontsize=8)
    fig.suptitle(f"{run_config(run)['env_id']}: checkpoints of {run.name} (same test episodes)")
    fig.tight_layout()
    fig.savefig(run / "checkpoint_curve.png", dpi=110)
    print(f"wrote {run / 'checkpoint_curve.png'}")


if __name__ == "__main__":
    main()
