"""The scorecard of a protocol split: per-agent scores, paired comparisons, seed groups.

:func:`build_scorecard` turns the records of :func:`etsc_gym.benchmark.runner.run_agents`
into one JSON object; :func:`write_scorecard` writes it as ``scorecard.json``,
``scorecard.md`` and three figures. Everything is a function of the records (bootstraps use a
fixed seed), so the same records give a byte-identical scorecard.

Per agent: falls and the fall rate with its Wilson 95 % interval; the fall rate per impulse
(the survival curve), per direction and per gait phase; the critical impulse J50 [N s] at
which half the episodes fall (:func:`critical_impulse`), pooled and per direction; the means
of the CoM error, foot slip, null-space error and torque (95 % bootstrap intervals); QP
failures; the controller's health over its episodes (``health``:
:func:`etsc_gym.sim.health.aggregate_health`, the aggregation ``etsc-gym evaluate`` uses:
tick-weighted mean saturation, max torque over the limit, min σ_min(Ĵ_T), mean QP iterations
per step, max KKT residual, total QP fallbacks; a key is None when the records predate it).
Against a reference agent, on the same episodes: the difference in fall rate with
a paired bootstrap interval, the exact McNemar test on the discordant episodes
(``binomtest(b, b + c, 1/2)``) and paired bootstrap intervals of the metric differences; and
``com_error_rms_common_m``, the CoM error compared like for like: an episode's CoM error is
its RMS up to its end, so an agent that survives a push the reference falls on adds the
high-error steps the reference never has. This dict holds, over the episodes neither agent
fell on, ``episodes`` (their count), ``agent`` and ``reference`` (the mean per-episode
``com_error_rms_m`` [m] of each), ``diff`` (the mean paired difference, agent minus reference
[m]) and ``diff_ci`` (its paired bootstrap 95 % interval); None values (``episodes`` 0) when
there is no such episode. For
agents trained with several seeds (names ``<stem>_seed<N>``): the interquartile mean over
(seed, cell) of the per-cell survival rate and the probability of improvement over the
reference (Agarwal et al. 2021: the mean over cells of the Mann-Whitney U / (m n)), each with
a stratified bootstrap interval (seeds resampled within each cell).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats
from scipy.optimize import isotonic_regression

from etsc_gym.benchmark.agents import seed_groups
from etsc_gym.benchmark.protocol import Protocol
from etsc_gym.model.described import PAPER_ROBOT
from etsc_gym.reports import write_report_files
from etsc_gym.sim.health import HEALTH_COLUMNS, aggregate_health

__all__ = [
    "METRICS",
    "build_scorecard",
    "critical_impulse",
    "markdown",
    "probability_of_improvement",
    "wilson",
    "write_scorecard",
]

#: Mean metrics of the scorecard: (record key, title, display multiplier, unit).
METRICS: tuple[tuple[str, str, float, str], ...] = (
    ("com_error_rms_m", "CoM error RMS", 1e3, "mm"),
    ("foot_slip_max_m", "foot slip max", 1e3, "mm"),
    ("null_error_rms", "null error RMS", 1.0, "1/s"),
    ("torque_rms_Nm", "torque RMS", 1.0, "N m"),
)
N_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def wilson(k: int, n: int) -> list[float]:
    """The Wilson 95 % interval of a proportion k / n ([0, 1] for n = 0)."""
    if n == 0:
        return [0.0, 1.0]
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return [float(ci.low), float(ci.high)]


def _bootstrap_mean(x: np.ndarray) -> list[float]:
    """95 % percentile bootstrap interval of the mean (fixed seed; [x, x] if constant)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2 or np.all(x == x[0]):
        v = float(x.mean()) if x.size else float("nan")
        return [v, v]
    res = stats.bootstrap(
        (x,),
        np.mean,
        n_resamples=N_RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(BOOTSTRAP_SEED),
    )
    return [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def critical_impulse(impulses: list[float], falls: list[int], n: list[int]) -> dict[str, Any]:
    """J50 [N s]: where the fall rate, made non-decreasing in the impulse, crosses 1/2.

    The per-level fall rates are fitted by an isotonic (non-decreasing) regression weighted by
    the episodes per level, then interpolated linearly. Censored when the fitted rate is >= 1/2
    at the lowest level (``value`` = None, ``censored`` = "below") or < 1/2 at the highest
    ("above").
    """
    j = np.asarray(impulses, dtype=float)
    w = np.asarray(n, dtype=float)
    keep = w > 0
    if not keep.any():
        return {"value": None, "censored": "no episodes"}
    j, w = j[keep], w[keep]
    p = np.asarray(falls, dtype=float)[keep] / w
    fit = isotonic_regression(p, weights=w, increasing=True).x
    if fit[0] >= 0.5:
        return {"value": None, "censored": "below"}
    if fit[-1] < 0.5:
        return {"value": None, "censored": "above"}
    i = int(np.argmax(fit >= 0.5))
    j50 = j[i - 1] + (0.5 - fit[i - 1]) * (j[i] - j[i - 1]) / (fit[i] - fit[i - 1])
    return {"value": float(j50), "censored": None}


def _rates(records: list[dict[str, Any]], key: str, levels: list[Any]) -> list[dict[str, Any]]:
    out = []
    for level in levels:
        sel = [r for r in records if r[key] == level]
        k = sum(bool(r["fell"]) for r in sel)
        out.append(
            {
                key: level,
                "episodes": len(sel),
                "falls": k,
                "fall_rate": k / len(sel) if sel else None,
                "fall_rate_ci": wilson(k, len(sel)),
            }
        )
    return out


def agent_scores(protocol: Protocol, records: list[dict[str, Any]]) -> dict[str, Any]:
    """One agent's scores (module docs) from its records."""
    ok = [r for r in records if "error" not in r]
    n = len(ok)
    falls = sum(bool(r["fell"]) for r in ok)
    impulses = list(protocol.impulses_Ns)
    by_impulse = _rates(ok, "impulse_Ns", impulses)
    by_direction = _rates(ok, "direction_deg", list(protocol.direction_degs))
    by_phase = _rates(ok, "phase", list(protocol.phases))

    def j50(sel: list[dict[str, Any]]) -> dict[str, Any]:
        rows = _rates(sel, "impulse_Ns", impulses)
        return critical_impulse(impulses, [r["falls"] for r in rows], [r["episodes"] for r in rows])

    pooled = j50(ok)
    card: dict[str, Any] = {
        "episodes": n,
        "errors": len(records) - n,
        "falls": falls,
        "fall_rate": falls / n if n else None,
        "fall_rate_ci": wilson(falls, n),
        "diverged": sum(bool(r["diverged"]) for r in ok),
        "critical_impulse_Ns": pooled["value"],
        "critical_impulse_censored": pooled["censored"],
        "critical_impulse_by_direction_Ns": {
            f"{d:g}": j50([r for r in ok if r["direction_deg"] == d])
            for d in protocol.direction_degs
        },
        "by_impulse": by_impulse,
        "by_direction": by_direction,
        "by_phase": by_phase,
        "qp_failures": int(sum(int(r["qp_failures"]) for r in ok)),
        "episodes_with_qp_failures": int(sum(int(r["qp_failures"]) > 0 for r in ok)),
        "health": aggregate_health(ok),
    }
    for key, *_ in METRICS:
        x = np.array([float(r[key]) for r in ok])
        card[key] = float(x.mean()) if n else None
        card[f"{key}_ci"] = _bootstrap_mean(x) if n else None
    return card


def paired_scores(
    mine: list[dict[str, Any]], reference: list[dict[str, Any]], reference_name: str
) -> dict[str, Any]:
    """An agent against the reference on the episodes both ran without error (module docs)."""
    ref = {int(r["index"]): r for r in reference if "error" not in r}
    pairs = [(r, ref[int(r["index"])]) for r in mine if "error" not in r and int(r["index"]) in ref]
    a = np.array([bool(x["fell"]) for x, _ in pairs], dtype=float)
    b = np.array([bool(y["fell"]) for _, y in pairs], dtype=float)
    only_mine = int(np.sum((a == 1) & (b == 0)))
    only_ref = int(np.sum((a == 0) & (b == 1)))
    discordant = only_mine + only_ref
    p = 1.0 if discordant == 0 else float(stats.binomtest(only_mine, discordant, 0.5).pvalue)
    out: dict[str, Any] = {
        "reference": reference_name,
        "episodes": len(pairs),
        "falls_diff": float((a - b).mean()) if pairs else None,
        "falls_diff_ci": _bootstrap_mean(a - b) if pairs else None,
        "only_agent_fell": only_mine,
        "only_reference_fell": only_ref,
        "mcnemar_p": p,
    }
    for key, *_ in METRICS:
        d = np.array([float(x[key]) - float(y[key]) for x, y in pairs])
        out[f"{key}_diff"] = float(d.mean()) if pairs else None
        out[f"{key}_diff_ci"] = _bootstrap_mean(d) if pairs else None
    out["com_error_rms_common_m"] = _common_com_error(pairs)
    return out


def _common_com_error(pairs: list[tuple[dict[str, Any], dict[str, Any]]]) -> dict[str, Any]:
    """``com_error_rms_common_m`` (module docs): the CoM error on the episodes both survived."""
    both_up = [(x, y) for x, y in pairs if not x["fell"] and not y["fell"]]
    if not both_up:
        return {"episodes": 0, "agent": None, "reference": None, "diff": None, "diff_ci": None}
    mine = np.array([float(x["com_error_rms_m"]) for x, _ in both_up])
    ref = np.array([float(y["com_error_rms_m"]) for _, y in both_up])
    d = mine - ref
    return {
        "episodes": len(both_up),
        "agent": float(mine.mean()),
        "reference": float(ref.mean()),
        "diff": float(d.mean()),
        "diff_ci": _bootstrap_mean(d),
    }


def _cell_survival(records: list[dict[str, Any]], n_cells: int) -> np.ndarray:
    """(n_cells,) survival rate per grid cell (NaN for a cell without episodes)."""
    up = np.zeros(n_cells)
    n = np.zeros(n_cells)
    for r in records:
        if "error" in r:
            continue
        n[int(r["cell"])] += 1
        up[int(r["cell"])] += 0 if r["fell"] else 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, up / np.maximum(n, 1), np.nan)


def _prob_improvement(xs: list[np.ndarray], ys: list[np.ndarray]) -> float:
    """Mean over tasks of P(X > Y) + P(X = Y) / 2 (Mann-Whitney U / (m n))."""
    values = []
    for x, y in zip(xs, ys, strict=True):
        u = stats.mannwhitneyu(x, y, alternative="two-sided").statistic
        values.append(float(u) / (x.size * y.size))
    return float(np.mean(values))


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
) -> tuple[float, list[float]]:
    """P(X > Y) of Agarwal et al. 2021 with its stratified bootstrap 95 % interval.

    ``x`` (m, tasks) and ``y`` (k, tasks) are the scores of m runs of one algorithm and k of
    another on the same tasks (here: a grid cell's survival rate). The point estimate is the
    mean over tasks of P(X_t > Y_t) + P(X_t = Y_t) / 2, the Mann-Whitney U statistic of the
    task's m and k scores divided by m k. The interval is scipy's percentile bootstrap with
    the runs resampled within each task (stratified), both sides independently; a side with
    one run is held fixed (resampling one run gives it back). ([p, p] without tasks, or with
    one run on both sides.)
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or 0 in x.shape[:1] + y.shape[:1]:
        raise ValueError(
            f"x and y must be (runs, tasks) arrays with the same tasks and >= 1 run, got "
            f"{x.shape} and {y.shape}"
        )
    n_tasks = x.shape[1]
    if n_tasks == 0:
        return float("nan"), [float("nan"), float("nan")]
    xs = [x[:, t] for t in range(n_tasks)]
    ys = [y[:, t] for t in range(n_tasks)]
    point = _prob_improvement(xs, ys)
    m, k = x.shape[0], y.shape[0]
    free_x, free_y = m > 1, k > 1

    def poi(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        it = iter(samples)
        a = np.stack([next(it) for _ in range(n_tasks)], axis=-2) if free_x else np.stack(xs)
        b = np.stack([next(it) for _ in range(n_tasks)], axis=-2) if free_y else np.stack(ys)
        if a.ndim < b.ndim:
            a = np.broadcast_to(a, (*b.shape[:-2], *a.shape))
        if b.ndim < a.ndim:
            b = np.broadcast_to(b, (*a.shape[:-2], *b.shape))
        gt = (a[..., :, None] > b[..., None, :]).sum(axis=(-1, -2))
        eq = (a[..., :, None] == b[..., None, :]).sum(axis=(-1, -2))
        return np.asarray(((gt + 0.5 * eq) / (m * k)).mean(axis=-1))

    data = (*(xs if free_x else ()), *(ys if free_y else ()))
    if not data:
        return point, [point, point]
    res = stats.bootstrap(
        data,
        poi,
        n_resamples=n_resamples,
        method="percentile",
        random_state=np.random.default_rng(seed),
        vectorized=True,
    )
    return point, [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def group_scores(
    members: dict[str, list[dict[str, Any]]],
    reference: dict[str, list[dict[str, Any]]],
    reference_name: str | None,
    n_cells: int,
) -> dict[str, Any]:
    """IQM of the per-cell survival over seeds x cells and P(improvement) (module docs)."""
    scores = np.array([_cell_survival(r, n_cells) for r in members.values()])  # (m, cells)
    tasks = [c for c in range(n_cells) if np.isfinite(scores[:, c]).all()]
    cols = tuple(scores[:, c] for c in tasks)
    rng = np.random.default_rng(BOOTSTRAP_SEED)

    def iqm(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.asarray(stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis))

    point = float(iqm(*cols))
    ci: list[float] = [point, point]
    if len(members) > 1 and cols:
        res = stats.bootstrap(
            cols,
            iqm,
            n_resamples=N_RESAMPLES,
            method="percentile",
            random_state=rng,
            vectorized=True,
        )
        ci = [float(res.confidence_interval.low), float(res.confidence_interval.high)]
    out: dict[str, Any] = {
        "seeds": list(members),
        "tasks": len(tasks),
        "iqm_survival": point,
        "iqm_survival_ci": ci,
        "fall_rate_per_seed": {
            name: float(np.mean([bool(r["fell"]) for r in recs if "error" not in r]))
            for name, recs in members.items()
        },
    }
    if reference_name is not None:
        ref = np.array([_cell_survival(r, n_cells) for r in reference.values()])
        tasks = [c for c in tasks if np.isfinite(ref[:, c]).all()]
        point_p, ci_p = probability_of_improvement(scores[:, tasks], ref[:, tasks])
        out.update(
            reference=reference_name,
            prob_improvement=point_p,
            prob_improvement_ci=ci_p,
            prob_improvement_tasks=len(tasks),
        )
    return out


def build_scorecard(
    protocol: Protocol,
    split: str,
    records: dict[str, list[dict[str, Any]]],
    reference: str | None = None,
    agent_specs: dict[str, Any] | None = None,
    limit: int | None = None,
) -> dict[str, Any]:
    """The scorecard of the records (module docs); ``limit`` marks it partial."""
    from etsc_gym import __version__

    total = protocol.n_episodes(split)
    scored = max((len(r) for r in records.values()), default=0)
    card: dict[str, Any] = {
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        "package_version": __version__,
        "split": split,
        "episodes": scored,
        "episodes_in_split": total,
        "partial": scored < total,
        "limit": limit,
        "protocol_definition": protocol.to_json(),
        "reference": reference,
        "agent_specs": agent_specs or {},
        "agents": {name: agent_scores(protocol, recs) for name, recs in records.items()},
        "paired": {},
        "groups": {},
    }
    if reference is not None:
        card["paired"] = {
            name: paired_scores(recs, records[reference], reference)
            for name, recs in records.items()
            if name != reference
        }
    for stem, names in seed_groups(list(records)).items():
        ref = {reference: records[reference]} if reference is not None else {}
        card["groups"][stem] = group_scores(
            {n: records[n] for n in names}, ref, reference, protocol.n_cells
        )
    return card


# --------------------------------------------------------------------------------------------
# Markdown and figures
# --------------------------------------------------------------------------------------------
def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _ci(ci: list[float] | None, mult: float = 1.0, digits: int = 1) -> str:
    if ci is None:
        return "-"
    return f"[{mult * ci[0]:.{digits}f}, {mult * ci[1]:.{digits}f}]"


def _j50(value: float | None, censored: str | None, protocol: dict[str, Any]) -> str:
    if value is not None:
        return f"{value:.1f}"
    levels = protocol["impulses_Ns"]
    return {"below": f"< {levels[0]:g}", "above": f"> {levels[-1]:g}"}.get(str(censored), "-")


def _health_lines(card: dict[str, Any]) -> list[str]:
    """The controller-health table (none for a scorecard written before it existed)."""
    rows = [(name, a["health"]) for name, a in card["agents"].items() if "health" in a]
    if not rows:
        return []
    lines = [
        "",
        "Controller health over the episodes (saturated ticks: tick-weighted mean fraction; "
        "QP iterations: mean per step; KKT residual in the QP's scaled units; - where the "
        "records predate the metric):",
        "",
        "| agent | " + " | ".join(c[3] for c in HEALTH_COLUMNS) + " |",
        "|---|" + "---|" * len(HEALTH_COLUMNS),
    ]
    for name, health in rows:
        cells = [
            "-" if health.get(key) is None else fmt.format(health[key])
            for key, _, _, _, fmt in HEALTH_COLUMNS
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _common_cell(paired: dict[str, Any]) -> str:
    """The paired table's like-for-like CoM cell (- for a card that predates it or has none)."""
    common = paired.get("com_error_rms_common_m")
    if common is None:
        return "-"
    if common["diff"] is None:
        return f"- ({common['episodes']})"
    return f"{1e3 * common['diff']:+.2f} {_ci(common['diff_ci'], 1e3, 2)} ({common['episodes']})"


def markdown(card: dict[str, Any]) -> str:
    """The scorecard as Markdown tables."""
    proto = card["protocol_definition"]
    partial = " **(partial: --limit)**" if card["partial"] else ""
    named = proto.get("robot", PAPER_ROBOT)
    robot = "" if named == PAPER_ROBOT else f"robot `{named}`; "
    lines = [
        f"# Scorecard: protocol `{card['protocol']}` v{card['protocol_version']}, split "
        f"`{card['split']}`{partial}",
        "",
        f"etsc-gym {card['package_version']}; {robot}{card['episodes']} of "
        f"{card['episodes_in_split']} episodes per agent. Fall rates in % with Wilson 95 % "
        "intervals; J50: the impulse at which half the episodes fall; metric means with 95 % "
        "bootstrap intervals.",
        "",
        "| agent | falls | fall rate [%] | J50 [N s] | CoM RMS [mm] | slip max [mm] | "
        "null RMS [1/s] | torque RMS [N m] | QP failures | errors |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, a in card["agents"].items():
        lines.append(
            f"| {name} | {a['falls']}/{a['episodes']} | {_pct(a['fall_rate'])} "
            f"{_ci(a['fall_rate_ci'], 100)} | "
            f"{_j50(a['critical_impulse_Ns'], a['critical_impulse_censored'], proto)} | "
            f"{1e3 * a['com_error_rms_m']:.2f} | {1e3 * a['foot_slip_max_m']:.2f} | "
            f"{a['null_error_rms']:.3f} | {a['torque_rms_Nm']:.1f} | {a['qp_failures']} | "
            f"{a['errors']} |"
        )
    lines += _health_lines(card)
    agents = card["agents"]

    def agent_table(
        caption: str, columns: list[str], cells: Callable[[dict[str, Any]], list[str]]
    ) -> list[str]:
        """A row per agent: `cells(agent)`, under the column headers `columns`."""
        table = ["", caption, "", "| agent | " + " | ".join(columns) + " |"]
        table.append("|---|" + "---|" * len(columns))
        table += [f"| {name} | " + " | ".join(cells(a)) + " |" for name, a in agents.items()]
        return table

    lines += agent_table(
        "Fall rate [%] per push impulse (the survival curve):",
        [f"{j:g} N s" for j in proto["impulses_Ns"]],
        lambda a: [_pct(r["fall_rate"]) for r in a["by_impulse"]],
    )
    lines += agent_table(
        "Fall rate [%] per gait phase at the push onset:",
        [p.replace("_", " ") for p in proto["phases"]],
        lambda a: [_pct(r["fall_rate"]) for r in a["by_phase"]],
    )
    lines += agent_table(
        "J50 [N s] per push direction (0 deg: forward, 90 deg: to the robot's left):",
        [f"{d:g}°" for d in proto["directions_deg"]],
        lambda a: [
            _j50(v["value"], v["censored"], proto)
            for v in a["critical_impulse_by_direction_Ns"].values()
        ],
    )
    if card["paired"]:
        lines += [
            "",
            f"Against the reference `{card['reference']}` on the same episodes (agent minus "
            "reference; paired bootstrap 95 % intervals; McNemar exact p on the falls):",
            "",
            "| agent | fall rate diff [pp] | only agent / only ref. fell | McNemar p | "
            "CoM RMS diff [mm] | CoM RMS diff, both up [mm] (episodes) | slip diff [mm] | "
            "torque diff [N m] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, p in card["paired"].items():
            lines.append(
                f"| {name} | {100 * p['falls_diff']:+.1f} {_ci(p['falls_diff_ci'], 100)} | "
                f"{p['only_agent_fell']} / {p['only_reference_fell']} | {p['mcnemar_p']:.3g} | "
                f"{1e3 * p['com_error_rms_m_diff']:+.2f} "
                f"{_ci(p['com_error_rms_m_diff_ci'], 1e3, 2)} | {_common_cell(p)} | "
                f"{1e3 * p['foot_slip_max_m_diff']:+.2f} "
                f"{_ci(p['foot_slip_max_m_diff_ci'], 1e3, 2)} | "
                f"{p['torque_rms_Nm_diff']:+.2f} {_ci(p['torque_rms_Nm_diff_ci'], 1.0, 2)} |"
            )
        lines += [
            "",
            "CoM RMS diff, both up: on the episodes neither the agent nor the reference fell on "
            "(an episode's CoM error is its RMS up to its end, so surviving a push the reference "
            "falls on adds error the reference never has).",
        ]
    if card["groups"]:
        lines += [
            "",
            "Agents trained with several seeds: IQM over (seed, grid cell) of the cell's "
            "survival rate, and the probability of improvement over the reference, with "
            "stratified bootstrap 95 % intervals:",
            "",
            "| agent | seeds | IQM survival | P(improvement) |",
            "|---|---|---|---|",
        ]
        for stem, g in card["groups"].items():
            poi = "-"
            if "prob_improvement" in g:
                poi = f"{g['prob_improvement']:.3f} {_ci(g['prob_improvement_ci'], 1.0, 3)}"
            lines.append(
                f"| {stem} | {len(g['seeds'])} | {g['iqm_survival']:.3f} "
                f"{_ci(g['iqm_survival_ci'], 1.0, 3)} | {poi} |"
            )
    return "\n".join(lines) + "\n"


def plot_scorecard(card: dict[str, Any], out: Path) -> list[Path]:
    """survival.png (fall rate vs impulse), directions.png (polar J50), phases.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    proto = card["protocol_definition"]
    agents = card["agents"]
    title = f"{card['protocol']} v{card['protocol_version']}, {card['split']}"
    paths = []

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, a in agents.items():
        x = [r["impulse_Ns"] for r in a["by_impulse"]]
        y = [100 * (r["fall_rate"] or 0.0) for r in a["by_impulse"]]
        lo = [100 * r["fall_rate_ci"][0] for r in a["by_impulse"]]
        hi = [100 * r["fall_rate_ci"][1] for r in a["by_impulse"]]
        ax.errorbar(
            x, y, yerr=[np.subtract(y, lo), np.subtract(hi, y)], marker="o", capsize=3, label=name
        )
    ax.set_xlabel("push impulse [N s]")
    ax.set_ylabel("fall rate [%] (Wilson 95 %)")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "survival.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    dirs = np.radians(proto["directions_deg"])
    top = proto["impulses_Ns"][-1]
    for name, a in agents.items():
        v = [
            d["value"]
            if d["value"] is not None
            else (proto["impulses_Ns"][0] if d["censored"] == "below" else top)
            for d in a["critical_impulse_by_direction_Ns"].values()
        ]
        ax.plot(np.append(dirs, dirs[0]), np.append(v, v[0]), marker="o", label=name)
    ax.set_title(f"J50 [N s] per push direction (0°: forward)\n{title}", fontsize=9)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.15, -0.15), ncol=2)
    fig.tight_layout()
    paths.append(out / "directions.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    phases = list(proto["phases"])
    width = 0.8 / max(len(agents), 1)
    for i, (name, a) in enumerate(agents.items()):
        y = [100 * (r["fall_rate"] or 0.0) for r in a["by_phase"]]
        ax.bar(np.arange(len(phases)) + i * width, y, width, label=name)
    ax.set_xticks(np.arange(len(phases)) + 0.4 - width / 2, [p.replace("_", " ") for p in phases])
    ax.set_ylabel("fall rate [%]")
    ax.set_title(f"fall rate per gait phase at the push onset, {title}", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(out / "phases.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_scorecard(card: dict[str, Any], out: Path) -> list[Path]:
    """scorecard.json, scorecard.md and the figures (without matplotlib: no figures)."""
    return write_report_files(
        out, "scorecard", card, markdown(card), lambda: plot_scorecard(card, out)
    )
