"""``etsc-gym bench --instructions``: instruction counts that the machine's load does not move.

Timings on a shared machine move by ±20 % with whatever else runs; the number of instructions
a piece of code executes does not. :func:`bench_instructions` runs one worker process
(``python -m etsc_gym.bench.instructions N``) under ``valgrind --tool=callgrind`` and reads
the instructions (callgrind's ``Ir``) of each measured region. The worker calls
``os.getppid()`` between regions and callgrind is started with
``--dump-before=os_getppid`` (the C function behind it), so every region is one dump
whose total is that region's count alone: the interpreter's start, the imports and the set-up
are in dumps of their own and count nowhere.

The regions, each over the same N recorded env steps of ``ETSCMarch-v0`` (IDC, native backend,
zero action, from ``reset(seed=0)``):

- ``env_step``: N env steps (``env.step``, everything the user pays for);
- ``tick_<controller>``: the compiled tick (``_native.Controller.compute``, one call per
  control tick, 10 per env step) of each controller at the recorded states;
- ``mujoco``: the 20 ``mj_step`` of each env step (the native ``Stepper``, 2 per tick) with
  the recorded torques, from each step's recorded MuJoCo state; the state's restore
  (``mj_setState`` + ``mj_forward``) is measured on its own (``restore``) and subtracted;
- ``vector_step``: N steps of a 2-env ``ETSCMarchVectorEnv`` (batched, one thread: one
  compiled call per vector step), counted per env step (``instr_vector_env_step``).

The floor of an env step is 10 IDC ticks plus its 20 ``mj_step``, as in ``bench_floor``; the
ratio env step / floor in instructions is the figure to read beside the timed one, and
``instr_vector_vs_env_step`` (a batched vector env's instructions per env step over a single
env's) what one compiled call per vector step saves. The floor's regions call the tick and
``mj_step`` from Python, so the floor includes 30 binding calls per env step that a batched
step does not make: a batched env step can cost less than that floor. Counts
repeat to well under 1 % from run to run (the Python side too, with ``PYTHONHASHSEED=0``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = [
    "INSTRUCTION_STEPS",
    "bench_instructions",
    "format_instructions",
    "parse_dumps",
    "valgrind_available",
]

#: Env steps of each region in a full run (``--quick``: 2).
INSTRUCTION_STEPS = 20
#: The C function of ``os.getppid``: a dump of the counters before each call.
_MARKER = "os_getppid"
_TOTAL_RE = re.compile(r"^(?:summary|totals):\s+(\d+)", re.MULTILINE)
_TICKS_PER_STEP = 10  # control ticks per env step (500 Hz under 50 Hz steps)
_MJ_STEPS_PER_TICK = 2  # MuJoCo at 1 kHz
_VECTOR_ENVS = 2  # the vector_step region's envs


def valgrind_available() -> str | None:
    """The path of valgrind, None when it is not installed."""
    return shutil.which("valgrind")


def parse_dumps(paths: list[Path]) -> list[int]:
    """The total instructions of each callgrind dump file, in dump order."""
    totals = []
    for path in paths:
        match = _TOTAL_RE.search(path.read_text(errors="replace"))
        if match is None:
            raise ValueError(f"{path}: no 'summary:' or 'totals:' line (not a callgrind dump)")
        totals.append(int(match.group(1)))
    return totals


def _dump_files(out: Path) -> list[Path]:
    """callgrind's dump files of ``out`` (``out.1``, ``out.2``, ... and ``out`` last)."""
    numbered = sorted(
        (p for p in out.parent.glob(f"{out.name}.*") if p.suffix[1:].isdigit()),
        key=lambda p: int(p.suffix[1:]),
    )
    return [*numbered, *([out] if out.is_file() else [])]


def bench_instructions(n_steps: int = INSTRUCTION_STEPS, robot: str = "humanoid") -> dict[str, Any]:
    """Instructions per tick of each controller, per env step and its floor (module docs).

    Returns ``instr_tick_<controller>``, ``instr_env_step``, ``instr_mj_step``,
    ``instr_floor`` (10 IDC ticks + 20 mj_step), ``instr_floor_ratio`` and
    ``instr_steps``; each "unavailable: why" without valgrind or the native module. With
    another ``robot`` (a shipped name) every key has ``_<robot>`` appended.
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
    valgrind = valgrind_available()
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.control.native import native_available

    keys = [f"instr_tick_{c}" for c in CONTROLLERS]
    keys += ["instr_env_step", "instr_mj_step", "instr_floor", "instr_floor_ratio"]
    keys += ["instr_vector_env_step", "instr_vector_vs_env_step"]
    ok, why = native_available()
    if valgrind is None or not ok:
        reason = "valgrind is not installed (apt-get install valgrind)" if ok else why
        return {key: f"unavailable: {reason}" for key in keys}
    with tempfile.TemporaryDirectory(prefix="etsc_callgrind_") as tmp:
        out = Path(tmp) / "callgrind.out"
        cmd = [
            valgrind,
            "--tool=callgrind",
            f"--callgrind-out-file={out}",
            f"--dump-before={_MARKER}",
            "--dump-instr=no",
            "--compress-strings=no",
            sys.executable,
            "-m",
            "etsc_gym.bench.instructions",
            str(n_steps),
            robot,
        ]
        env = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"}
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
            raise RuntimeError(f"the callgrind worker failed ({done.returncode}): {tail}")
        regions = done.stdout.split()
        totals = parse_dumps(_dump_files(out))
    # Each region is the dump that ends at the next marker; the last dump is the exit. Count
    # from the end: a library calling os.getppid at start-up only adds dumps in front.
    if len(totals) < len(regions) + 1:
        raise RuntimeError(f"callgrind wrote {len(totals)} dumps for {len(regions)} regions")
    counts = dict(zip(regions, totals[-1 - len(regions) : -1], strict=True))
    ticks = n_steps * _TICKS_PER_STEP
    result: dict[str, Any] = {"instr_steps": n_steps}
    for c in CONTROLLERS:
        result[f"instr_tick_{c}"] = counts[f"tick_{c}"] / ticks
    mj = (counts["mujoco"] - counts["restore"]) / (ticks * _MJ_STEPS_PER_TICK)
    floor = _TICKS_PER_STEP * result["instr_tick_idc"] + _TICKS_PER_STEP * _MJ_STEPS_PER_TICK * mj
    result["instr_env_step"] = counts["env_step"] / n_steps
    result["instr_mj_step"] = mj
    result["instr_floor"] = floor
    result["instr_floor_ratio"] = result["instr_env_step"] / floor
    result["instr_vector_env_step"] = counts["vector_step"] / (_VECTOR_ENVS * n_steps)
    result["instr_vector_vs_env_step"] = result["instr_vector_env_step"] / result["instr_env_step"]
    if robot != "humanoid":
        result = {f"{key}_{robot}": value for key, value in result.items()}
    return result


def format_instructions(results: dict[str, Any], robot: str = "humanoid") -> list[str]:
    """The readable lines of :func:`bench_instructions`'s results for one robot."""
    from etsc_gym.control.config import CONTROLLERS

    tag = "" if robot == "humanoid" else f"_{robot}"

    def get(key: str) -> Any:
        return results.get(f"{key}{tag}", "not run")

    steps = get("instr_steps")
    lines = [f"instructions, {robot} (callgrind Ir; {steps} env steps per region)"]
    for c in CONTROLLERS:
        lines.append(f"  compiled tick, {c.upper():<8s}  {_millions(get(f'instr_tick_{c}'))}")
    lines += [
        f"  mj_step                  {_millions(get('instr_mj_step'))}",
        f"  env step                 {_millions(get('instr_env_step'))}",
        f"  floor (10 IDC ticks + 20 mj_step) {_millions(get('instr_floor'))}",
        f"  env step / floor         {_ratio(get('instr_floor_ratio'))}",
        f"  batched vector env step  {_millions(get('instr_vector_env_step'))} per env",
        f"  batched / single env step  {_ratio(get('instr_vector_vs_env_step'))}",
    ]
    return lines


def _millions(value: Any) -> str:
    return f"{value / 1e6:8.3f} M" if isinstance(value, (int, float)) else str(value)


def _ratio(value: Any) -> str:
    return f"{value:8.3f}" if isinstance(value, (int, float)) else str(value)


def _worker(n_steps: int, robot: str) -> list[str]:
    """The measured regions, run under callgrind; returns their names in order."""
    import dataclasses

    import mujoco
    import numpy as np

    from etsc_gym.bench.environment import make_march_env
    from etsc_gym.bench.floor import tick_inputs
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.control.native import NativeController
    from etsc_gym.envs.vector import ETSCMarchVectorEnv

    env = make_march_env("native", robot)
    sim = env.unwrapped.sim
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(sim.model, spec)
    env.reset(seed=0)
    env.step(action)
    states = []
    for _ in range(n_steps):
        state = np.empty(size)
        mujoco.mj_getState(sim.model, sim.data, state, spec)
        states.append(state)
        env.step(action)
    # The tick inputs and torques at the recorded states (IDC drives the recording).
    data = mujoco.MjData(sim.model)
    stepper = sim.stepper_on(data, native=True)
    idc = NativeController(sim.robot, sim.controller.config)._core
    small, big = np.empty(idc.small_size), np.empty(idc.big_size)
    inputs: list[tuple[Any, ...]] = []
    torques: list[np.ndarray] = []
    for state in states:
        mujoco.mj_setState(sim.model, data, state, spec)
        mujoco.mj_forward(sim.model, data)
        for _ in range(_TICKS_PER_STEP):
            q, v, flat, mode = tick_inputs(sim, stepper, data)
            inputs.append((q.copy(), v.copy(), flat, mode))
            idc.compute(q, v, flat, mode, None, small, big)
            torques.append(small[: sim.robot.n].copy())
            stepper.step(torques[-1])
    cores = {
        c: NativeController(sim.robot, dataclasses.replace(sim.controller.config, kind=c))._core
        for c in CONTROLLERS
    }
    vec = ETSCMarchVectorEnv(_VECTOR_ENVS, num_threads=1, backend="native", robot=robot)
    actions = np.zeros((_VECTOR_ENVS, *action.shape), dtype=action.dtype)
    vec.reset(seed=0)
    vec.step(actions)
    names: list[str] = []

    def region(name: str) -> None:
        names.append(name)
        os.getppid()  # the marker: callgrind dumps here

    env.reset(seed=0)
    env.step(action)
    region("env_step")
    for _ in range(n_steps):
        env.step(action)
    for c, core in cores.items():
        region(f"tick_{c}")
        for q, v, flat, mode in inputs:
            core.compute(q, v, flat, mode, None, small, big)
    region("restore")
    for state in states:
        mujoco.mj_setState(sim.model, data, state, spec)
        mujoco.mj_forward(sim.model, data)
    region("mujoco")
    k = 0
    for state in states:
        mujoco.mj_setState(sim.model, data, state, spec)
        mujoco.mj_forward(sim.model, data)
        for _ in range(_TICKS_PER_STEP):
            stepper.step(torques[k])
            k += 1
    region("vector_step")
    for _ in range(n_steps):
        vec.step(actions)
    region("end")
    vec.close()
    env.close()
    return names[:-1]


if __name__ == "__main__":
    print(" ".join(_worker(int(sys.argv[1]), sys.argv[2])))
