r"""The calibration of a protocol's impulse levels: falls of the analytic controllers per impulse.

    python experiments/calibrate_push.py --impulses 5 10 15 20 25 30 40 \
        --phases double_support mid_swing
    python experiments/calibrate_push.py --impulses 7 9 11 13
    python experiments/calibrate_push.py --robot g1 --impulses 2 4 6 8 10 12 \
        --phases double_support mid_swing --serial --record docs/benchmark/g1-push-v1

Runs replicate 0 of every cell of a calibration protocol (4 directions, the given impulses and
phases, 3.0 s episodes, push-v1's draws, on ``--robot``: the paper's humanoid by default, or
``g1``, ``talos``) on the validation seeds for KDC, IDC, OSC and osc_full at nominal gains, and
prints the falls per impulse (the tables of docs/benchmark.md). With ``--record DIR`` the grid
is added to ``DIR/calibration.json`` (one entry per command: a re-run of the same command
replaces its entry) and ``DIR/calibration.md`` is rewritten from all its grids. Every fall's
time after its push onset is recorded too (the protocol's episodes must outlast it), and the
falls that came before the push acted.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from etsc_gym.benchmark import AnalyticAgent, Protocol, run_agents
from etsc_gym.benchmark.protocol import PHASES, ROBOT_RESET_NOISE
from etsc_gym.control.config import CONTROLLERS
from etsc_gym.model.described import PAPER_ROBOT
from etsc_gym.robots.files import ROBOTS

#: The calibration protocol's directions and episode length (push-v1's calibration).
DIRECTIONS = 4
EPISODE_S = 3.0


def calibration_protocol(
    robot: str, impulses: list[float], phases: list[str], reset_noise_scale: float = 0.02
) -> Protocol:
    """The calibration grid: 4 directions, the impulses and phases, 3.0 s episodes."""
    return Protocol(
        name="calibration" if robot == PAPER_ROBOT else f"{robot}-calibration",
        version=0,
        impulses_Ns=tuple(impulses),
        directions=DIRECTIONS,
        phases=tuple(phases),
        episode_duration=EPISODE_S,
        robot=robot,
        reset_noise_scale=reset_noise_scale,
    )


def grid_result(
    protocol: Protocol, records: dict[str, list[dict[str, Any]]], command: str, wall_s: float
) -> dict[str, Any]:
    """One grid's falls per impulse and controller, fall delays and pre-push falls."""
    falls: dict[str, dict[str, list[int]]] = {}
    delays: list[float] = []
    before_push: dict[str, int] = {}
    errors: dict[str, int] = {}
    for kind in CONTROLLERS:
        recs = records[kind]
        errors[kind] = sum("error" in r for r in recs)
        ok = [r for r in recs if "error" not in r]
        falls[kind] = {}
        for j in protocol.impulses_Ns:
            sel = [r for r in ok if r["impulse_Ns"] == j]
            falls[kind][f"{j:g}"] = [sum(bool(r["fell"]) for r in sel), len(sel)]
        before_push[kind] = 0
        for r in ok:
            if not r["fell"]:
                continue
            delay = float(r["duration_s"]) - float(r["push_time_s"])
            if delay <= 0.0:
                before_push[kind] += 1
            else:
                delays.append(delay)
    return {
        "command": command,
        "robot": protocol.robot,
        "impulses_Ns": list(protocol.impulses_Ns),
        "phases": list(protocol.phases),
        "directions_deg": list(protocol.direction_degs),
        "episode_duration_s": protocol.episode_duration,
        "reset_noise_scale": protocol.reset_noise_scale,
        "episodes_per_level": DIRECTIONS * len(protocol.phases),
        "seeds": "replicate 0 of each cell on the validation seeds (1000000 + cell)",
        "falls": falls,
        "falls_before_push": before_push,
        "errors": errors,
        "max_fall_after_onset_s": round(max(delays), 3) if delays else None,
        "wall_time_s": round(wall_s, 1),
        "date": time.strftime("%Y-%m-%d"),
    }


def table(grids: list[dict[str, Any]]) -> list[str]:
    """The falls of all grids per impulse (rows merged by impulse), a Markdown table."""
    merged: dict[float, dict[str, list[int]]] = {}
    for g in grids:
        for kind in CONTROLLERS:
            for level, (fell, n) in g["falls"][kind].items():
                cell = merged.setdefault(float(level), {}).setdefault(kind, [0, 0])
                cell[0] += fell
                cell[1] += n
    lines = [
        "| impulse [N s] | " + " | ".join(CONTROLLERS) + " |",
        "|---|" + "---|" * len(CONTROLLERS),
    ]
    for level in sorted(merged):
        cells = [f"{merged[level][k][0]}/{merged[level][k][1]}" for k in CONTROLLERS]
        lines.append(f"| {level:g} | " + " | ".join(cells) + " |")
    return lines


def write_record(directory: Path, result: dict[str, Any]) -> list[Path]:
    """Add (or replace) the grid in DIR/calibration.json; rewrite DIR/calibration.md."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "calibration.json"
    data: dict[str, Any] = (
        json.loads(path.read_text()) if path.is_file() else {"robot": result["robot"], "grids": []}
    )
    if data.get("robot") != result["robot"]:
        raise SystemExit(f"{path} is the calibration of robot {data.get('robot')!r}")
    grids = [g for g in data["grids"] if g["command"] != result["command"]] + [result]
    data["grids"] = grids
    data["note"] = (
        "falls per impulse level [fell, episodes] of the analytic controllers at nominal gains "
        "(zero residual), replicate 0 of each calibration cell (4 directions x the phases) on "
        "the validation seeds; experiments/calibrate_push.py"
    )
    path.write_text(json.dumps(data, indent=1) + "\n")
    lines = [
        f"# Calibration of the impulse levels, robot `{result['robot']}`",
        "",
        "Falls of the analytic controllers at nominal gains (zero residual) per push impulse, "
        f"{DIRECTIONS} directions (0°, 90°, 180°, 270°) x the grid's gait phases, replicate 0 of "
        f"each cell on the validation seeds, {EPISODE_S:g} s episodes "
        "(`experiments/calibrate_push.py`); the grids of one joint noise at reset merged by "
        "impulse.",
        "",
    ]
    noises = sorted({float(g.get("reset_noise_scale", 0.02)) for g in grids}, reverse=True)
    for noise in noises:
        group = [g for g in grids if float(g.get("reset_noise_scale", 0.02)) == noise]
        delays = [g["max_fall_after_onset_s"] for g in group if g["max_fall_after_onset_s"]]
        before = {k: sum(g["falls_before_push"][k] for g in group) for k in CONTROLLERS}
        lines += [
            f"Joint noise at reset {noise:g} rad, rad/s:",
            "",
            *table(group),
            "",
            f"Latest fall after its push onset: {max(delays) if delays else '-'} s. Falls before "
            "the push acted: " + ", ".join(f"{k} {before[k]}" for k in CONTROLLERS) + ".",
            "",
        ]
    lines += ["The grids:", ""]
    for g in grids:
        phases = ", ".join(g["phases"])
        lines += [
            f"- `{g['command']}` ({g['date']}): impulses {g['impulses_Ns']} N s, phases "
            f"{phases}, joint noise {g.get('reset_noise_scale', 0.02):g}, "
            f"{g['episodes_per_level']} episodes per level and controller, "
            f"{g['wall_time_s']} s of wall time",
        ]
    md = directory / "calibration.md"
    md.write_text("\n".join(lines) + "\n")
    return [path, md]


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--robot", choices=ROBOTS, default=PAPER_ROBOT, help="the robot")
    parser.add_argument("--impulses", type=float, nargs="+", default=[7.0, 9.0, 11.0, 13.0])
    parser.add_argument(
        "--phases", nargs="+", default=[p[0] for p in PHASES], choices=[p[0] for p in PHASES]
    )
    parser.add_argument(
        "--reset-noise",
        type=float,
        default=None,
        help="joint noise at reset [rad, rad/s] (default: the robot protocol's, push-v1's 0.02)",
    )
    parser.add_argument("--serial", action="store_true", help="without Ray")
    parser.add_argument(
        "--record", default=None, help="add the grid to DIR/calibration.json and .md"
    )
    parser.add_argument(
        "--out", default=None, help="keep the episode records here (a re-run resumes)"
    )
    args = parser.parse_args()
    noise = args.reset_noise
    if noise is None:
        noise = 0.02 if args.robot == PAPER_ROBOT else ROBOT_RESET_NOISE[args.robot]
    protocol = calibration_protocol(args.robot, list(args.impulses), list(args.phases), noise)
    first = [e.index for e in protocol.episodes("validation") if e.replicate == 0]
    agents = {kind: AnalyticAgent(kind) for kind in CONTROLLERS}
    start = time.perf_counter()
    records = run_agents(
        agents,
        protocol,
        "validation",
        indices=first,
        serial=args.serial,
        out=None if args.out is None else Path(args.out),
    )
    wall = time.perf_counter() - start
    argv = sys.argv[1:]
    skip = {"--record", "--out"}  # where the results go, not what they are
    kept = [a for i, a in enumerate(argv) if a not in skip and (i == 0 or argv[i - 1] not in skip)]
    command = "python experiments/calibrate_push.py " + shlex.join(kept)
    result = grid_result(protocol, records, command, wall)
    print("\n".join(table([result])))
    delay = result["max_fall_after_onset_s"]
    print(f"latest fall after its onset: {delay} s; before the push: {result['falls_before_push']}")
    if args.record is not None:
        for p in write_record(Path(args.record), result):
            print(f"wrote {p}")


if __name__ == "__main__":
    main()
