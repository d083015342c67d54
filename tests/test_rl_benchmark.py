"""RL on the benchmark: the training distribution, P(improvement), the smoke experiment."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from etsc_gym.benchmark.protocol import RandomPush, ScheduledPush, get_protocol
from etsc_gym.benchmark.scorecard import probability_of_improvement

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
PROTOCOL = get_protocol("push-v1")


def test_training_pushes_cover_the_grid_ranges() -> None:
    """Drawn training pushes span the grid's impulses, all directions and the onset window."""
    rand = PROTOCOL.training_randomization()
    rng = np.random.default_rng(0)
    impulses, angles, onsets = [], [], []
    for _ in range(400):
        draw = rand.draw(rng, PROTOCOL.episode_duration, -0.5)
        assert len(draw.pushes) == 1 and draw.pushes.duration == PROTOCOL.push_duration
        force = draw.pushes.forces[0]
        assert force[2] == 0.0
        impulses.append(float(np.hypot(force[0], force[1])) * PROTOCOL.push_duration)
        angles.append(math.degrees(math.atan2(force[1], force[0])) % 360.0)
        onsets.append(float(draw.pushes.start_times[0]))
    lo, hi = PROTOCOL.impulses_Ns[0], PROTOCOL.impulses_Ns[-1]
    first = min(PROTOCOL.onset_time(p) for p in PROTOCOL.phases)
    last = max(PROTOCOL.onset_time(p) for p in PROTOCOL.phases)
    assert lo - 1e-9 <= min(impulses) < lo + 0.5 and hi - 0.5 < max(impulses) <= hi + 1e-9
    assert first <= min(onsets) < first + 0.05 and last - 0.05 < max(onsets) <= last
    sectors = np.histogram(angles, bins=PROTOCOL.directions, range=(0.0, 360.0))[0]
    assert sectors.min() > 0.5 * 400 / PROTOCOL.directions  # every grid direction's sector
    # Each grid cell's (impulse, onset) lies inside the drawn ranges.
    for j, _, phase in PROTOCOL.cells():
        assert min(impulses) - 0.5 <= j <= max(impulses) + 0.5
        assert min(onsets) - 0.05 <= PROTOCOL.onset_time(phase) <= max(onsets) + 0.05


def test_training_draw_is_the_protocols_otherwise() -> None:
    """Masses and friction are drawn as in a protocol episode (same generator, same values)."""
    rand = PROTOCOL.training_randomization()
    episode = PROTOCOL.episodes("validation")[0]
    sched = PROTOCOL.randomization(episode)
    assert isinstance(rand, RandomPush) and isinstance(sched, ScheduledPush)
    for seed in range(5):
        a = rand.draw(np.random.default_rng(seed), PROTOCOL.episode_duration, -0.5)
        b = sched.draw(np.random.default_rng(seed), PROTOCOL.episode_duration, -0.5)
        assert a.mass_scale is not None and b.mass_scale is not None
        assert np.array_equal(a.mass_scale, b.mass_scale) and a.friction == b.friction
        assert a.touchdown_velocity == b.touchdown_velocity


def test_training_env_is_the_protocol_env() -> None:
    """A protocol run's env has the protocol's kwargs and its training draw; misuse raises."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.train import TrainConfig

    config = TrainConfig(
        env_id="ETSCMarch-v0",
        protocol="push-v1",
        action_mode="gains",
        controller="osc",
        env_kwargs={"com_weight": 2.0, "observation_history": 2},
    )
    env = config.make_env()
    try:
        inner: Any = env.unwrapped
        for key, value in PROTOCOL.env_kwargs().items():
            got = getattr(inner, key)
            assert (tuple(got) if isinstance(got, tuple) else got) == value
        assert inner.randomization == PROTOCOL.training_randomization()
        assert inner.observation_history == 2 and inner.weights["com"] == 2.0
        _, info = env.reset(seed=7)
        params = info["episode_params"]
        assert np.shape(params["push_start_times"]) == (1,)
        assert np.shape(params["push_forces"]) == (1, 3)
    finally:
        env.close()
    with pytest.raises(ValueError, match="set by the protocol"):
        TrainConfig(env_id="ETSCMarch-v0", protocol="push-v1", env_kwargs={"push_force": 1.0})
    with pytest.raises(ValueError, match="must be 'ETSCMarch-v0'"):
        TrainConfig(env_id="ETSCMarchPush-v0", protocol="push-v1")
    with pytest.raises(ValueError, match="below the splits"):
        TrainConfig(env_id="ETSCMarch-v0", protocol="push-v1", seed=999_999)
    with pytest.raises(ValueError, match="unknown protocol"):
        TrainConfig(env_id="ETSCMarch-v0", protocol="push-v0")


@pytest.mark.parametrize("seed", range(6))
def test_probability_of_improvement_is_mann_whitney(seed: int) -> None:
    """P(X > Y) is the mean over tasks of scipy's Mann-Whitney U / (m n); its interval holds it."""
    rng = np.random.default_rng(seed)
    m, k, tasks = int(rng.integers(2, 5)), int(rng.integers(1, 4)), int(rng.integers(1, 7))
    x = rng.integers(0, 3, size=(m, tasks)) / 2.0  # survival rates of 2-episode cells: ties
    y = rng.integers(0, 3, size=(k, tasks)) / 2.0
    direct = np.mean(
        [stats.mannwhitneyu(x[:, t], y[:, t]).statistic / (m * k) for t in range(tasks)]
    )
    point, ci = probability_of_improvement(x, y, n_resamples=200)
    assert point == pytest.approx(direct, abs=1e-12)
    assert 0.0 <= ci[0] <= point <= ci[1] <= 1.0


def test_probability_of_improvement_extremes() -> None:
    """Always better: 1; always worse: 0; identical: 1/2; mismatched tasks raise."""
    hi, lo = np.ones((3, 4)), np.zeros((1, 4))
    assert probability_of_improvement(hi, lo)[0] == 1.0
    assert probability_of_improvement(lo, hi)[0] == 0.0
    assert probability_of_improvement(hi, hi)[0] == 0.5
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.ones((2, 3)), np.ones((2, 4)))


@pytest.mark.parametrize("name", sorted(p.name for p in EXPERIMENTS.glob("rl_benchmark*.json")))
def test_shipped_benchmark_configs_are_valid(name: str) -> None:
    """The benchmark experiment configs construct and round-trip; the real one is the issue's."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.experiment_config import ExperimentConfig

    config = ExperimentConfig.from_json(EXPERIMENTS / name)
    assert config.protocol == "push-v1" and config.train["protocol"] == "push-v1"
    assert ExperimentConfig(**config.to_json()) == config
    if name == "rl_benchmark.json":
        assert len(config.seeds) == 3 and config.train["timesteps"] >= 1_000_000
        assert config.train["checkpoint_every"] == 100_000 and config.validation_limit == 160
        assert config.test_limit is None
        assert {s["preset"] for s in config.references.values()} == {
            "kdc_tuned",
            "idc_tuned",
            "osc_tuned",
            "osc_full_tuned",
        }
    full_runs = ("rl_benchmark_residual.json", "rl_benchmark_residual_l300.json")
    if name in (*full_runs, "rl_benchmark_gains_budget.json"):
        from etsc_gym.benchmark.front import limit_presets

        assert len(config.seeds) == 3 and config.train["timesteps"] >= 1_000_000
        assert config.train["action_mode"] == ("residual" if name in full_runs else "gains")
        assert config.train["com_budget"] > 0 and config.validation_limit == 160
        assert config.test_limit is None
        assert set(config.front) == {"osc", *limit_presets("osc")}  # the whole front


DOCS_RL = EXPERIMENTS.parent / "docs" / "rl"
STORED_SUMMARIES = sorted(
    p.parent.name for p in DOCS_RL.glob("*/summary.json") if "store" in json.loads(p.read_text())
)


@pytest.mark.parametrize("name", STORED_SUMMARIES)
def test_committed_summary_follows_from_its_store(name: str) -> None:
    """A committed summary's selections and verdicts follow from its store's curves and CIs."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.experiment_store import stored_run
    from etsc_gym.rl.selection import select_policy

    summary = json.loads((DOCS_RL / name / "summary.json").read_text())
    store = EXPERIMENTS.parent / summary["store"]["dir"]
    limit = summary["selection"]["com_limit_m"]
    assert limit == summary["best_analytic_agent"]["validation"]["com_error_rms_m"]
    for seed in summary["seeds"]:
        run = stored_run(store, seed["seed"])
        rows = json.loads((run / "curve.json").read_text())["rows"]
        curve = seed["learning_curve"]
        assert [{k: r[k] for k in c} for r, c in zip(rows, curve, strict=True)] == curve
        assert select_policy(rows, limit) == seed["selected"]
        assert (run / seed["selected"]["path"]).is_file()
        fewer = seed["paired_falls_vs_best"]["ci"][1] < 0
        com_ok = seed["paired_com_error_common_vs_best_m"]["ci"][0] <= 0
        assert (seed["fewer_falls_resolved"], seed["com_not_resolvably_worse"]) == (fewer, com_ok)
        for point in seed["vs_front"].values():
            better = point["com_error_common_m"]["ci"][0] > 0
            assert point["met"] == (point["falls_diff_ci"][1] < 0 or better)
        front_met = all(p["met"] for p in seed["vs_front"].values())
        assert seed["target_met"] == (fewer and com_ok and front_met)
    every = all(s["target_met"] for s in summary["seeds"])
    assert summary["target_met_every_seed"] == every
    above = summary["aggregate"]["prob_improvement_ci"][0] > 0.5
    assert summary["target_met"] == (every and above)


def test_fresh_protocol_has_seeds_no_split_uses() -> None:
    """experiments/fresh_test.py's episodes: the test grid on seeds disjoint from every split's."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fresh_test", EXPERIMENTS / "fresh_test.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    base = get_protocol("push-v1")
    fresh = module.fresh_protocol(base, 3_000_000)
    new, old = fresh.episodes("test"), base.episodes("test")
    assert [(e.cell, e.impulse_Ns, e.direction_deg, e.phase) for e in new] == [
        (e.cell, e.impulse_Ns, e.direction_deg, e.phase) for e in old
    ]
    used = {e.seed for split in ("validation", "test") for e in base.episodes(split)}
    assert not used & {e.seed for e in new} and min(e.seed for e in new) >= base.min_split_seed()
    for overlapping in (2_000_100, 999_000, 10):
        with pytest.raises(ValueError, match="seed base"):
            module.fresh_protocol(base, overlapping)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.experiment import run_experiment
    from etsc_gym.rl.experiment_config import ExperimentConfig

    out = tmp_path_factory.mktemp("rl_benchmark")
    config = ExperimentConfig.from_json(EXPERIMENTS / "rl_benchmark_smoke.json")
    run_experiment(config, out, backend="serial")
    data: dict[str, Any] = json.loads((out / "summary.json").read_text())
    data["_out"] = str(out)
    return data


def test_smoke_summary_keys(smoke: dict[str, Any]) -> None:
    """summary.json has the classic keys plus the protocol, budget, best agent and aggregate."""
    for key in (
        "env_id",
        "env_kwargs",
        "test_episodes",
        "test_seed",
        "validation_episodes",
        "validation_seed",
        "baselines",
        "seeds",
        "target_met_every_seed",
        "references",
        "beats_references_every_seed",
        "config",
        "parallel",
        "compute_backend",
        "timings_s",
        "protocol",
        "protocol_version",
        "timesteps_per_seed",
        "best_analytic_agent",
        "aggregate",
    ):
        assert key in smoke, key
    assert set(smoke["timings_s"]) >= {"train_s", "curve_s", "test_s", "report_s"}
    assert smoke["protocol"] == "push-v1" and smoke["timesteps_per_seed"] == 512
    config = smoke["config"]
    assert smoke["test_episodes"] == config["test_limit"]
    assert smoke["validation_episodes"] == config["validation_limit"]
    out = Path(smoke["_out"])
    for f in ("summary.md", "learning_curves.png", "test_falls.png"):
        assert (out / f).is_file(), f


def test_smoke_curve_and_selection(smoke: dict[str, Any]) -> None:
    """One curve point per checkpoint; the selected one is the validation-best under the rule."""
    from etsc_gym.rl.benchmark_experiment import curve_trend
    from etsc_gym.rl.selection import select_policy

    limit = smoke["selection"]["com_limit_m"]
    for row in smoke["seeds"]:
        ckpts = sorted((Path(row["run"]) / "checkpoints").glob("model_*_steps.zip"))
        assert len(row["learning_curve"]) == len(ckpts) == 2
        assert [r["steps"] for r in row["learning_curve"]] == [256, 512]
        assert all(r["episodes"] == smoke["validation_episodes"] for r in row["learning_curve"])
        assert row["selected"] == select_policy(row["validation"], limit)
        assert row["curve_trend"] == curve_trend(row["learning_curve"])
        held = [r for r in row["validation"] if limit is None or r["com_error_rms_m"] <= limit]
        assert row["selected"]["falls"] == min(r["falls"] for r in held or row["validation"])


def test_smoke_best_agent_and_aggregate(smoke: dict[str, Any]) -> None:
    """The best analytic agent is the validation-best candidate; P(improvement) is in its CI."""
    refs = smoke["references"]
    best = smoke["best_analytic_agent"]
    key = {
        n: (r["validation"]["falls"], r["validation"]["com_error_rms_m"]) for n, r in refs.items()
    }
    assert best["name"] == min(key, key=key.__getitem__)
    assert set(refs) == {"osc", "osc_tuned"}
    agg = smoke["aggregate"]
    p, (lo, hi) = agg["prob_improvement"], agg["prob_improvement_ci"]
    assert 0.0 <= lo <= p <= hi <= 1.0
    assert agg["prob_improvement_tasks"] >= 1 and agg["reference"] == best["name"]
    for row in smoke["seeds"]:
        assert row["best_baseline"] == best["name"]
        assert row["target_met"] == (
            row["fewer_falls_resolved"] and row["com_not_resolvably_worse"] and row["front_met"]
        )
        assert row["paired_vs_best"]["episodes"] == smoke["test_episodes"]


def test_smoke_front_verdicts_are_the_paired_scores_of_the_test_records(
    smoke: dict[str, Any],
) -> None:
    """Each seed's verdict against each front point is front_verdict of their test records."""
    from etsc_gym.benchmark.runner import safe_name
    from etsc_gym.benchmark.scorecard import paired_scores
    from etsc_gym.rl.benchmark_experiment import POLICY_PREFIX, front_verdict

    front = smoke["config"]["front"]
    assert front == ["osc", "osc_tuned"] and set(smoke["front"]["points"]) == set(front)
    test_dir = Path(smoke["_out"]) / "test" / "episodes"

    def load_records(folder: Path, name: str) -> list[dict[str, Any]]:
        records: list[dict[str, Any]] = json.loads(
            (folder / f"{safe_name(name)}.json").read_text()
        )["records"]
        return records[: smoke["test_episodes"]]

    for row in smoke["seeds"]:
        assert set(row["vs_front"]) == set(front)
        mine = load_records(test_dir, f"{POLICY_PREFIX}{row['seed']}")
        for point in front:
            expected = front_verdict(paired_scores(mine, load_records(test_dir, point), point))
            assert row["vs_front"][point] == expected
        assert row["front_met"] == all(v["met"] for v in row["vs_front"].values())
    best = smoke["best_analytic_agent"]["name"]
    for point in front:
        met = all(r["vs_front"][point]["met"] for r in smoke["seeds"])
        assert smoke["front"]["points"][point]["met_every_seed"] == met
        if point != best:
            assert smoke["beats_references_every_seed"][point] == met
    # The best analytic agent keeps the every-seed target even when it is a front point.
    assert smoke["beats_references_every_seed"][best] == smoke["target_met_every_seed"]
    assert (Path(smoke["_out"]) / "front_position.png").is_file()


def _records(falls: list[bool], com: list[float]) -> list[dict[str, Any]]:
    """Episode records with these falls and CoM errors [m], the other metrics 0."""
    from etsc_gym.benchmark.scorecard import METRICS

    return [
        {"index": i, "fell": f, **{k: 0.0 for k, *_ in METRICS}, "com_error_rms_m": c}
        for i, (f, c) in enumerate(zip(falls, com, strict=True))
    ]


def test_front_verdict_is_fewer_falls_or_a_resolvably_better_point() -> None:
    """Met iff the falls are resolvably fewer or the point tracks resolvably better when both up."""
    from etsc_gym.benchmark.scorecard import paired_scores
    from etsc_gym.rl.benchmark_experiment import front_verdict

    n = 60
    rng = np.random.default_rng(3)
    base = list(0.005 + 0.001 * rng.random(n))
    point_falls = [i % 2 == 0 for i in range(n)]  # the point falls on half the episodes
    # The policy falls on none: fewer falls, resolved.
    v = front_verdict(paired_scores(_records([False] * n, base), _records(point_falls, base), "p"))
    assert v["fewer_falls_resolved"] and v["met"] and v["falls_diff"] == -0.5
    # The same falls, the policy 2 mm worse on every episode both survive: the point is exempt.
    worse = [c + 0.002 for c in base]
    v = front_verdict(paired_scores(_records(point_falls, worse), _records(point_falls, base), "p"))
    assert not v["fewer_falls_resolved"] and v["point_com_resolvably_better"] and v["met"]
    assert v["com_error_common_m"]["episodes"] == n // 2
    assert v["com_error_common_m"]["diff"] == pytest.approx(0.002)
    # The same falls and the policy 2 mm better: neither, so not met.
    better = _records(point_falls, [c - 0.002 for c in base])
    v = front_verdict(paired_scores(better, _records(point_falls, base), "p"))
    assert not v["fewer_falls_resolved"] and not v["point_com_resolvably_better"]
    assert not v["met"]


def test_budget_trajectory_thins_and_averages_budget_csv(tmp_path: Path) -> None:
    """budget_trajectory keeps <= BUDGET_ROWS + 1 rows with the last, and the last tenth's means."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.benchmark_experiment import BUDGET_ROWS, budget_trajectory
    from etsc_gym.rl.budget import BUDGET_COLUMNS, BUDGET_FILE

    assert budget_trajectory(tmp_path, 0.005) is None  # no file
    rows = [(512 * (k + 1), 0.1 * k, 0.004 + 1e-5 * k, 0.0, 0.0) for k in range(257)]
    text = ",".join(BUDGET_COLUMNS) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows)
    (tmp_path / BUDGET_FILE).write_text(text)
    assert budget_trajectory(tmp_path, None) is None  # no budget
    b = budget_trajectory(tmp_path, 0.005)
    assert b is not None and b["updates"] == 257 and b["budget_m"] == 0.005
    assert len(b["trajectory"]) <= BUDGET_ROWS + 1
    assert b["trajectory"][-1] == {"steps": 512 * 257, "lambda": 25.6, "cost_m": rows[-1][2]}
    tail = rows[-25:]
    assert b["last_tenth_mean_lambda"] == pytest.approx(np.mean([r[1] for r in tail]))
    assert b["last_tenth_mean_cost_m"] == pytest.approx(np.mean([r[2] for r in tail]))
    assert b["final_lambda"] == b["max_lambda"] == 25.6


def test_smoke_policy_ships_and_replays_its_episode(smoke: dict[str, Any], tmp_path: Path) -> None:
    """A policy shipped from the smoke run replays its documented test episode bit for bit."""
    from etsc_gym.rl.export import export_policy
    from etsc_gym.rl.shipped import benchmark_note, replay_documented_episode

    out = Path(smoke["_out"])
    row = smoke["seeds"][0]
    note = benchmark_note(out, smoke, row["seed"])
    episode = note["documented_episode"]
    assert note["protocol"] == "push-v1" and episode["split"] == "test"
    assert episode["baseline"]["agent"] == smoke["best_analytic_agent"]["name"]
    assert 0 <= episode["index"] < smoke["test_episodes"]
    dest = export_policy(Path(row["run"]) / row["selected"]["path"], tmp_path / "p", note=note)
    documented, record = replay_documented_episode(dest)
    assert documented == episode
    for key in ("return", "length", "fell"):
        assert record[key] == episode["policy"][key], key
    with pytest.raises(ValueError, match="not one of the experiment's seeds"):
        benchmark_note(out, smoke, 99)


#: The policies a benchmark experiment selected and shipped (their policy.json has a protocol).
SHIPPED_BENCHMARK = sorted(
    p.parent.name
    for p in (EXPERIMENTS.parent / "examples" / "policies").glob("*/policy.json")
    if "protocol" in json.loads(p.read_text())
)


@pytest.mark.parametrize("name", SHIPPED_BENCHMARK)
def test_shipped_benchmark_policy_replays_its_episode(name: str) -> None:
    """A shipped benchmark policy replays its documented push-v1 test episode as measured.

    Length and fall exactly, the return to 1 % relative: the episode is a deterministic
    function of the seed, the policy and the compute backend, the policy's actions are the same
    bits on every x86-64 CPU (etsc_gym.policy.MlpPolicy, with which the note was measured), and
    1 % leaves room for another compiler's build of the native module while any change of
    behaviour (a fall ends the episode early and costs its remaining steps' reward) fails.
    """
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("etsc_gym._native")
    from etsc_gym.rl.shipped import replay_documented_episode

    documented, record = replay_documented_episode(
        EXPERIMENTS.parent / "examples" / "policies" / name
    )
    assert record["length"] == documented["policy"]["length"]
    assert record["fell"] == documented["policy"]["fell"]
    assert record["return"] == pytest.approx(documented["policy"]["return"], rel=1e-2)


def test_replay_needs_a_benchmark_note(tmp_path: Path) -> None:
    """Replaying a directory without a note, or with a protocol-less note, is a clear error."""
    from etsc_gym.rl.shipped import replay_documented_episode

    with pytest.raises(FileNotFoundError, match="not a shipped policy directory"):
        replay_documented_episode(tmp_path)
    (tmp_path / "policy.json").write_text(json.dumps({"env_id": "ETSCMarchPushHard-v0"}))
    with pytest.raises(ValueError, match="documents no benchmark episode"):
        replay_documented_episode(tmp_path)


def test_curve_trend_recovers_a_known_slope() -> None:
    """On a noiseless linear curve the Theil-Sen slope is exact; flat halves give 0; tau is -1."""
    from etsc_gym.rl.benchmark_experiment import curve_trend

    steps = range(100_000, 1_100_000, 100_000)
    falls = [60 - 4 * k for k in range(5)] + [44] * 5  # -2.5 pp per 1e5 steps, then flat
    curve = [{"steps": n, "falls": f, "episodes": 160} for n, f in zip(steps, falls, strict=True)]
    first = curve_trend(curve[:5])["whole"]
    assert first is not None
    assert first["pp_per_1e5_steps"] == pytest.approx(-2.5)
    assert first["ci95"][0] <= -2.5 <= first["ci95"][1]
    trend = curve_trend(curve)
    assert trend["second_half"] == {"pp_per_1e5_steps": 0.0, "ci95": [0.0, 0.0], "points": 6}
    assert trend["kendall_falls_vs_steps"]["tau"] < -0.8
    assert curve_trend(curve[:5])["kendall_falls_vs_steps"]["tau"] == pytest.approx(-1.0)
    assert curve_trend(curve[:2]) == {
        "whole": None,
        "second_half": None,
        "kendall_falls_vs_steps": None,
    }


def test_bad_benchmark_configs_are_clear_errors() -> None:
    """Protocol-only keys without a protocol, unknown presets and protocols raise by name."""
    pytest.importorskip("stable_baselines3")
    from etsc_gym.rl.experiment_config import ExperimentConfig

    train = {"env_id": "ETSCMarch-v0", "timesteps": 8}
    with pytest.raises(ValueError, match="needs `protocol`"):
        ExperimentConfig(train=train, validation_limit=8)
    with pytest.raises(ValueError, match="needs the config's `protocol`"):
        ExperimentConfig(train=train, references={"t": {"preset": "osc_tuned"}})
    with pytest.raises(ValueError, match="preset must be one of"):
        ExperimentConfig(train=train, protocol="push-v1", references={"t": {"preset": "nope"}})
    with pytest.raises(ValueError, match="unknown protocol"):
        ExperimentConfig(train=train, protocol="push-v9")
    with pytest.raises(ValueError, match="differs from"):
        ExperimentConfig(train={**train, "protocol": "other"}, protocol="push-v1")
    with pytest.raises(ValueError, match="test_limit must be an int >= 2"):
        ExperimentConfig(train=train, protocol="push-v1", test_limit=1)


def test_ppo_settings_reach_the_model() -> None:
    """The Zoo's PPO settings of the config (clip, entropy, value, grad norm, ReLU) reach SB3."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from etsc_gym.rl.experiment_config import ExperimentConfig
    from etsc_gym.rl.train import build_model, config_from_dict

    config = ExperimentConfig.from_json(EXPERIMENTS / "rl_benchmark.json")
    train = config_from_dict(config.train)
    vec = DummyVecEnv([train.make_env])
    try:
        model: Any = build_model(train, vec, log_dir=None)
        assert model.clip_range(1.0) == train.clip_range == 0.3
        assert model.ent_coef == train.ent_coef and model.vf_coef == train.vf_coef
        assert model.max_grad_norm == train.max_grad_norm == 2.0
        acts = {type(m) for m in model.policy.mlp_extractor.modules()}
        assert torch.nn.ReLU in acts and torch.nn.Tanh not in acts
        assert model.policy.ortho_init is False
    finally:
        vec.close()
    with pytest.raises(ValueError, match="activation"):
        config_from_dict({**config.train, "activation": "gelu"})
    with pytest.raises(ValueError, match="clip_range"):
        config_from_dict({**config.train, "clip_range": 0})
