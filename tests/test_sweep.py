"""The robustness sweep: grid validation, seeds, Ray = serial, resume, error records, report."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etsc_gym.cli import main
from etsc_gym.study import sweep
from etsc_gym.study.sweep import run_sweep
from etsc_gym.study.sweep_grid import RunKey, SweepGrid, run_rng
from etsc_gym.study.sweep_report import (
    claims_across_map,
    group_cells,
    limits,
    markdown,
    paired_survival,
    survival_interval,
    write_report,
)

#: A grid of short runs with and without a push (the first push starts in [1, 2) s).
SMALL = {
    "touchdown_velocities": (-0.5,),
    "pushes": (0.0, 300.0),
    "seeds": 1,
    "duration": 2.0,
    "mass_randomization": 0.0,
}


def _fake_record(grid: SweepGrid, key: RunKey) -> dict[str, Any]:
    """A record whose survival depends on the cell: falls beyond 1.0 m/s or 100 N."""
    fell = abs(key.touchdown_velocity) > 1.0 or key.push_N > 100.0
    return {
        "controller": key.controller,
        "touchdown_velocity": key.touchdown_velocity,
        "push_N": key.push_N,
        "seed": key.seed,
        "fell": fell,
        "diverged": False,
        "fall_time_s": 1.0 if fell else None,
        "com_error_rms_m": 1e-3,
        "null_error_rms": {"kdc": 0.07, "idc": 0.003, "osc": 0.05}.get(key.controller, 0.05),
        "null_error_peak_after_landing": {"kdc": 0.4, "idc": 0.02}.get(key.controller, 0.2),
        "foot_slip_max_m": 1e-3,
        "torque_rms_Nm": 5.0,
        "error": None,
    }


def test_grid_rejects_bad_values_naming_the_field() -> None:
    """Every invalid grid setting raises a ValueError or TypeError that names its field."""
    bad: list[tuple[str, object]] = [
        ("controllers", ("kdc", "xyz")),
        ("controllers", ("idc", "idc")),
        ("controllers", ()),
        ("touchdown_velocities", (0.5,)),
        ("touchdown_velocities", (-0.5, -0.5)),
        ("touchdown_velocities", ()),
        ("touchdown_velocities", (math.nan,)),
        ("pushes", (-1.0,)),
        ("pushes", "100"),
        ("seeds", 0),
        ("seeds", 2.5),
        ("duration", 1.0),
        ("push_duration", 0.0),
        ("push_interval", (0.05, 1.0)),
        ("push_interval", (2.0, 1.0)),
        ("mass_randomization", 0.5),
        ("friction_range", (1.0, 0.5)),
        ("friction_range", (0.0, 0.5)),
    ]
    for name, value in bad:
        with pytest.raises((ValueError, TypeError), match=name):
            SweepGrid(**{name: value})  # type: ignore[arg-type]


def test_grid_json_round_trip_and_runs() -> None:
    """A grid survives to_json/from_json unchanged and lists every cell-seed once, in order."""
    grid = SweepGrid(
        controllers=("idc", "kdc"),
        touchdown_velocities=(-0.3, -0.9),
        pushes=(0, 50),
        seeds=3,
        mass_randomization=0.1,
        friction_range=(0.5, 1.0),
    )
    assert SweepGrid.from_json(json.loads(json.dumps(grid.to_json()))) == grid
    runs = grid.runs()
    assert len(runs) == len(set(runs)) == grid.n_runs == 2 * 2 * 2 * 3
    assert runs[0] == RunKey("idc", -0.3, 0.0, 0) and runs[-1] == RunKey("kdc", -0.9, 50.0, 2)
    assert SweepGrid().controllers == sweep.CONTROLLERS


def test_run_rng_depends_on_the_seed_only() -> None:
    """The generator of a record is a function of its seed: equal seeds agree, others differ."""
    a, b, c = run_rng(3).random(8), run_rng(3).random(8), run_rng(4).random(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_wilson_interval_matches_the_closed_form() -> None:
    """survival_interval is the Wilson score interval and always contains k/n within [0, 1]."""
    z = 1.959963984540054
    for n in (1, 5, 10, 37):
        for k in range(n + 1):
            p = k / n
            centre = (p + z * z / (2 * n)) / (1 + z * z / n)
            half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
            lo, hi = survival_interval(k, n)
            assert lo == pytest.approx(centre - half, abs=1e-12)
            assert hi == pytest.approx(centre + half, abs=1e-12)
            assert 0.0 <= lo <= p <= hi <= 1.0
    assert all(math.isnan(x) for x in survival_interval(0, 0))


def test_resume_skips_records_already_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A re-run with the same directory simulates only the cell-seeds not yet in sweep.json."""
    calls: list[RunKey] = []

    def fake(grid: SweepGrid, key: RunKey) -> dict[str, Any]:
        calls.append(key)
        return _fake_record(grid, key)

    monkeypatch.setattr(sweep, "simulate_run", fake)
    small = SweepGrid(controllers=("idc",), seeds=2, touchdown_velocities=(-0.5,), pushes=(0,))
    first = run_sweep(small, tmp_path, serial=True, progress=False, report=False)
    assert len(calls) == 2
    larger = SweepGrid(
        controllers=("idc", "kdc"), seeds=3, touchdown_velocities=(-0.5,), pushes=(0,)
    )
    second = run_sweep(larger, tmp_path, serial=True, progress=False, report=False)
    assert len(calls) == 2 + larger.n_runs - small.n_runs
    assert set(calls[2:]).isdisjoint(RunKey.of(r) for r in first)
    assert second[:2] == first  # grid order: idc seeds 0, 1 come first
    saved = json.loads((tmp_path / "sweep.json").read_text())
    assert saved["records"] == second and SweepGrid.from_json(saved["grid"]) == larger
    with pytest.raises(ValueError, match="other settings"):
        run_sweep(SweepGrid(duration=3.0), tmp_path, serial=True, progress=False)


def test_exception_in_a_simulation_is_a_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An exception inside one simulation becomes an error record; the sweep finishes."""

    def broken(grid: SweepGrid, key: RunKey) -> dict[str, Any]:
        if key.seed == 1:
            raise RuntimeError("boom")
        return _fake_record(grid, key)

    monkeypatch.setattr(sweep, "_simulate", broken)
    grid = SweepGrid(controllers=("idc",), seeds=3, touchdown_velocities=(-0.5,), pushes=(0,))
    records = run_sweep(grid, tmp_path, serial=True, progress=False)
    assert [r["error"] for r in records] == [None, "RuntimeError: boom", None]
    text = (tmp_path / "sweep.md").read_text()
    assert "Errors (exceptions inside a simulation): 1" in text and "boom" in text
    assert "| -0.5 | 0 | 2/2 " in text  # the errored seed is out of the survival count
    monkeypatch.setattr(sweep, "_simulate", _fake_record)
    retried = run_sweep(grid, tmp_path, serial=True, progress=False)
    assert all(r["error"] is None for r in retried)  # errored records are tried again


def test_report_limits_and_claims_on_a_known_map() -> None:
    """Limits stop at the first failing cell; claims count the seeds where they hold."""
    grid = SweepGrid(
        controllers=("kdc", "idc"),
        touchdown_velocities=(-0.5, -1.0, -1.5),
        pushes=(0, 100, 150),
        seeds=2,
    )
    records = [_fake_record(grid, k) for k in grid.runs()]
    grid_json = grid.to_json()
    data = {"grid": grid_json, "records": records}
    cells = group_cells(grid_json, records)
    from etsc_gym.study.sweep_report import cell_summary

    summaries = {c: cell_summary(rs) for c, rs in cells.items()}
    lim = limits(grid_json, summaries)
    assert lim["idc"]["touchdown"] == [1.0, 1.0, None]  # pushes 0, 100, 150
    assert lim["idc"]["push"] == [100.0, 100.0, None]  # |v| 0.5, 1.0, 1.5
    claims = claims_across_map(grid_json, records)
    assert claims[(-0.5, 0.0)][0] == (2, 2)  # Figs. 5-6: IDC's landing peak below KDC's
    assert claims[(-1.5, 0.0)][0] == (0, 0)  # both fell: nothing to test
    text = markdown(data)
    assert "| -1.5 | 0 | 0/2 (0-66) | 0/2 (0-66) |" in text
    assert "| KDC | IDC | 0 | 0 | - |" in text  # same map for both: no discordant episode


def test_paired_survival_counts_discordant_episodes() -> None:
    """Paired survival counts episodes one controller survived and the other did not."""
    grid = SweepGrid(controllers=("kdc", "idc"), touchdown_velocities=(-0.5,), pushes=(0,), seeds=6)
    records = []
    for k in grid.runs():
        r = _fake_record(grid, k)
        r["fell"] = k.seed < (1 if k.controller == "idc" else 5)  # IDC falls in 1, KDC in 5
        records.append(r)
    ((a, b, a_only, b_only, p),) = paired_survival(grid.to_json(), records)
    assert (a, b, a_only, b_only) == ("kdc", "idc", 0, 4)
    assert p == pytest.approx(2 * 0.5**4)  # exact two-sided binomial, 4 of 4 discordant


def test_ray_and_serial_give_bitwise_the_same_records(tmp_path: Path) -> None:
    """A small grid run on local Ray (2 workers) and serially writes the same records."""
    pytest.importorskip("ray")
    grid = SweepGrid(controllers=("kdc", "idc"), **SMALL)  # type: ignore[arg-type]
    serial = run_sweep(grid, tmp_path / "serial", serial=True, progress=False)
    ray_run = run_sweep(grid, tmp_path / "ray", workers=2, progress=False)
    assert serial == ray_run
    assert (tmp_path / "serial" / "sweep.json").read_bytes() == (
        tmp_path / "ray" / "sweep.json"
    ).read_bytes()
    assert all(r["error"] is None for r in serial)
    assert [r["fell"] for r in serial] == [False, True, False, True]  # the 300 N pushes fell
    for name in ("sweep.md", "survival.png", "limits.png"):
        assert (tmp_path / "ray" / name).stat().st_size > 0


def test_cli_validates_and_runs_serially(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Bad flags exit 2 naming the flag; a valid serial sweep writes json, md and figures."""
    assert main(["sweep", "--touchdown-velocity", "0.5", "--serial"]) == 2
    assert "--touchdown-velocity" in capsys.readouterr().err
    assert main(["sweep", "--serial", "--workers", "2"]) == 2
    assert "--serial" in capsys.readouterr().err
    assert main(["sweep", "--friction-range", "1", "0.5", "--serial"]) == 2
    assert "--friction-range" in capsys.readouterr().err
    out = tmp_path / "s"
    argv = ["sweep", "--controllers", "idc", "--touchdown-velocity", "-0.5", "--push", "0"]
    argv += ["--seeds", "1", "--duration", "2", "--serial", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    data = json.loads((out / "sweep.json").read_text())
    assert len(data["records"]) == 1 and data["records"][0]["fell"] is False
    for name in ("sweep.md", "survival.png", "limits.png"):
        assert (out / name).stat().st_size > 0
    write_report(data, tmp_path / "again")  # the report also stands alone on a loaded file
    assert (tmp_path / "again" / "sweep.md").read_text() == (out / "sweep.md").read_text()


def test_import_and_serial_sweep_do_not_import_ray() -> None:
    """import etsc_gym and a serial sweep (fake simulations) never import ray."""
    code = (
        "import sys, etsc_gym\n"
        "from etsc_gym.study import sweep\n"
        "sweep.simulate_run = lambda g, k: {'controller': k.controller, "
        "'touchdown_velocity': k.touchdown_velocity, 'push_N': k.push_N, 'seed': k.seed, "
        "'fell': False, 'diverged': False, 'error': None}\n"
        "sweep.run_sweep(sweep.SweepGrid(seeds=1), serial=True, progress=False)\n"
        "assert 'ray' not in sys.modules, 'ray was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_push_record_is_a_fall_after_the_drawn_push() -> None:
    """A strong push gives a fall record: onset after the push, the fall after the onset."""
    grid = SweepGrid(duration=3.0, pushes=(300.0,), mass_randomization=0.05)
    record = sweep.simulate_run(grid, RunKey("idc", -0.5, 300.0, 0))
    draw = sweep._randomization(grid, 300.0).draw(run_rng(0), 3.0, -0.5)
    assert record["error"] is None and record["fell"] and not record["diverged"]
    assert record["n_pushes"] == len(draw.pushes) >= 1
    assert 150.0 <= record["push_max_drawn_N"] <= 300.0
    first = float(draw.pushes.start_times[0])
    assert first <= record["onset_time_s"] <= record["fall_time_s"] <= 3.0
    assert record["time_since_push_s"] == pytest.approx(record["onset_time_s"] - first, abs=1e-6)
    for key in ("delta_G_max_onset", "qp_saturation_frac_onset", "Gamma_N_norm_max_onset"):
        assert record[key] is not None and record[key] >= 0.0
    json.dumps(record, allow_nan=False)  # JSON-safe: no NaN


def test_seed_is_the_same_episode_in_every_cell() -> None:
    """Seed k draws the same push times, directions and masses whatever the cell's push size."""
    grid = SweepGrid(mass_randomization=0.1, friction_range=(0.5, 1.0))
    a = sweep._randomization(grid, 50.0).draw(run_rng(7), grid.duration, -0.3)
    b = sweep._randomization(grid, 150.0).draw(run_rng(7), grid.duration, -1.5)
    np.testing.assert_array_equal(a.pushes.start_times, b.pushes.start_times)
    np.testing.assert_allclose(3.0 * a.pushes.forces, b.pushes.forces, rtol=1e-15)
    np.testing.assert_array_equal(a.mass_scale, b.mass_scale)
    assert a.friction == b.friction


def test_record_health_is_the_aggregate_of_its_ticks() -> None:
    """A record's health equals a direct tick-by-tick replay of the same simulation."""
    from etsc_gym.control.config import ControllerConfig
    from etsc_gym.control.march_config import MarchConfig
    from etsc_gym.sim.simulation import MarchSimulation
    from etsc_gym.study.sweep_report import cell_summary

    grid = SweepGrid(duration=2.0, pushes=(300.0,), mass_randomization=0.05)
    key = RunKey("kdc", -0.5, 300.0, 0)
    record = sweep.simulate_run(grid, key)
    assert record["error"] is None
    march = MarchConfig(duration=2.0, touchdown_velocity=-0.5)
    sim = MarchSimulation(ControllerConfig(kind="kdc"), march)
    sim.reset(march=march, draw=sweep._randomization(grid, 300.0).draw(run_rng(0), 2.0, -0.5))
    c = sim.controller
    c.torque_over_limit_peak = 0.0
    sat0 = c.torque_saturations
    sigma, kkt, iters = [], [], []
    for _ in range(round(2.0 / sim.dt)):
        if sim.control_step() is None:
            break
        sigma.append(c.task_jacobian_sigma_min())
        kkt.append(c.qp_kkt_residual())
        iters.append(c.qp_iterations)
    assert record["ticks"] == len(sigma)
    assert record["torque_saturation_frac"] == (c.torque_saturations - sat0) / len(sigma)
    assert record["torque_over_limit_max_Nm"] == c.torque_over_limit_peak
    assert record["task_jacobian_sigma_min"] == min(sigma) > 0
    assert record["qp_kkt_residual_max"] == max(kkt)
    assert record["qp_iterations_mean"] == pytest.approx(float(np.mean(iters)))
    # The cell's health over two runs: tick-weighted, extreme, total.
    other = {**record, "ticks": 10, "duration_s": 0.02, "torque_saturation_frac": 1.0}
    health = cell_summary([record, other])["health"]
    w = np.array([record["ticks"], 10.0])
    sat = np.array([record["torque_saturation_frac"], 1.0])
    assert health["torque_saturation_frac"] == pytest.approx(float(w @ sat / w.sum()))
    assert health["qp_fallbacks"] == 2 * record["qp_failures"]
    assert health["task_jacobian_sigma_min"] == record["task_jacobian_sigma_min"]
    # Records written before the health metrics: "-" in the report, no error.
    grid_json = SweepGrid(controllers=("kdc",), touchdown_velocities=(-0.5,), pushes=(300.0,))
    text = markdown({"grid": grid_json.to_json(), "records": [_fake_record(grid_json, key)]})
    assert "### max KKT residual" in text and "| -0.5 | 300 | - |" in text
