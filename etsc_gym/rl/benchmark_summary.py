"""The report of the RL experiment on a benchmark: summary.json, summary.md, figures.

:func:`write_benchmark_summary` writes what
:func:`etsc_gym.rl.benchmark_experiment.run_benchmark_experiment` returns: ``summary.json``,
``summary.md`` (:func:`benchmark_markdown`) and, with matplotlib, ``learning_curves.png``
(validation falls and mean CoM error against environment steps per seed, the best analytic
agent's levels as lines), ``test_falls.png`` (test falls of every selected policy and of
that agent, Wilson 95 % intervals), with a front ``front_position.png`` (test fall rate
against CoM error of the front's points and of every seed's policy) and with a CoM budget
``budget.png`` (the multiplier λ and the rollouts' mean cost against env steps, per seed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from etsc_gym.reports import errorbar_point, save_figure, write_report_files

__all__ = ["benchmark_markdown", "plot_benchmark", "write_benchmark_summary"]


def _ci(ci: list[float] | None, mult: float, digits: int) -> str:
    if ci is None:
        return "-"
    return f"[{mult * ci[0]:+.{digits}f}, {mult * ci[1]:+.{digits}f}]"


def _common(seed_row: dict[str, Any]) -> str:
    """The CoM diff on the episodes both survived (- for a summary that predates it)."""
    c = seed_row.get("paired_com_error_common_vs_best_m")
    if c is None:
        return "-"
    if c["diff"] is None:
        return f"- ({c['episodes']})"
    return f"{1e3 * c['diff']:+.2f} {_ci(c['ci'], 1e3, 2)} ({c['episodes']})"


def _front_lines(summary: dict[str, Any]) -> list[str]:
    """The verdict against each front point (none for a summary without a front)."""
    front = summary.get("front")
    if not front or not front["points"]:
        return []
    lines = [
        "",
        "Against the analytic front on the test split (policy minus point; paired bootstrap "
        "95 %; met: fewer falls resolved, or the point's CoM error resolvably better on the "
        "episodes both survive):",
        "",
        "| seed | point (test falls, CoM RMS [mm]) | fall rate diff [pp] | CoM diff, both up [mm] "
        "(episodes) | met |",
        "|---|---|---|---|---|",
    ]
    for s in summary["seeds"]:
        for name, v in s["vs_front"].items():
            t = front["points"][name]["test"]
            c = v["com_error_common_m"]
            com = "-" if c["diff"] is None else f"{1e3 * c['diff']:+.2f} {_ci(c['ci'], 1e3, 2)}"
            lines.append(
                f"| {s['seed']} | {name} ({t['falls']}, {1e3 * t['com_error_rms_m']:.2f}) | "
                f"{100 * v['falls_diff']:+.1f} {_ci(v['falls_diff_ci'], 100, 1)} | {com} "
                f"({c['episodes']}) | {'yes' if v['met'] else 'no'} |"
            )
    return lines


def _budget_lines(summary: dict[str, Any]) -> list[str]:
    """The CoM budget and λ per seed (none for a run without a budget)."""
    rows = [(s["seed"], s.get("budget")) for s in summary["seeds"]]
    rows = [(seed, b) for seed, b in rows if b is not None]
    if not rows:
        return []
    lines = [
        "",
        f"CoM budget D = {1e3 * rows[0][1]['budget_m']:.2f} mm on the mean per-step CoM error "
        "(the multiplier λ [reward/m] at the end, its maximum, and over the last tenth of the "
        "updates its mean and the rollouts' mean cost):",
        "",
        "| seed | updates | final λ | max λ | last tenth: mean λ | last tenth: mean cost [mm] |",
        "|---|---|---|---|---|---|",
    ]
    for seed, b in rows:
        lines.append(
            f"| {seed} | {b['updates']} | {b['final_lambda']:.1f} | {b['max_lambda']:.1f} | "
            f"{b['last_tenth_mean_lambda']:.1f} | {1e3 * b['last_tenth_mean_cost_m']:.2f} |"
        )
    return lines


def benchmark_markdown(summary: dict[str, Any]) -> str:
    """The summary as Markdown: the protocol, the best analytic agent, the verdict per seed."""
    best = summary["best_analytic_agent"]
    val_eps = summary["validation_episodes"]
    lines = [
        f"# RL on `{summary['protocol']}` v{summary['protocol_version']}",
        "",
        f"{len(summary['seeds'])} seeds x {summary['timesteps_per_seed']:,} env steps, a "
        f"checkpoint every {summary['checkpoint_every']:,}; every checkpoint scored on the "
        f"first {val_eps} validation episodes; selection rule `{summary['selection']['rule']}`; "
        f"test on {summary['test_episodes']} test episodes.",
        "",
        "Best analytic agent on the same validation episodes (fewest falls, ties: lower CoM "
        f"error): **{best['name']}**.",
        "",
        "| candidate | validation falls | CoM RMS [mm] |",
        "|---|---|---|",
    ]
    for name, ref in summary["references"].items():
        v = ref["validation"]
        lines.append(
            f"| {name} | {v['falls']}/{v['episodes']} | {1e3 * v['com_error_rms_m']:.2f} |"
        )
    bt = best["test"]
    lines += [
        "",
        f"Test split, against {best['name']} ({bt['falls']}/{bt['episodes']} falls, CoM RMS "
        f"{1e3 * bt['com_error_rms_m']:.2f} mm); paired bootstrap 95 % intervals, policy minus "
        "agent; CoM diff on all episodes, and on the episodes neither fell on (both up: the "
        "one the target uses, as an episode's CoM RMS runs to its end):",
        "",
        "| seed | selected (steps) | test falls | fall rate diff [pp] | CoM diff [mm] | "
        "CoM diff, both up [mm] (episodes) | McNemar p | target met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summary["seeds"]:
        p = s["policy"]
        f = s["paired_falls_vs_best"]
        c = s["paired_com_error_vs_best_m"]
        lines.append(
            f"| {s['seed']} | {s['selected']['steps']:,} | {p['falls']}/{p['episodes']} | "
            f"{100 * f['diff']:+.1f} {_ci(f['ci'], 100, 1)} | {1e3 * c['diff']:+.2f} "
            f"{_ci(c['ci'], 1e3, 2)} | {_common(s)} | {s['mcnemar_vs_best']['p']:.3g} | "
            f"{'yes' if s['target_met'] else 'no'} |"
        )
    lines += _front_lines(summary) + _budget_lines(summary)
    agg = summary["aggregate"]
    if agg is not None:
        lo, hi = agg["prob_improvement_ci"]
        lines += [
            "",
            f"Over the seeds: P(policy > {best['name']}) = {agg['prob_improvement']:.3f} "
            f"[{lo:.3f}, {hi:.3f}] over {agg['prob_improvement_tasks']} grid cells "
            f"(stratified bootstrap 95 %); IQM cell survival {agg['iqm_survival']:.3f}.",
        ]
    lines += [
        "",
        f"Target met (every seed, and the probability of improvement above 1/2): "
        f"**{'yes' if summary['target_met'] else 'no'}**.",
        "",
        f"Learning curves (validation falls of {val_eps}, and mean CoM RMS [mm], per checkpoint; "
        f"{best['name']}: {best['validation']['falls']}, "
        f"{1e3 * best['validation']['com_error_rms_m']:.2f} mm):",
        "",
        "| seed | "
        + " | ".join(f"{r['steps']:,}" for r in summary["seeds"][0]["learning_curve"])
        + " |",
        "|---|" + "---|" * len(summary["seeds"][0]["learning_curve"]),
    ]
    for s in summary["seeds"]:
        cells = [f"{r['falls']} ({1e3 * r['com_error_rms_m']:.2f})" for r in s["learning_curve"]]
        lines.append(f"| {s['seed']} | " + " | ".join(cells) + " |")
    trends = [(s["seed"], s.get("curve_trend")) for s in summary["seeds"]]
    if any(t is not None and t["second_half"] is not None for _, t in trends):
        lines += [
            "",
            "Do more steps still help? Theil-Sen slope of the validation fall rate [pp per "
            "10^5 steps] with its 95 % interval, over the whole curve and over its second half; "
            "Kendall's tau of falls against steps:",
            "",
            "| seed | whole curve | second half | Kendall tau (p) |",
            "|---|---|---|---|",
        ]
        for seed, t in trends:
            if t is None or t["second_half"] is None:
                continue
            cols = []
            for part in ("whole", "second_half"):
                sl = t[part]
                cols.append(f"{sl['pp_per_1e5_steps']:+.2f} {_ci(sl['ci95'], 1, 2)}")
            k = t["kendall_falls_vs_steps"]
            cols.append("-" if k is None else f"{k['tau']:+.2f} ({k['p']:.2g})")
            lines.append(f"| {seed} | " + " | ".join(cols) + " |")
    t = summary["timings_s"]
    lines += [
        "",
        "Time per stage [s]: "
        + ", ".join(f"{k.removesuffix('_s')} {v:.0f}" for k, v in t.items())
        + f" (jobs: {summary['parallel']}, compute backend: {summary['compute_backend']}).",
    ]
    return "\n".join(lines) + "\n"


def plot_benchmark(summary: dict[str, Any], out: Path) -> list[Path]:
    """learning_curves.png and test_falls.png (module docs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from etsc_gym.benchmark.scorecard import wilson

    best = summary["best_analytic_agent"]
    paths = []
    fig, (ax, ax_com) = plt.subplots(1, 2, figsize=(11, 4.2))
    for s in summary["seeds"]:
        x = [r["steps"] for r in s["learning_curve"]]
        (line,) = ax.plot(
            x, [r["falls"] for r in s["learning_curve"]], marker="o", label=f"seed {s['seed']}"
        )
        ax_com.plot(
            x,
            [1e3 * r["com_error_rms_m"] for r in s["learning_curve"]],
            marker="o",
            color=line.get_color(),
        )
        sel = s["selected"]
        ax.plot([sel["steps"]], [sel["falls"]], marker="*", markersize=14, color="k")
        ax_com.plot(
            [sel["steps"]], [1e3 * sel["com_error_rms_m"]], marker="*", markersize=14, color="k"
        )
    ax.axhline(best["validation"]["falls"], color="k", ls="--", label=f"{best['name']}")
    ax_com.axhline(1e3 * best["validation"]["com_error_rms_m"], color="k", ls="--")
    top = max(
        [best["validation"]["falls"]]
        + [r["falls"] for s in summary["seeds"] for r in s["learning_curve"]]
    )
    ax.set_ylim(0, 1.1 * max(top, 1))
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"validation falls (of {summary['validation_episodes']})")
    ax.set_title(f"{summary['protocol']} validation falls (star: selected)", fontsize=10)
    ax.legend(fontsize=8)
    ax_com.set_xlabel("environment steps")
    ax_com.set_ylabel("mean CoM RMS error [mm]")
    ax_com.set_title("validation CoM tracking (dashed: best analytic agent)", fontsize=10)
    for a in (ax, ax_com):
        a.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "learning_curves.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.8))
    names = [f"seed {s['seed']}" for s in summary["seeds"]] + [best["name"]]
    cards = [s["policy"] for s in summary["seeds"]] + [best["test"]]
    rates = [100 * c["falls"] / max(c["episodes"], 1) for c in cards]
    cis = [wilson(c["falls"], c["episodes"]) for c in cards]
    err = [
        [r - 100 * lo for r, (lo, _) in zip(rates, cis, strict=True)],
        [100 * hi - r for r, (_, hi) in zip(rates, cis, strict=True)],
    ]
    ax.bar(names, rates, yerr=err, capsize=4, color=["C0"] * len(summary["seeds"]) + ["0.5"])
    ax.set_ylabel("test fall rate [%] (Wilson 95 %)")
    ax.set_title(f"{summary['protocol']} test, {summary['test_episodes']} episodes")
    fig.tight_layout()
    paths.append(out / "test_falls.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    paths += _plot_front_position(summary, out, plt)
    paths += _plot_budget(summary, out, plt)
    return paths


def _plot_front_position(summary: dict[str, Any], out: Path, plt: Any) -> list[Path]:
    """front_position.png: test fall rate against CoM RMS, the front's points and the policies."""
    from etsc_gym.benchmark.scorecard import wilson

    front = summary.get("front")
    if not front or not front["points"]:
        return []
    fig, ax = plt.subplots(figsize=(6.5, 4.5))

    def point(card: dict[str, Any], label: str, **style: Any) -> tuple[float, float]:
        lo, hi = wilson(card["falls"], card["episodes"])
        cx = card.get("com_error_rms_m_ci") or [card["com_error_rms_m"]] * 2
        return errorbar_point(
            ax,
            1e3 * card["com_error_rms_m"],
            100 * card["falls"] / max(card["episodes"], 1),
            (1e3 * cx[0], 1e3 * cx[1]),
            (100 * lo, 100 * hi),
            label,
            **style,
        )

    pts = sorted(
        point(p["test"], name, color="0.4", marker="o") for name, p in front["points"].items()
    )
    ax.plot(*zip(*pts, strict=True), color="0.6", linestyle="--", linewidth=1, zorder=0)
    for s in summary["seeds"]:
        point(s["policy"], f"seed {s['seed']}", marker="*", markersize=12)
    ax.set_xlabel("mean CoM error RMS [mm] (bootstrap 95 %)")
    ax.set_ylabel("test fall rate [%] (Wilson 95 %)")
    ax.set_title(f"{summary['protocol']} test: the policies on the analytic front", fontsize=10)
    ax.grid(alpha=0.3)
    return [save_figure(fig, out / "front_position.png")]


def _plot_budget(summary: dict[str, Any], out: Path, plt: Any) -> list[Path]:
    """budget.png: λ and the rollouts' mean cost against env steps per seed, D as a line."""
    rows = [(s["seed"], s.get("budget")) for s in summary["seeds"]]
    rows = [(seed, b) for seed, b in rows if b is not None]
    if not rows:
        return []
    fig, (ax, ax_cost) = plt.subplots(1, 2, figsize=(11, 4.0))
    for seed, b in rows:
        x = [r["steps"] for r in b["trajectory"]]
        ax.plot(x, [r["lambda"] for r in b["trajectory"]], label=f"seed {seed}")
        ax_cost.plot(x, [1e3 * r["cost_m"] for r in b["trajectory"]], alpha=0.8)
    ax_cost.axhline(1e3 * rows[0][1]["budget_m"], color="k", ls="--", label="budget D")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("λ [reward / m]")
    ax.set_title("the CoM budget's multiplier", fontsize=10)
    ax.legend(fontsize=8)
    ax_cost.set_xlabel("environment steps")
    ax_cost.set_ylabel("rollout mean CoM cost [mm]")
    ax_cost.set_title("the constrained cost (thinned)", fontsize=10)
    ax_cost.legend(fontsize=8)
    for a in (ax, ax_cost):
        a.grid(alpha=0.3)
    return [save_figure(fig, out / "budget.png")]


def write_benchmark_summary(summary: dict[str, Any], out: Path) -> list[Path]:
    """summary.json, summary.md and the figures (without matplotlib: no figures)."""
    return write_report_files(
        out, "summary", summary, benchmark_markdown(summary), lambda: plot_benchmark(summary, out)
    )
