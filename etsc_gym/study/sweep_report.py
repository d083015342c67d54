"""sweep.md and the sweep's figures from the records of ``DIR/sweep.json``.

Survival of a cell (controller, touchdown speed, push) is the fraction of its seeds that neither
fell nor diverged, with a 95 % Wilson score interval (``scipy.stats.binomtest``); records with an
``error`` are left out of it and counted apart. The tracking metrics are averaged over the runs
that survived (a run that fell is shorter and ends in the fall), the controller's health over all
the cell's runs (:func:`etsc_gym.sim.health.aggregate_health`, as ``etsc-gym evaluate`` and
the benchmark aggregate it; "-" for records written before a metric existed), the mechanism
measures of the
``*_onset`` window (up to the start of the fall) over the runs that fell. The *limit* of a
controller along one axis is the largest value up to which every cell of the axis keeps a
survival of at least
``LIMIT_SURVIVAL`` (the cell before the first one that fails it). The paper's claims
(:data:`etsc_gym.study.report.CLAIMS`) are checked per seed: seed k is the same episode for
every controller (common random numbers), so each seed where the controllers a claim needs all
survived is one paired test of the claim.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.sim.health import HEALTH_COLUMNS, aggregate_health
from etsc_gym.study.report import CLAIMS
from etsc_gym.study.sweep_grid import ONSET_WINDOW, PUSH_WINDOW

#: Survival a cell needs to count as survived in the limits [-].
LIMIT_SURVIVAL: float = 0.9
#: Confidence level of the survival intervals.
CONFIDENCE: float = 0.95

#: (record key, title, scale, format) of the tables of means over surviving runs.
TRACKING: tuple[tuple[str, str, float, str], ...] = (
    ("com_error_rms_m", "CoM error RMS [mm]", 1000.0, "{:.2f}"),
    ("null_error_rms", "null-space error ‖V̂ ė_N‖ RMS [rad/s]", 1.0, "{:.4f}"),
    ("foot_slip_max_m", "foot slip max [mm]", 1000.0, "{:.2f}"),
    ("torque_rms_Nm", "torque RMS [N m]", 1.0, "{:.2f}"),
    ("delta_C_peak_N", "δ_C peak [N]", 1.0, "{:.0f}"),
    ("Lambda_N_norm_max", "max ‖Λ̃_N‖", 1.0, "{:.3g}"),
    ("Gamma_N_norm_max", "max ‖Γ̃_N‖", 1.0, "{:.3g}"),
    ("qp_saturation_frac", "QP saturation (fraction of ticks)", 1.0, "{:.3f}"),
    (
        "cop_saturation_single_frac",
        "CoP at the stance sole's edge (fraction of ticks)",
        1.0,
        "{:.3f}",
    ),
)

#: (record key of fallen runs, record key of surviving runs, title, format) at the failures.
MECHANISM: tuple[tuple[str, str, str, str], ...] = (
    ("Lambda_N_norm_max_onset", "Lambda_N_norm_max_after_push", "max ‖Λ̃_N‖", "{:.3g}"),
    ("Gamma_N_norm_max_onset", "Gamma_N_norm_max_after_push", "max ‖Γ̃_N‖", "{:.3g}"),
    ("delta_C_peak_onset_N", "delta_C_peak_after_push_N", "δ_C peak [N]", "{:.0f}"),
    ("delta_G_max_onset", "delta_G_max_after_push", "max ‖δ_G‖", "{:.3g}"),
    ("qp_saturation_frac_onset", "qp_saturation_frac_after_push", "QP saturation", "{:.2f}"),
)

Cell = tuple[str, float, float]


def survival_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a survival rate k/n; (nan, nan) for n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def _ok(record: dict[str, Any]) -> bool:
    return record.get("error") is None


def _survived(record: dict[str, Any]) -> bool:
    return not record["fell"] and not record["diverged"]


def group_cells(
    grid: dict[str, Any], records: Sequence[dict[str, Any]]
) -> dict[Cell, list[dict[str, Any]]]:
    """The grid's records by cell (controller, touchdown_velocity, push_N), in grid order."""
    cells: dict[Cell, list[dict[str, Any]]] = {
        (c, float(v), float(f)): []
        for c in grid["controllers"]
        for v in grid["touchdown_velocities"]
        for f in grid["pushes"]
    }
    for r in records:
        key = (r["controller"], float(r["touchdown_velocity"]), float(r["push_N"]))
        if key in cells and int(r["seed"]) < int(grid["seeds"]):
            cells[key].append(r)
    return cells


def cell_summary(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Survival (k, n, rate, interval), errors and the means of one cell's records."""
    ok = [r for r in records if _ok(r)]
    alive = [r for r in ok if _survived(r)]
    fallen = [r for r in ok if not _survived(r)]
    n, k = len(ok), len(alive)
    lo, hi = survival_interval(k, n)
    out: dict[str, Any] = {
        "n": n,
        "survived": k,
        "rate": k / n if n else math.nan,
        "ci": (lo, hi),
        "errors": len(records) - n,
        "diverged": sum(bool(r["diverged"]) for r in ok),
    }
    for key, *_ in TRACKING:
        out[key] = _mean([r.get(key) for r in alive])
    for key, _, _, _ in MECHANISM:
        out[key] = _mean([r.get(key) for r in fallen])
    out["health"] = aggregate_health(ok, steps_key="ticks")
    return out


def _mean(values: Sequence[Any]) -> float:
    xs = [float(v) for v in values if v is not None]
    return float(np.mean(xs)) if xs else math.nan


def limits(
    grid: dict[str, Any], summaries: dict[Cell, dict[str, Any]], threshold: float = LIMIT_SURVIVAL
) -> dict[str, dict[str, list[float | None]]]:
    """Per controller, the limits along each axis (see the module docstring).

    Returns ``{controller: {"touchdown": [largest |v| survived, per push level], "push":
    [largest push survived, per touchdown speed]}}``; None where even the mildest cell fails.
    """
    speeds = sorted((float(v) for v in grid["touchdown_velocities"]), key=abs)
    pushes = sorted(float(f) for f in grid["pushes"])
    out: dict[str, dict[str, list[float | None]]] = {}
    for c in grid["controllers"]:

        def survives(v: float, f: float, c: str = c) -> bool:
            s = summaries[(c, v, f)]
            return bool(s["n"]) and s["rate"] >= threshold

        out[c] = {
            "touchdown": [
                _last_before_failure([abs(v) for v in speeds], [survives(v, f) for v in speeds])
                for f in pushes
            ],
            "push": [
                _last_before_failure(pushes, [survives(v, f) for f in pushes]) for v in speeds
            ],
        }
    return out


def _last_before_failure(values: Sequence[float], ok: Sequence[bool]) -> float | None:
    last = None
    for value, good in zip(values, ok, strict=True):
        if not good:
            break
        last = value
    return last


def claims_across_map(
    grid: dict[str, Any], records: Sequence[dict[str, Any]]
) -> dict[tuple[float, float], list[tuple[int, int]]]:
    """Per (touchdown, push) cell and claim of the paper: (seeds where it holds, seeds tested)."""
    by_seed: dict[tuple[float, float, int], dict[str, dict[str, Any]]] = defaultdict(dict)
    for r in records:
        if _ok(r) and r["controller"] in grid["controllers"]:
            key = (float(r["touchdown_velocity"]), float(r["push_N"]), int(r["seed"]))
            by_seed[key][r["controller"]] = r
    out: dict[tuple[float, float], list[tuple[int, int]]] = {}
    for v in grid["touchdown_velocities"]:
        for f in grid["pushes"]:
            counts = []
            for _, _, check in CLAIMS:
                holds = tested = 0
                for s in range(int(grid["seeds"])):
                    runs = by_seed.get((float(v), float(f), s), {})
                    verdict, _ = check(runs) if runs else (None, "")
                    if verdict is not None:
                        tested += 1
                        holds += bool(verdict)
                counts.append((holds, tested))
            out[(float(v), float(f))] = counts
    return out


def paired_survival(
    grid: dict[str, Any], records: Sequence[dict[str, Any]]
) -> list[tuple[str, str, int, int, float]]:
    """Per controller pair (A, B): episodes only A survived, only B survived, McNemar's p."""
    alive: dict[tuple[str, float, float, int], bool] = {}
    for r in records:
        if _ok(r):
            key = (r["controller"], float(r["touchdown_velocity"]), float(r["push_N"]), r["seed"])
            alive[key] = _survived(r)
    episodes = {k[1:] for k in alive}
    out = []
    controllers = list(grid["controllers"])
    for i, a in enumerate(controllers):
        for b in controllers[i + 1 :]:
            a_only = b_only = 0
            for v, f, seed in episodes:
                ka, kb = (a, v, f, seed), (b, v, f, seed)
                if ka in alive and kb in alive:
                    a_only += alive[ka] and not alive[kb]
                    b_only += alive[kb] and not alive[ka]
            p = math.nan
            if a_only + b_only:
                from scipy.stats import binomtest

                p = float(binomtest(a_only, a_only + b_only, 0.5).pvalue)
            out.append((a, b, a_only, b_only, p))
    return out


def _fmt(value: float | None, fmt: str, scale: float = 1.0) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return fmt.format(scale * value)


def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def markdown(data: dict[str, Any]) -> str:
    """sweep.md for the content of a sweep.json."""
    grid, records = data["grid"], data["records"]
    cells = group_cells(grid, records)
    summaries = {cell: cell_summary(rs) for cell, rs in cells.items()}
    controllers = list(grid["controllers"])
    speeds = [float(v) for v in grid["touchdown_velocities"]]
    pushes = [float(f) for f in grid["pushes"]]
    in_grid = [r for rs in cells.values() for r in rs]
    errors = [r for r in in_grid if not _ok(r)]
    missing = len(controllers) * len(speeds) * len(pushes) * int(grid["seeds"]) - len(in_grid)
    friction = grid["friction_range"]
    lines = [
        "# Robustness sweep",
        "",
        f"{len(controllers)} controllers x {len(speeds)} touchdown speeds x {len(pushes)} push "
        f"magnitudes x {grid['seeds']} seeds = {len(in_grid)} simulations"
        + (f" ({missing} not run yet)" if missing else "")
        + f", {grid['duration']:g} s of marching each. Pushes: horizontal on the chest, "
        f"magnitude push_N x U(0.5, 1), uniform direction, {grid['push_duration']:g} s long, "
        f"every U({grid['push_interval'][0]:g}, {grid['push_interval'][1]:g}) s; mass error "
        f"±{100 * grid['mass_randomization']:g} %; friction "
        + ("nominal 1.0" if friction is None else f"U({friction[0]:g}, {friction[1]:g})")
        + ". Seed k is the same episode in every cell. "
        f"Errors (exceptions inside a simulation): {len(errors)}; diverged simulations: "
        f"{sum(bool(r.get('diverged')) for r in in_grid if _ok(r))}.",
        "",
        f"## Survival (survived/runs, {100 * CONFIDENCE:.0f} % Wilson interval in %)",
        "",
        "| touchdown [m/s] | push [N] | " + " | ".join(c.upper() for c in controllers) + " |",
        "|---|---|" + "---|" * len(controllers),
    ]
    for v in speeds:
        for f in pushes:
            row = []
            for c in controllers:
                s = summaries[(c, v, f)]
                if not s["n"]:
                    row.append("-")
                    continue
                lo, hi = s["ci"]
                row.append(f"{s['survived']}/{s['n']} ({_pct(lo)}-{_pct(hi)})")
            lines.append(f"| {v:g} | {f:g} | " + " | ".join(row) + " |")
    lim = limits(grid, summaries)
    lines += [
        "",
        f"## Limits (survival >= {100 * LIMIT_SURVIVAL:.0f} % in every milder cell)",
        "",
        "Largest touchdown speed |v| [m/s] survived, per push magnitude:",
        "",
        "| push [N] | " + " | ".join(c.upper() for c in controllers) + " |",
        "|---|" + "---|" * len(controllers),
    ]
    order_f = sorted(pushes)
    for i, f in enumerate(order_f):
        row = [
            _fmt(lim[c]["touchdown"][i], "{:g}") if lim[c]["touchdown"][i] is not None else "none"
            for c in controllers
        ]
        lines.append(f"| {f:g} | " + " | ".join(row) + " |")
    lines += [
        "",
        "Largest push [N] survived, per touchdown speed:",
        "",
        "| touchdown [m/s] | " + " | ".join(c.upper() for c in controllers) + " |",
        "|---|" + "---|" * len(controllers),
    ]
    for i, v in enumerate(sorted(speeds, key=abs)):
        row = [
            _fmt(lim[c]["push"][i], "{:g}") if lim[c]["push"][i] is not None else "none"
            for c in controllers
        ]
        lines.append(f"| {v:g} | " + " | ".join(row) + " |")

    lines += ["", "## At the failures", ""]
    lines += [
        f"Over the runs that fell, the largest value (the fraction of ticks for the QP "
        f"saturation) in the {_final_window()} s up to the onset of the fall (the tilt "
        "passing 0.15 rad or the CoM dropping 0.1 m); in brackets the same "
        f"over the {_push_window()} s after each push of the runs that survived the same cells "
        "(- where no run survived a push there).",
        "",
        "| controller | falls | diverged | push to onset [s] | touchdown to onset [s] | "
        + " | ".join(t for _, _, t, _ in MECHANISM)
        + " |",
        "|---|---|---|---|---|" + "---|" * len(MECHANISM),
    ]
    for c in controllers:
        ok = [r for r in in_grid if r["controller"] == c and _ok(r)]
        fallen = [r for r in ok if not _survived(r)]
        failing_cells = {(r["touchdown_velocity"], r["push_N"]) for r in fallen}
        alive_same = [
            r
            for r in ok
            if _survived(r) and (r["touchdown_velocity"], r["push_N"]) in failing_cells
        ]
        row = [
            c.upper(),
            str(len(fallen)),
            str(sum(bool(r["diverged"]) for r in fallen)),
            _fmt(_median([r.get("time_since_push_s") for r in fallen]), "{:.2f}"),
            _fmt(_median([r.get("time_since_touchdown_s") for r in fallen]), "{:.2f}"),
        ]
        for key_f, key_s, _, fmt in MECHANISM:
            a = _median([r.get(key_f) for r in fallen])
            b = _median([r.get(key_s) for r in alive_same])
            row.append(f"{_fmt(a, fmt)} ({_fmt(b, fmt)})")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("All columns: medians over the runs (a few violent falls dominate the means).")

    def cell_table(title: str, cell: Callable[[str, float, float], str]) -> list[str]:
        """`cell(controller, touchdown, push)` per cell (rows) and controller (columns)."""
        table = [
            f"### {title}",
            "",
            "| touchdown [m/s] | push [N] | " + " | ".join(c.upper() for c in controllers) + " |",
            "|---|---|" + "---|" * len(controllers),
        ]
        for v in speeds:
            for f in pushes:
                row = [cell(c, v, f) for c in controllers]
                table.append(f"| {v:g} | {f:g} | " + " | ".join(row) + " |")
        return [*table, ""]

    lines += ["", "## Means over the runs that survived", ""]
    for key, title, scale, fmt in TRACKING:

        def mean(
            c: str, v: float, f: float, key: str = key, fmt: str = fmt, scale: float = scale
        ) -> str:
            return _fmt(summaries[(c, v, f)][key], fmt, scale)

        lines += cell_table(title, mean)

    lines += [
        "## Controller health",
        "",
        "Over all the runs of a cell (survived or not): the tick-weighted mean fraction of "
        "ticks with a clipped torque, the largest torque over its limit, the smallest "
        "σ_min(Ĵ_T), the mean QP iterations per tick, the largest KKT residual of the contact "
        "QP (scaled units) and the QP fallbacks; - where the records predate the metric.",
        "",
    ]
    for key, _, _, title, fmt in HEALTH_COLUMNS:

        def health(c: str, v: float, f: float, key: str = key, fmt: str = fmt) -> str:
            x = summaries[(c, v, f)]["health"][key]
            return "-" if x is None else fmt.format(x)

        lines += cell_table(title, health)

    lines += [
        "## Paired survival",
        "",
        "Seed k is the same episode for every controller, so each (touchdown, push, seed) is a "
        "paired trial. A > B: episodes A survived and B fell; p: exact two-sided McNemar test "
        "(binomial on the discordant episodes).",
        "",
        "| A | B | A > B | B > A | p |",
        "|---|---|---|---|---|",
    ]
    for c_a, c_b, a_only, b_only, p in paired_survival(grid, in_grid):
        lines.append(
            f"| {c_a.upper()} | {c_b.upper()} | {a_only} | {b_only} | {_fmt(p, '{:.2g}')} |"
        )
    lines.append("")
    claims = claims_across_map(grid, in_grid)
    lines += [
        "## The paper's claims across the map",
        "",
        "Seeds on which the claim holds / seeds on which every controller it compares survived.",
        "",
        "| touchdown [m/s] | push [N] | " + " | ".join(f"{w}" for w, _, _ in CLAIMS) + " |",
        "|---|---|" + "---|" * len(CLAIMS),
    ]
    for v in speeds:
        for f in pushes:
            row = [f"{h}/{n}" if n else "n/a" for h, n in claims[(v, f)]]
            lines.append(f"| {v:g} | {f:g} | " + " | ".join(row) + " |")
    lines += ["", "Claims:", ""]
    lines += [f"- {w}: {text}" for w, text, _ in CLAIMS]
    if errors:
        lines += ["", "## Errors", ""]
        for r in errors:
            lines.append(
                f"- {r['controller']} {r['touchdown_velocity']:g} m/s {r['push_N']:g} N seed "
                f"{r['seed']}: {r['error']}"
            )
    lines.append("")
    return "\n".join(lines)


def _final_window() -> str:
    return f"{ONSET_WINDOW:g}"


def _push_window() -> str:
    return f"{PUSH_WINDOW:g}"


def _median(values: Sequence[Any]) -> float:
    xs = [float(v) for v in values if v is not None]
    return float(np.median(xs)) if xs else math.nan


# --------------------------------------------------------------------------------------------
# Figures (the plots extra)
# --------------------------------------------------------------------------------------------

_COLORS = {"kdc": "tab:orange", "idc": "tab:green", "osc": "tab:purple", "osc_full": "tab:blue"}


def write_figures(data: dict[str, Any], out_dir: Path) -> list[Path]:
    """survival.png and limits.png; needs matplotlib (the ``plots`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid, records = data["grid"], data["records"]
    cells = group_cells(grid, records)
    summaries = {cell: cell_summary(rs) for cell, rs in cells.items()}
    controllers = list(grid["controllers"])
    speeds = sorted((float(v) for v in grid["touchdown_velocities"]), key=abs)
    pushes = sorted(float(f) for f in grid["pushes"])
    out_dir = Path(out_dir)
    paths = []

    n = len(controllers)
    fig, axes = plt.subplots(
        1, n, figsize=(2.6 * n + 1.2, 0.5 * len(speeds) + 2.0), squeeze=False, sharey=True
    )
    image = None
    for ax, c in zip(axes[0], controllers, strict=True):
        rate = np.array([[summaries[(c, v, f)]["rate"] for f in pushes] for v in speeds])
        image = ax.imshow(rate, cmap="RdYlGn", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
        for i, v in enumerate(speeds):
            for j, f in enumerate(pushes):
                s = summaries[(c, v, f)]
                text = f"{s['survived']}/{s['n']}" if s["n"] else "-"
                ax.text(j, i, text, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(pushes)), [f"{f:g}" for f in pushes])
        ax.set_yticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_xlabel("push [N]")
        ax.set_title(c.upper())
    axes[0][0].set_ylabel("touchdown velocity [m/s]")
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), label="survival", shrink=0.9)
    fig.suptitle("Survival per cell (survived/runs)")
    path = out_dir / "survival.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(path)

    lim = limits(grid, summaries)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for i, c in enumerate(controllers):
        offset = (i - (n - 1) / 2) * 0.015
        color = _COLORS.get(c)
        y1 = [np.nan if x is None else x + offset for x in lim[c]["touchdown"]]
        ax1.plot(pushes, y1, "o-", color=color, label=c.upper())
        scale = max(pushes) if max(pushes) > 0 else 1.0
        y2 = [np.nan if x is None else x + offset * scale for x in lim[c]["push"]]
        ax2.plot([abs(v) for v in speeds], y2, "o-", color=color, label=c.upper())
    ax1.set_xlabel("push [N]")
    ax1.set_ylabel("largest touchdown speed |v| survived [m/s]")
    ax1.set_ylim(0.0, max(abs(v) for v in speeds) * 1.1)
    ax2.set_xlabel("touchdown speed |v| [m/s]")
    ax2.set_ylabel("largest push survived [N]")
    ax2.set_ylim(-0.05 * max(max(pushes), 1.0), max(max(pushes), 1.0) * 1.1)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"Limits: survival >= {100 * LIMIT_SURVIVAL:.0f} % in every milder cell "
        "(missing point: not even the mildest)"
    )
    fig.tight_layout()
    path = out_dir / "limits.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def write_report(data: dict[str, Any], out_dir: Path) -> list[Path]:
    """DIR/sweep.md, and the figures when matplotlib is installed; returns the paths written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "sweep.md"
    path.write_text(markdown(data))
    paths = [path]
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:  # matplotlib is the "plots" extra
        import sys

        print(f"figures skipped: {exc} (pip install 'etsc-gym[plots]')", file=sys.stderr)
        return paths
    return paths + write_figures(data, out_dir)
