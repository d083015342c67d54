"""The per-CoM-limit tuning (etsc-gym tune --max-com-ratio R1 R2 ...) and the analytic front."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from etsc_gym.benchmark.agents import AnalyticAgent, parse_agent
from etsc_gym.benchmark.front import FrontSettings, limit_presets, run_front
from etsc_gym.benchmark.protocol import get_protocol
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.tune import TuneSettings, preset_action, preset_name, tune_limits
from etsc_gym.cli import main
from etsc_gym.control import presets
from etsc_gym.control.presets import GainPreset, load_preset, preset_names, write_preset
from etsc_gym.envs.march.spaces import GAIN_NAMES

RATIOS = (0.5, 1.0, 1.1, 1.25, 1.5)


def _use_preset_dir(monkeypatch: pytest.MonkeyPatch, directory: Path) -> None:
    """Make ``load_preset`` (the agents' and the env's) read presets from ``directory``."""
    import etsc_gym.benchmark.agents as agents

    patched = functools.partial(presets.load_preset, directory=directory)
    monkeypatch.setattr(presets, "load_preset", patched)
    monkeypatch.setattr(agents, "load_preset", patched)


def _replay(name: str, indices: list[int]) -> list[dict[str, Any]]:
    """The records of preset ``name`` (as ``--agent NAME``) on validation episodes."""
    agent = AnalyticAgent(presets.load_preset(name).controller, preset=name)
    records = run_agents(
        {name: agent},
        get_protocol("push-v1"),
        "validation",
        indices=indices,
        serial=True,
        progress=False,
    )
    return records[name]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[GainPreset, Path]]]:
    pytest.importorskip("optuna")
    pytest.importorskip("cmaes")
    out = tmp_path_factory.mktemp("tune")
    settings = TuneSettings(controller="osc", budget=2, episodes=2, gains=("all",))
    return out, tune_limits(settings, RATIOS, out, serial=True)


def test_multi_limit_tune_writes_one_named_preset_per_limit_with_its_record(
    tuned: tuple[Path, list[tuple[GainPreset, Path]]],
) -> None:
    """Each limit gets its own preset <controller>_tuned_c<100 R> holding its whole search."""
    out, results = tuned
    names = [p.name for p, _ in results]
    assert names == [
        "osc_tuned_c50",
        "osc_tuned_c100",
        "osc_tuned_c110",
        "osc_tuned_c125",
        "osc_tuned_c150",
    ]
    assert names == [preset_name("osc", r) for r in RATIOS]
    assert set(names) <= set(preset_names(out))
    for (preset, path), ratio in zip(results, RATIOS, strict=True):
        data = json.loads(path.read_text())
        assert data["name"] == preset.name and path == out / f"{preset.name}.json"
        s = data["search"]
        assert s["settings"]["max_com_ratio"] == ratio and s["complete"]
        assert s["searched_gains"] == list(GAIN_NAMES)
        assert len(s["trials"]) == 2 and s["trials"][0]["action"] == [0.0] * 10
        assert s["best"]["objective"] == min(t["objective"] for t in s["trials"])
        assert s["best"]["action"] == s["trials"][s["best_trial"]]["action"]
        assert list(preset.action) == s["preset_action"]
        assert s["preset_action"] == list(preset_action("osc", s["best"]["action"]))
        assert preset.action[8:] == (0.0, 0.0) and s["inert_gains"] == ["kd_null", "ki_null"]
        assert s["limits_searched_together"] == list(RATIOS)
        assert "--gains all --max-com-ratio 0.5 1 1.1 1.25 1.5" in s["command"]
    # the nominal gains and the first CMA-ES sample are the same at every limit: run once
    assert results[0][0].search is not None
    assert results[0][0].search["evaluations"]["run"] == 2


def test_each_limit_winner_respects_its_limit_or_is_the_recorded_nominal_fallback(
    tuned: tuple[Path, list[tuple[GainPreset, Path]]],
) -> None:
    """A winner's CoM error is within R of nominal, or it is the nominal fallback, recorded."""
    _, results = tuned
    for preset, _ in results:
        s = preset.search
        assert s is not None
        nominal, best = s["nominal"], s["best"]
        ratio = best["com_error_rms_m"] / nominal["com_error_rms_m"]
        if s["outcome"] == "nominal_fallback":
            assert s["best_trial"] == 0 and not any(preset.action)
            assert all(
                t["com_error_rms_m"] > s["settings"]["max_com_ratio"] * nominal["com_error_rms_m"]
                for t in s["trials"]
            )
        else:
            assert ratio <= s["settings"]["max_com_ratio"]
            assert (s["outcome"] == "nominal") == (s["best_trial"] == 0)
    # R = 0.5 admits not even the nominal gains
    assert (
        results[0][0].search is not None and results[0][0].search["outcome"] == "nominal_fallback"
    )


def test_each_tuned_preset_replays_its_recorded_score_bitwise(
    tuned: tuple[Path, list[tuple[GainPreset, Path]]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--agent <preset> through the benchmark runner gives the record's episodes bitwise."""
    out, results = tuned
    _use_preset_dir(monkeypatch, out)
    for preset, _ in results:
        s = preset.search
        assert s is not None
        records = _replay(preset.name, s["episode_indices"])
        assert [r["index"] for r in records] == s["episode_indices"]
        got = [
            {"index": r["index"], "fell": r["fell"], "com_error_rms_m": r["com_error_rms_m"]}
            for r in records
        ]
        assert got == s["best"]["per_episode"]
        com = sum(r["com_error_rms_m"] for r in records) / len(records)
        assert com == s["best"]["com_error_rms_m"]
        assert sum(r["fell"] for r in records) == s["best"]["falls"]
    # the winners here are nominal: a preset of the moved sample replays it just as bitwise
    rows = [
        json.loads(line)["row"] for line in (out / "evaluations.jsonl").read_text().splitlines()
    ]
    moved = [r for r in rows if any(r["action"])]
    assert moved and any(r["action"][8:] != [0.0, 0.0] for r in moved)  # kd_null, ki_null too
    for k, row in enumerate(moved):
        name = f"osc_tuned_c{900 + k}"
        write_preset(GainPreset(name, "osc", preset_action("osc", row["action"])), out)
        indices = [e["index"] for e in row["per_episode"]]
        got = [
            {"index": r["index"], "fell": r["fell"], "com_error_rms_m": r["com_error_rms_m"]}
            for r in _replay(name, indices)
        ]
        assert got == row["per_episode"]


def test_a_rerun_into_the_same_out_resumes_without_running_an_episode(
    tuned: tuple[Path, list[tuple[GainPreset, Path]]],
) -> None:
    """Re-running the command reuses every evaluation and gives the same searches."""
    out, results = tuned
    settings = TuneSettings(controller="osc", budget=2, episodes=2, gains=("all",))
    again = tune_limits(settings, RATIOS, out, serial=True)
    for (a, _), (b, _) in zip(results, again, strict=True):
        assert a.search is not None and b.search is not None
        assert a.action == b.action and a.search["trials"] == b.search["trials"]
        assert b.search["evaluations"]["run"] == 0
    assert (out / "tune.log").read_text().count("done in") == 2


def test_gains_option_rejects_unknown_names_listing_the_valid_ones(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--gains with an unknown gain name exits 2 naming it and every valid name."""
    assert main(["tune", "--controller", "osc", "--gains", "kp_com", "kp_foo", "--serial"]) == 2
    err = capsys.readouterr().err
    assert "kp_foo" in err and "'all'" in err and all(g in err for g in GAIN_NAMES)
    for bad in (("kp_com", "kp_com"), ("all", "kp_com"), ()):
        with pytest.raises(ValueError, match="--gains"):
            TuneSettings(controller="osc", gains=bad)
    assert TuneSettings(controller="osc", gains=("kd_com", "kp_com")).gains == ("kp_com", "kd_com")
    assert TuneSettings(controller="osc", gains=("all",)).gains == GAIN_NAMES


def test_a_preset_name_for_an_unknown_limit_is_not_registered() -> None:
    """osc_tuned_c<N> exists only for the limits tuned: another N is no preset nor agent."""
    shipped = limit_presets("osc")
    assert "osc_tuned_c130" not in preset_names() and "osc_tuned_c130" not in shipped
    with pytest.raises(ValueError, match="unknown gains preset 'osc_tuned_c130'"):
        load_preset("osc_tuned_c130")
    with pytest.raises(ValueError, match="unknown agent 'osc_tuned_c130'"):
        parse_agent("osc_tuned_c130")
    assert preset_name("osc", 1.3) == "osc_tuned_c130"
    with pytest.raises(ValueError, match=r"multiple of 0\.01"):
        preset_name("osc", 1.255)
    for name, limit in shipped.items():  # the shipped ones are agents (etsc-gym benchmark)
        assert preset_name("osc", limit) == name
        _, agent = parse_agent(name)
        assert agent.env_kwargs() == {"gains_preset": name}


@pytest.mark.parametrize("name", list(limit_presets("osc")))
def test_shipped_front_preset_replays_its_record_bitwise(name: str) -> None:
    """A shipped osc_tuned_c<N> gives its record's first two episodes bitwise as --agent."""
    s = load_preset(name).search
    assert s is not None and s["complete"]
    expected = s["best"]["per_episode"][:2]
    records = _replay(name, [e["index"] for e in expected])
    got = [
        {"index": r["index"], "fell": r["fell"], "com_error_rms_m": r["com_error_rms_m"]}
        for r in records
    ]
    assert got == expected


def _bootstrap(x: np.ndarray) -> list[float]:
    if np.all(x == x[0]):
        return [float(x.mean())] * 2
    res = stats.bootstrap(
        (x,), np.mean, n_resamples=2000, method="percentile", random_state=np.random.default_rng(0)
    )
    return [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def test_front_json_matches_a_direct_computation_from_the_records(
    tmp_path: Path,
) -> None:
    """front.json's falls, Wilson interval, CoM mean and paired diff equal the records'."""
    directory = tmp_path / "presets"
    for name, a in (("osc_tuned_c110", 0.25), ("osc_tuned_c150", -0.5), ("osc_tuned", 0.1)):
        action = tuple(a if g in ("kp_base", "kd_base") else 0.0 for g in GAIN_NAMES)
        write_preset(GainPreset(name=name, controller="osc", action=action), directory)
    settings = FrontSettings(controller="osc", limit=6, directory=directory)
    out, episodes = tmp_path / "front", tmp_path / "episodes"
    front, paths = run_front(settings, out, episodes_out=episodes, serial=True, progress=False)
    assert {p.name for p in paths} >= {"front.json", "front.md", "scorecard.json"}
    data = json.loads((out / "front.json").read_text())
    assert data == json.loads(json.dumps(front))
    assert [p["name"] for p in data["points"]] == ["osc", "osc_tuned_c110", "osc_tuned_c150"]
    records = {
        p["name"]: json.loads((episodes / "episodes" / f"{p['name']}.json").read_text())["records"]
        for p in data["points"]
    }
    ref = np.array([r["fell"] for r in records["osc"]], dtype=float)
    for p in data["points"]:
        recs = records[p["name"]]
        fell = np.array([r["fell"] for r in recs], dtype=float)
        k, n = int(fell.sum()), len(recs)
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert (p["falls"], p["episodes"], p["fall_rate"]) == (k, n, k / n) and n == 6
        assert p["fall_rate_ci"] == pytest.approx([ci.low, ci.high], abs=1e-12)
        assert p["com_error_rms_m"] == pytest.approx(
            np.mean([r["com_error_rms_m"] for r in recs]), rel=1e-12
        )
        if p["kind"] == "nominal":
            assert p["limit"] is None and p["paired"] is None and p["moved_gains"] == {}
            continue
        assert p["limit"] == {"osc_tuned_c110": 1.1, "osc_tuned_c150": 1.5}[p["name"]]
        preset = load_preset(p["name"], directory)
        assert p["action"] == list(preset.action)
        assert p["gains"] == {g: getattr(preset.gains(), g) for g in GAIN_NAMES}
        assert set(p["moved_gains"]) == {"kp_base", "kd_base"}
        assert p["paired"]["falls_diff"] == pytest.approx(float((fell - ref).mean()), abs=1e-12)
        assert p["paired"]["falls_diff_ci"] == pytest.approx(_bootstrap(fell - ref), abs=1e-12)
    xy = {p["name"]: (p["fall_rate"], p["com_error_rms_m"]) for p in data["points"]}
    for name in xy:
        dominated = any(
            xy[m][0] <= xy[name][0] and xy[m][1] <= xy[name][1] and xy[m] != xy[name] for m in xy
        )
        assert (name in data["non_dominated"]) == (not dominated)
