"""The analytic front: falls against CoM error of a controller's presets tuned per CoM limit.

``etsc-gym tune --max-com-ratio R1 R2 ...`` registers one preset per CoM limit R,
``<controller>_tuned_c<100 R>`` (:func:`etsc_gym.benchmark.tune.preset_name`). The front
scores the nominal agent (the controller at its nominal gains) and every such preset on a
protocol split (push-v1's 320 test episodes by default) with the benchmark runner
(:func:`etsc_gym.benchmark.runner.run_agents`, resumable into its episodes directory), builds
their scorecard with the nominal agent as the reference
(:func:`etsc_gym.benchmark.scorecard.build_scorecard`) and reduces it to one point per agent
(:func:`build_front`): its CoM limit and gains, falls, fall rate with its Wilson 95 % interval,
mean CoM error RMS with its bootstrap interval, the paired fall-rate difference against the
nominal agent with its paired bootstrap interval (and McNemar's p), the paired CoM error
differences, and the validation score of its search. A point is *non-dominated* when no other
falls no more often and tracks the CoM no worse on average, one of the two strictly.
:func:`write_front` writes ``front.json``, ``front.md``, ``front.png`` (falls against CoM error,
the nominal marked; matplotlib, the ``plots`` extra) and the full ``scorecard.json`` /
``scorecard.md`` beside them.

A preset runs as its constant gains action (``AnalyticAgent(controller, "gains", action)``,
bitwise the same episodes as ``--agent <preset>``: docs/benchmark.md), so its identity in the
episodes directory is its gains: a preset re-tuned under the same name cannot reuse the old
preset's episodes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from etsc_gym.benchmark.tune import preset_name
from etsc_gym.control.config import CONTROLLERS, Gains
from etsc_gym.control.presets import PRESET_DIR, GainPreset, load_preset, preset_names
from etsc_gym.envs.march.spaces import GAIN_NAMES
from etsc_gym.model.described import PAPER_ROBOT
from etsc_gym.reports import errorbar_point, save_figure

__all__ = [
    "FrontSettings",
    "build_front",
    "dominates",
    "front_agents",
    "limit_presets",
    "markdown_front",
    "plot_front",
    "preset_limit",
    "run_front",
    "write_front",
]


def preset_limit(name: str, controller: str, robot: str = PAPER_ROBOT) -> float | None:
    """The CoM limit N / 100 of a preset name ``<controller>_tuned_c<N>`` (None for another).

    For another robot than the paper's the name is ``<robot>_<controller>_tuned_c<N>``
    (:func:`etsc_gym.benchmark.tune.preset_name`).
    """
    stem = preset_name(controller, robot=robot)
    m = re.fullmatch(rf"{re.escape(stem)}_c(\d+)", name)
    return None if m is None else int(m.group(1)) / 100.0


def limit_presets(
    controller: str, directory: Path = PRESET_DIR, robot: str = PAPER_ROBOT
) -> dict[str, float]:
    """The presets ``<controller>_tuned_c<N>`` of ``directory``: name -> CoM limit N / 100.

    Those of ``robot`` (:func:`preset_limit`), sorted by the limit.
    """
    found = {}
    for name in preset_names(directory):
        limit = preset_limit(name, controller, robot)
        if limit is not None:
            found[name] = limit
    return dict(sorted(found.items(), key=lambda kv: (kv[1], kv[0])))


@dataclass(frozen=True)
class FrontSettings:
    """What the front scores; validated on construction.

    Attributes:
        controller: the controller (a name of ``CONTROLLERS``); its nominal agent is the
            reference, and its ``<controller>_tuned_c<N>`` presets are the points.
        protocol: the protocol (a registered name).
        split: the split scored ("test": the front is a report).
        limit: score only the first N episodes of the split (None: all).
        directory: where the presets are (default: the registered ones).
    """

    controller: str
    protocol: str = "push-v1"
    split: str = "test"
    limit: int | None = None
    directory: Path = PRESET_DIR

    def __post_init__(self) -> None:
        from etsc_gym.benchmark.protocol import SPLITS, get_protocol

        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"FrontSettings.controller must be one of {CONTROLLERS}, got {self.controller!r}"
            )
        get_protocol(self.protocol)  # ValueError naming the registered protocols
        if self.split not in SPLITS:
            raise ValueError(f"FrontSettings.split must be one of {SPLITS}, got {self.split!r}")
        lim = self.limit
        if lim is not None and (isinstance(lim, bool) or not isinstance(lim, int) or lim < 1):
            raise ValueError(f"FrontSettings.limit must be None or an int >= 1, got {lim!r}")
        object.__setattr__(self, "directory", Path(self.directory))
        robot = get_protocol(self.protocol).robot
        if not limit_presets(self.controller, self.directory, robot):
            stem = preset_name(self.controller, robot=robot)
            raise ValueError(
                f"no {stem}_c<N> preset in {self.directory} (registered: "
                f"{list(preset_names(self.directory))}); make them with etsc-gym tune "
                f"--controller {self.controller} --protocol {self.protocol} --max-com-ratio "
                "R1 R2 ... --install"
            )

    def presets(self) -> dict[str, GainPreset]:
        """The front's presets (of the protocol's robot) by name, by increasing CoM limit."""
        from etsc_gym.benchmark.protocol import get_protocol

        robot = get_protocol(self.protocol).robot
        return {
            name: load_preset(name, self.directory)
            for name in limit_presets(self.controller, self.directory, robot)
        }


def front_agents(settings: FrontSettings) -> dict[str, Any]:
    """The nominal agent (named as the controller) and each preset as its gains action."""
    from etsc_gym.benchmark.agents import AnalyticAgent

    agents: dict[str, Any] = {settings.controller: AnalyticAgent(settings.controller)}
    for name, preset in settings.presets().items():
        agents[name] = AnalyticAgent(preset.controller, "gains", preset.action)
    return agents


def dominates(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether a = (fall rate, CoM error) is no worse than b in both and better in one."""
    return a[0] <= b[0] and a[1] <= b[1] and (a[0] < b[0] or a[1] < b[1])


def _validation(preset: GainPreset) -> dict[str, Any] | None:
    """The search's score of the preset on its validation episodes (None without a record)."""
    s = preset.search
    if not s or "best" not in s:
        return None
    best, nominal = s["best"], s["nominal"]
    return {
        "split": s.get("settings", {}).get("split"),
        "episodes": len(s.get("episode_indices", [])),
        "trials": len(s.get("trials", [])),
        "searched_gains": s.get("searched_gains"),
        "objective": best["objective"],
        "falls": best["falls"],
        "com_error_rms_m": best["com_error_rms_m"],
        "com_ratio": best["com_error_rms_m"] / nominal["com_error_rms_m"],
        "nominal_falls": nominal["falls"],
        "nominal_objective": nominal["objective"],
        "outcome": s.get("outcome"),
        "command": s.get("command"),
    }


def build_front(
    card: dict[str, Any], controller: str, presets: dict[str, GainPreset]
) -> dict[str, Any]:
    """The front (module docs) of a scorecard whose reference is ``controller``.

    ``presets`` are the points besides the nominal agent, named as in the scorecard.
    """
    if card.get("reference") != controller:
        raise ValueError(
            f"the front's scorecard needs reference {controller!r}, got {card.get('reference')!r}"
        )
    nominal = Gains()
    points = []
    for name in [controller, *presets]:
        a = card["agents"][name]
        preset = presets.get(name)
        gains = nominal if preset is None else preset.gains()
        action = [0.0] * len(GAIN_NAMES) if preset is None else list(preset.action)
        point: dict[str, Any] = {
            "name": name,
            "kind": "nominal" if preset is None else "preset",
            "limit": None if preset is None else preset_limit(name, controller),
            "action": action,
            "gains": {g: getattr(gains, g) for g in GAIN_NAMES},
            "moved_gains": {
                g: getattr(gains, g) / getattr(nominal, g)
                for g, x in zip(GAIN_NAMES, action, strict=True)
                if x != 0.0
            },
            "episodes": a["episodes"],
            "errors": a["errors"],
            "falls": a["falls"],
            "fall_rate": a["fall_rate"],
            "fall_rate_ci": a["fall_rate_ci"],
            "com_error_rms_m": a["com_error_rms_m"],
            "com_error_rms_m_ci": a["com_error_rms_m_ci"],
            "critical_impulse_Ns": a["critical_impulse_Ns"],
            "qp_failures": a["qp_failures"],
            "paired": None,
            "validation": None if preset is None else _validation(preset),
        }
        if preset is not None:
            p = card["paired"][name]
            point["paired"] = {
                "reference": controller,
                "episodes": p["episodes"],
                "falls_diff": p["falls_diff"],
                "falls_diff_ci": p["falls_diff_ci"],
                "only_agent_fell": p["only_agent_fell"],
                "only_reference_fell": p["only_reference_fell"],
                "mcnemar_p": p["mcnemar_p"],
                "com_error_rms_m_diff": p["com_error_rms_m_diff"],
                "com_error_rms_m_diff_ci": p["com_error_rms_m_diff_ci"],
                "com_error_rms_common_m": p.get("com_error_rms_common_m"),
            }
        points.append(point)
    xy = {p["name"]: (p["fall_rate"], p["com_error_rms_m"]) for p in points}
    front = [n for n in xy if not any(dominates(xy[m], xy[n]) for m in xy if m != n)]
    from etsc_gym import __version__

    return {
        "controller": controller,
        "protocol": card["protocol"],
        "protocol_version": card["protocol_version"],
        "package_version": __version__,
        "split": card["split"],
        "episodes": card["episodes"],
        "episodes_in_split": card["episodes_in_split"],
        "partial": card["partial"],
        "reference": controller,
        "points": points,
        "non_dominated": sorted(front, key=lambda n: xy[n][1]),
    }


def _ci(ci: list[float] | None, mult: float, digits: int) -> str:
    return "-" if ci is None else f"[{mult * ci[0]:.{digits}f}, {mult * ci[1]:.{digits}f}]"


def markdown_front(front: dict[str, Any]) -> str:
    """The front as a Markdown table."""
    partial = " **(partial)**" if front["partial"] else ""
    lines = [
        f"# The analytic front of `{front['controller']}`: protocol `{front['protocol']}` "
        f"v{front['protocol_version']}, split `{front['split']}`{partial}",
        "",
        f"etsc-gym {front['package_version']}; {front['episodes']} of "
        f"{front['episodes_in_split']} episodes per agent. Fall rates with Wilson 95 % "
        "intervals, CoM error means with bootstrap 95 % intervals, differences against "
        f"`{front['reference']}` on the same episodes with paired bootstrap 95 % intervals.",
        "",
        "| agent | CoM limit | gains moved (x nominal) | validation falls (nominal) | "
        "falls | fall rate [%] | minus nominal [pp] | McNemar p | CoM RMS [mm] | "
        "CoM diff, both up [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in front["points"]:
        moved = ", ".join(f"{g} {m:.2f}" for g, m in p["moved_gains"].items()) or "none"
        v = p["validation"]
        val = "-" if v is None else f"{v['falls']}/{v['episodes']} ({v['nominal_falls']})"
        q = p["paired"]
        diff = (
            "" if q is None else f"{100 * q['falls_diff']:+.1f} {_ci(q['falls_diff_ci'], 100, 1)}"
        )
        mc = "" if q is None else f"{q['mcnemar_p']:.3g}"
        common = "" if q is None else "-"
        c = None if q is None else q.get("com_error_rms_common_m")
        if c is not None and c.get("diff") is not None:
            common = f"{1e3 * c['diff']:+.2f} {_ci(c['diff_ci'], 1e3, 2)} ({c['episodes']})"
        limit = "nominal" if p["limit"] is None else f"{p['limit']:g}"
        lines.append(
            f"| {p['name']} | {limit} | {moved} | {val} | {p['falls']}/{p['episodes']} | "
            f"{100 * p['fall_rate']:.1f} {_ci(p['fall_rate_ci'], 100, 1)} | {diff} | {mc} | "
            f"{1e3 * p['com_error_rms_m']:.2f} {_ci(p['com_error_rms_m_ci'], 1e3, 2)} | "
            f"{common} |"
        )
    lines += [
        "",
        "Non-dominated (no other point falls no more often with no more CoM error, one of the "
        "two strictly): " + ", ".join(f"`{n}`" for n in front["non_dominated"]) + ".",
        "",
        "CoM diff, both up: on the episodes neither the preset nor the nominal agent fell on "
        "(an episode's CoM error is its RMS up to its end).",
    ]
    return "\n".join(lines) + "\n"


def plot_front(front: dict[str, Any], out: Path) -> list[Path]:
    """front.png: fall rate against mean CoM error RMS, one point per agent, nominal marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    on_front = set(front["non_dominated"])
    for p in front["points"]:
        nominal = p["kind"] == "nominal"
        color = "black" if nominal else "tab:blue"
        errorbar_point(
            ax,
            1e3 * p["com_error_rms_m"],
            100 * p["fall_rate"],
            (1e3 * p["com_error_rms_m_ci"][0], 1e3 * p["com_error_rms_m_ci"][1]),
            (100 * p["fall_rate_ci"][0], 100 * p["fall_rate_ci"][1]),
            f"{p['name']} (nominal)" if nominal else f"{p['name']} (R = {p['limit']:g})",
            marker="*" if nominal else "o",
            markersize=13 if nominal else 7,
            color=color,
            linestyle="none",
            markerfacecolor=color if p["name"] in on_front else "white",
        )
    pts = sorted(
        (1e3 * p["com_error_rms_m"], 100 * p["fall_rate"])
        for p in front["points"]
        if p["name"] in on_front
    )
    if len(pts) > 1:
        ax.plot(*zip(*pts, strict=True), color="tab:gray", linestyle="--", linewidth=1, zorder=0)
    ax.set_xlabel("mean CoM error RMS [mm] (bootstrap 95 %)")
    ax.set_ylabel("fall rate [%] (Wilson 95 %)")
    ax.set_title(
        f"{front['controller']}: falls against CoM error, {front['protocol']} "
        f"{front['split']} ({front['episodes']} episodes)\nfilled: non-dominated; dashed: the "
        "front",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    return [save_figure(fig, out / "front.png")]


def write_front(front: dict[str, Any], card: dict[str, Any], out: Path) -> list[Path]:
    """front.json, front.md, front.png and the scorecard's JSON and Markdown in OUT."""
    from etsc_gym.benchmark.scorecard import markdown
    from etsc_gym.reports import write_report_files

    paths = write_report_files(out, "scorecard", card, markdown(card), lambda: [])
    return paths + write_report_files(
        out, "front", front, markdown_front(front), lambda: plot_front(front, out)
    )


def run_front(
    settings: FrontSettings,
    out: Path,
    episodes_out: Path | None = None,
    serial: bool = False,
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> tuple[dict[str, Any], list[Path]]:
    """Score the front's agents (episodes into ``episodes_out``, resumable) and write it."""
    from etsc_gym.benchmark.protocol import get_protocol
    from etsc_gym.benchmark.runner import run_agents
    from etsc_gym.benchmark.scorecard import build_scorecard

    protocol = get_protocol(settings.protocol)
    agents = front_agents(settings)
    records = run_agents(
        agents,
        protocol,
        settings.split,
        out=episodes_out,
        limit=settings.limit,
        serial=serial,
        address=address,
        workers=workers,
        progress=progress,
    )
    card = build_scorecard(
        protocol,
        settings.split,
        records,
        reference=settings.controller,
        agent_specs={name: a.describe() for name, a in agents.items()},
        limit=settings.limit,
    )
    front = build_front(card, settings.controller, settings.presets())
    front["command"] = (
        f"etsc-gym front --controller {settings.controller} --protocol {settings.protocol} "
        f"--split {settings.split}"
        + ("" if settings.limit is None else f" --limit {settings.limit}")
    )
    return front, write_front(front, card, out)
