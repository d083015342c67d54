r"""Falls against CoM error: the learned policies beside the front of constant analytic gains.

    python experiments/tune_gains.py --episodes 100 --seed 20000 --com -0.5 -0.25 0 0.25 0.5 \
        --base 0 0.25 0.5 0.75 --out docs/rl/front_test.json
    python experiments/pareto_front.py docs/rl/front_test.json docs/rl/tuned/summary.json \
        docs/rl/gains/summary.json docs/rl/matched/summary.json docs/rl/residual/summary.json \
        --labels "gains from osc_tuned" "gains from nominal" "gains from osc_stiff" \
        "residual on OSC" --out docs/rl/front.png

The first command runs a grid of constant gains (OSC with other fixed gains, no learning) on
an experiment's test episodes; it is a description of what fixed gains achieve on exactly the
episodes the policies were tested on, not a selection (nothing is chosen on it). The second
plots each setting's falls against its mean CoM error RMS, draws the settings no other one
beats in both (the front), and places each experiment's selected policies on the same axes. A
policy *dominated* by a setting falls no more often and tracks the CoM no worse on average,
one of the two strictly; the table printed says which setting dominates each policy, if any.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def dominates(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether point a = (falls, CoM error) is no worse than b in both and better in one."""
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


def front(points: dict[str, tuple[float, float]]) -> list[str]:
    """The names of the non-dominated points, by increasing CoM error."""
    names = [n for n in points if not any(dominates(points[m], points[n]) for m in points)]
    return sorted(names, key=lambda n: points[n][1])


def load_policies(
    path: Path, label: str, seed: int, episodes: int
) -> dict[str, tuple[float, float]]:
    """Each seed's selected policy of an rl-experiment summary as (falls, CoM error [mm])."""
    summary: dict[str, Any] = json.loads(path.read_text())
    if (summary["test_seed"], summary["test_episodes"]) != (seed, episodes):
        raise SystemExit(
            f"{path}: tested on episodes {summary['test_seed']}.. ({summary['test_episodes']}), "
            f"the grid on {seed}.. ({episodes}); compare on the same episodes"
        )
    return {
        f"{label} seed {row['seed']}": (
            float(row["policy"]["falls"]),
            1e3 * float(row["policy"]["com_error_rms_m"]["mean"]),
        )
        for row in summary["seeds"]
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("grid", type=Path, help="experiments/tune_gains.py --out JSON")
    parser.add_argument("summaries", type=Path, nargs="*", help="rl-experiment summary.json")
    parser.add_argument(
        "--labels", nargs="+", default=None, help="one per summary (default: its directory's name)"
    )
    parser.add_argument("--out", type=Path, default=None, help="write the plot (PNG)")
    args = parser.parse_args()
    labels = args.labels or [path.parent.name for path in args.summaries]
    if len(labels) != len(args.summaries):
        parser.error(f"--labels: {len(labels)} given for {len(args.summaries)} summaries")

    grid: dict[str, Any] = json.loads(args.grid.read_text())
    settings = {r["name"]: (float(r["falls"]), float(r["com_error_rms_mm"])) for r in grid["rows"]}
    experiments = {
        label: load_policies(path, label, grid["seed"], grid["episodes"])
        for label, path in zip(labels, args.summaries, strict=True)
    }
    on_front = front(settings)
    print(
        f"front of {len(settings)} constant-gain settings on {grid['env']} episodes "
        f"{grid['seed']}..{grid['seed'] + grid['episodes'] - 1}:"
    )
    for name in on_front:
        falls, com = settings[name]
        print(f"  {name}: {falls:.0f} falls, CoM {com:.2f} mm")
    print("policies (falls, CoM [mm]) and the settings that dominate them:")
    for policies in experiments.values():
        for name, point in policies.items():
            better = [n for n in on_front if dominates(settings[n], point)]
            print(f"  {name}: {point[0]:.0f}, {point[1]:.2f}; dominated by {better or 'none'}")

    if args.out is None:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    xs = [settings[n][1] for n in settings]
    ys = [settings[n][0] for n in settings]
    ax.scatter(xs, ys, color="0.6", s=18, label="OSC, constant gains (grid)", zorder=2)
    ax.plot(
        [settings[n][1] for n in on_front],
        [settings[n][0] for n in on_front],
        color="0.3",
        lw=1.0,
        label="their front",
        zorder=1,
    )
    if "nominal" in settings:
        ax.scatter(
            *settings["nominal"][::-1], color="k", marker="s", s=50, label="OSC, paper gains"
        )
    markers = "o^vD<>"
    for k, (label, policies) in enumerate(experiments.items()):
        ax.scatter(
            [p[1] for p in policies.values()],
            [p[0] for p in policies.values()],
            marker=markers[k % len(markers)],
            s=45,
            label=f"policies: {label}",
            zorder=3,
        )
    ax.set_xlabel("CoM error RMS, mean over episodes [mm]")
    ax.set_ylabel(f"falls / {grid['episodes']} test episodes")
    ax.set_title(f"{grid['env']}: learned policies and constant gains, same episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
