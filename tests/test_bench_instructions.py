"""The bench's instruction mode (callgrind): its parser and a short run."""

from __future__ import annotations

from pathlib import Path

import pytest

from etsc_gym.bench.instructions import bench_instructions, parse_dumps, valgrind_available
from etsc_gym.control.config import CONTROLLERS


def test_parse_dumps_reads_each_total(tmp_path: Path) -> None:
    """parse_dumps returns each dump's total in order and names a file that is not a dump."""
    a, b, c = tmp_path / "out.1", tmp_path / "out.2", tmp_path / "bad"
    a.write_text("version: 1\ncreator: callgrind-3.19.0\nevents: Ir\nsummary: 1234\n")
    b.write_text("events: Ir\nfn=(1) f\n0 5\ntotals: 99\n")
    c.write_text("events: Ir\n")
    assert parse_dumps([a, b]) == [1234, 99]
    with pytest.raises(ValueError, match="bad: no 'summary:'"):
        parse_dumps([c])


def test_bench_instructions_rejects_bad_steps() -> None:
    """A step count that is not an int >= 1 is a clear error."""
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="n_steps must be an int >= 1"):
            bench_instructions(bad)  # type: ignore[arg-type]


def test_instruction_mode_counts_a_short_run() -> None:
    """One env step per region under callgrind: every count is there, the floor within a step."""
    pytest.importorskip("etsc_gym._native")
    if valgrind_available() is None:
        pytest.skip("valgrind is not installed")
    counts = bench_instructions(1)
    for c in CONTROLLERS:
        assert 1e4 < counts[f"instr_tick_{c}"] < 1e8
    assert 1e4 < counts["instr_mj_step"] < 1e8
    floor = 10 * counts["instr_tick_idc"] + 20 * counts["instr_mj_step"]
    assert counts["instr_floor"] == pytest.approx(floor)
    # The env step does the floor's work and more; its Python glue is a fraction of it.
    assert 1.0 < counts["instr_floor_ratio"] < 3.0
    assert counts["instr_env_step"] == pytest.approx(counts["instr_floor_ratio"] * floor)
    # A batched vector env's step (one compiled call for both envs) costs less per env than a
    # single env's step, and not less than half of it (the ticks and mj_step are the same).
    assert 0.5 < counts["instr_vector_vs_env_step"] < 1.0
    assert counts["instr_vector_env_step"] == pytest.approx(
        counts["instr_vector_vs_env_step"] * counts["instr_env_step"]
    )


def test_format_names_the_robot_and_reads_its_keys() -> None:
    """A robot's lines read its suffixed keys; a robot not run says so instead of raising."""
    from etsc_gym.bench.instructions import format_instructions

    keys = [f"instr_tick_{c}" for c in CONTROLLERS]
    keys += ["instr_mj_step", "instr_env_step", "instr_floor", "instr_vector_env_step"]
    ratios = {"instr_floor_ratio_g1": 1.5, "instr_vector_vs_env_step_g1": 0.75}
    counts = {f"{k}_g1": 2e6 for k in keys} | ratios | {"instr_steps_g1": 3}
    lines = format_instructions(counts, "g1")
    assert lines[0].startswith("instructions, g1") and "3 env steps" in lines[0]
    counted = [line for line in lines[1:] if " M" in line]
    assert len(counted) == len(keys) and all("2.000 M" in line for line in counted)
    assert "1.500" in lines[-3] and "0.750" in lines[-1]
    assert "not run" in format_instructions(counts, "talos")[1]
