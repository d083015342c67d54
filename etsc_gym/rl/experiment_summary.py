"""Writing the experiment's summary: summary.json, summary.md and its plots."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.reports import write_report_files
from etsc_gym.rl.evaluate import METRICS

SUMMARY_FILE = "summary.json"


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
    """The summary's tables in Markdown (a benchmark experiment's: `benchmark_markdown`)."""
    if summary.get("protocol") is not None:
        from etsc_gym.rl.benchmark_summary import benchmark_markdown

        return benchmark_markdown(summary)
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
    return write_report_files(
        summary_dir,
        Path(SUMMARY_FILE).stem,
        summary,
        markdown_summary(summary),
        lambda: plot_summary(summary, summary_dir),
    )
