"""The push-recovery benchmark: protocol, agents, runner, scorecard, presets and the commands."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import etsc_gym  # noqa: F401  (registers the envs)
from etsc_gym.benchmark import runner
from etsc_gym.benchmark.agents import (
    Agent,
    AnalyticAgent,
    CallableAgent,
    PolicyAgent,
    parse_agent,
    seed_groups,
)
from etsc_gym.benchmark.protocol import (
    PROTOCOLS,
    REALISM_KWARGS,
    SPLITS,
    Protocol,
    ScheduledPush,
    get_protocol,
)
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.scorecard import (
    build_scorecard,
    critical_impulse,
    group_scores,
    markdown,
    wilson,
)
from etsc_gym.cli import main
from etsc_gym.control.presets import load_preset, preset_names, robot_nominal_gains
from etsc_gym.envs.march.spaces import gains_from_action
from etsc_gym.robots import has_example_robot_data
from etsc_gym.sim.health import HEALTH_COLUMNS
from etsc_gym.sim.randomization import Randomization

PUSH = get_protocol("push-v1")
REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ protocol
#: Every registered protocol: push-v1's protocol tests run on each (the robot ones too).
ALL_PROTOCOLS = sorted(PROTOCOLS)
#: The robot protocols' episodes need the robots extra (G1 and Talos models).
needs_robot_data = pytest.mark.skipif(
    not has_example_robot_data(), reason="G1 and Talos need the robots extra"
)


@pytest.mark.parametrize("name", ALL_PROTOCOLS)
def test_grid_and_seeds_are_deterministic(name: str) -> None:
    """The episode list of each split is the same from a new Protocol and on every call."""
    proto = get_protocol(name)
    again = Protocol(
        **{f.name: getattr(proto, f.name) for f in dataclasses.fields(proto) if f.init}
    )
    for split in SPLITS:
        assert proto.episodes(split) == proto.episodes(split) == again.episodes(split)


@pytest.mark.parametrize("name", ALL_PROTOCOLS)
def test_every_cell_has_its_seeds_and_seeds_are_unique_within_a_split(name: str) -> None:
    """Each grid cell appears seeds_per_cell times per split, with distinct seeds."""
    proto = get_protocol(name)
    for split in SPLITS:
        episodes = proto.episodes(split)
        k = dict(proto.seeds_per_cell)[split]
        cells = [e.cell for e in episodes]
        assert sorted(cells) == sorted(list(range(proto.n_cells)) * k)
        assert len({e.seed for e in episodes}) == len(episodes)
        assert [e.index for e in episodes] == list(range(len(episodes)))
        for e in episodes:
            assert proto.cells()[e.cell] == (e.impulse_Ns, e.direction_deg, e.phase)


@pytest.mark.parametrize("name", ALL_PROTOCOLS)
def test_splits_are_disjoint_and_test_covers_the_grid(name: str) -> None:
    """No seed is in both splits; the test split has every cell (push-v1's: >= 300 episodes)."""
    proto = get_protocol(name)
    seeds = {s: {e.seed for e in proto.episodes(s)} for s in SPLITS}
    assert not seeds["validation"] & seeds["test"]
    assert {e.cell for e in proto.episodes("test")} == set(range(proto.n_cells))
    if proto.robot == "humanoid":
        assert proto.n_episodes("test") >= 300


@pytest.mark.parametrize(
    "name",
    [
        n if get_protocol(n).robot == "humanoid" else pytest.param(n, marks=needs_robot_data)
        for n in ALL_PROTOCOLS
    ],
)
def test_onsets_fall_in_their_planned_gait_phase(name: str) -> None:
    """At each phase's onset the plan is in double support / swing as the phase says."""
    proto = get_protocol(name)
    env = gym.make("ETSCMarch-v0", **proto.env_kwargs())
    env.reset(seed=0)
    unwrapped: Any = env.unwrapped
    planner = unwrapped.sim.planner
    for phase in proto.phases:
        contact = planner.reference(proto.onset_time(phase)).planned_contact
        assert all(contact) == (phase == "double_support"), phase
    env.close()


def test_scheduled_push_keeps_the_draws_and_adds_one_push() -> None:
    """ScheduledPush draws masses and friction like Randomization and adds exactly its push."""
    base = Randomization(mass_randomization=0.1, friction_range=(0.5, 1.0))
    sched = ScheduledPush(
        mass_randomization=0.1, friction_range=(0.5, 1.0), push_time=1.2, force=(3.0, -4.0, 0.0)
    )
    a = base.draw(np.random.default_rng(5), 3.0, -0.5)
    b = sched.draw(np.random.default_rng(5), 3.0, -0.5)
    np.testing.assert_array_equal(a.mass_scale, b.mass_scale)
    assert a.friction == b.friction
    np.testing.assert_array_equal(b.pushes.start_times, [1.2])
    np.testing.assert_array_equal(b.pushes.forces, [[3.0, -4.0, 0.0]])
    with pytest.raises(ValueError, match="push_force must be 0"):
        ScheduledPush(push_force=10.0)


def test_unknown_protocol_and_split_are_clear_errors() -> None:
    """An unknown protocol names the registered ones; an unknown split names the valid ones."""
    with pytest.raises(ValueError, match=r"unknown protocol 'push-v9'.*push-v1"):
        get_protocol("push-v9")
    with pytest.raises(ValueError, match=r"unknown split 'train'.*validation"):
        PUSH.episodes("train")
    assert {"push-latency-v1", "push-v1"} <= set(PROTOCOLS)


def test_latency_protocol_is_push_v1_on_the_latency_variant() -> None:
    """push-latency-v1: push-v1's episodes, plus ETSCMarchPushLatency-v0's realism kwargs."""
    latency = get_protocol("push-latency-v1")
    spec = json.loads((REPO / "envs" / "ETSCMarchPushLatency-v0.json").read_text())["kwargs"]
    realism = {k: spec[k] for k in REALISM_KWARGS if k in spec}
    assert realism and dict(latency.realism) == realism
    for split in SPLITS:
        assert latency.episodes(split) == PUSH.episodes(split)
        e = PUSH.episodes(split)[7]
        assert latency.randomization(e) == PUSH.randomization(e)
    assert latency.env_kwargs() == {**PUSH.env_kwargs(), **realism}
    assert latency.to_json()["realism"] == realism and PUSH.to_json()["realism"] == {}
    env = runner.make_env(AnalyticAgent("osc"), latency)
    unwrapped: Any = env.unwrapped
    assert {k: getattr(unwrapped, k) for k in realism} == realism
    env.close()


@pytest.mark.parametrize(
    ("realism", "message"),
    [
        ((("action_delay", 2),), "unknown env kwarg 'action_delay'"),
        ((("action_delay_ticks", -1),), r"action_delay_ticks must be an int in \[0, 1000\]"),
        ((("action_delay_ticks", 1.5),), "action_delay_ticks must be an int"),
        ((("observation_history", 0),), "observation_history must be an int in"),
        ((("actuator_time_constant", math.nan),), "actuator_time_constant must be a number"),
        ((("on_qp_failure", "retry"),), "on_qp_failure must be one of"),
        ((3,), "must be \\(name, value\\) pairs"),
    ],
)
def test_bad_protocol_realism_is_a_clear_error(realism: Any, message: str) -> None:
    """A bad Protocol.realism raises ValueError naming the kwarg and what is valid."""
    with pytest.raises(ValueError, match=message):
        Protocol(name="x", version=1, impulses_Ns=(5.0,), realism=realism)


# ------------------------------------------------------------------ agents
def test_agent_specs_parse() -> None:
    """Controllers, gains actions (numbers or names), presets and NAME=SPEC parse."""
    name, agent = parse_agent("osc")
    assert name == "osc" and agent == AnalyticAgent("osc")
    _, agent = parse_agent("kdc:gains=kp_com:-0.5,kd_base:0.25")
    assert isinstance(agent, AnalyticAgent)
    assert agent.action == (-0.5, 0, 0, 0.25, 0, 0, 0, 0, 0, 0)
    _, agent = parse_agent("idc:gains=" + ",".join(["0.1"] * 10))
    assert isinstance(agent, AnalyticAgent)
    assert agent.action == (0.1,) * 10
    name, agent = parse_agent("mine=osc:residual=" + ",".join(["0"] * 28))
    assert name == "mine" and agent.action_mode == "residual"
    for preset in preset_names():
        _, agent = parse_agent(preset)
        assert agent.env_kwargs() == {"gains_preset": preset}


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("pid", "unknown agent 'pid'"),
        ("", "empty agent spec"),
        ("osc:gains=0.1,0.2", "needs 10 comma-separated numbers"),
        ("osc:gains=kp_knee:0.5", "unknown gain 'kp_knee'"),
        ("osc:gains=" + ",".join(["x"] * 10), "'x' is not a number"),
        ("osc:gains=" + ",".join(["2"] * 10), r"in \[-1, 1\]"),
        ("osc:select=1", "expected gains=... or residual=..."),
        ("/no/such/run", "unknown agent"),
    ],
)
def test_bad_agent_specs_are_clear_errors(spec: str, message: str) -> None:
    """A bad spec is a ValueError saying what was wrong (and what is valid)."""
    with pytest.raises(ValueError, match=message):
        parse_agent(spec)


def test_policy_agent_takes_its_training_settings() -> None:
    """A shipped policy's agent acts in its training run's controller and action mode."""
    pytest.importorskip("stable_baselines3")
    path = REPO / "examples" / "policies" / "hard_ppo_gains_osc_seed0"
    name, agent = parse_agent(str(path))
    assert name == "hard_ppo_gains_osc_seed0" and isinstance(agent, PolicyAgent)
    assert (agent.controller, agent.action_mode) == ("osc", "gains")
    assert agent.env_kwargs() == {}  # com_weight is a reward setting: the protocol's


def test_seed_groups() -> None:
    """Names <stem>_seed<N> with >= 2 members form a group."""
    names = ["ppo_seed0", "ppo_seed1", "sac_seed0", "osc"]
    assert seed_groups(names) == {"ppo": ["ppo_seed0", "ppo_seed1"]}


# ------------------------------------------------------------------ presets
@pytest.mark.parametrize("name", preset_names())
def test_preset_gains_are_its_constant_gains_action(name: str) -> None:
    """A preset's gains are exactly gains_from_action of its action (float32-exact action)."""
    preset = load_preset(name)
    a = np.asarray(preset.action, dtype=np.float64)
    nominal = robot_nominal_gains(preset.robot)
    assert preset.gains() == gains_from_action(a, nominal, preset.gain_range)
    np.testing.assert_array_equal(a.astype(np.float32).astype(np.float64), a)
    assert preset.search is not None and "trials" in preset.search


@pytest.mark.parametrize(
    "name",
    [
        n if load_preset(n).robot == "humanoid" else pytest.param(n, marks=needs_robot_data)
        for n in preset_names()
    ],
)
def test_preset_zero_residual_equals_its_constant_gains(name: str) -> None:
    """gains_preset=NAME with a zero residual is bitwise the gains action, on its robot."""
    preset = load_preset(name)
    kwargs: dict[str, Any] = {"controller": preset.controller, "push_force": 60.0}
    if preset.robot != "humanoid":
        kwargs["robot"] = preset.robot
    a = gym.make("ETSCMarch-v0", gains_preset=name, **kwargs)
    b = gym.make("ETSCMarch-v0", action_mode="gains", **kwargs)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    np.testing.assert_array_equal(oa, ob)
    action = np.asarray(preset.action, dtype=np.float32)
    zero = np.zeros(a.action_space.shape or (), dtype=np.float32)
    for _ in range(40):
        oa, ra, ta, _, ia = a.step(zero)
        ob, rb, tb, _, ib = b.step(action)
        np.testing.assert_array_equal(oa, ob)
        assert (ra, ta, ia["gains"]) == (rb, tb, ib["gains"])
        if ta:
            break


def test_gains_preset_errors() -> None:
    """An unknown preset names the registered ones; a preset needs its own controller."""
    with pytest.raises(ValueError, match="unknown gains preset"):
        gym.make("ETSCMarch-v0", gains_preset="nope")
    for name in preset_names():
        other = "kdc" if load_preset(name).controller != "kdc" else "idc"
        with pytest.raises(ValueError, match=f"needs controller='{load_preset(name).controller}'"):
            gym.make("ETSCMarch-v0", gains_preset=name, controller=other)


# ------------------------------------------------------------------ runner
def test_scorecard_falls_equal_a_direct_replay() -> None:
    """The scorecard's fall counts equal a direct env replay of the same episodes and pushes."""
    indices = [0, 1, 2, 3]
    recs = run_agents(
        {"osc": AnalyticAgent("osc")}, PUSH, "test", indices=indices, serial=True, progress=False
    )
    card = build_scorecard(PUSH, "test", recs)
    env = gym.make("ETSCMarch-v0", controller="osc", **PUSH.env_kwargs())
    unwrapped: Any = env.unwrapped
    falls = 0
    for e in [PUSH.episodes("test")[i] for i in indices]:
        unwrapped.randomization = PUSH.randomization(e)
        _, info = env.reset(seed=e.seed)
        params = info["episode_params"]
        angle = math.radians(e.direction_deg)
        force = e.impulse_Ns / PUSH.push_duration * np.array([math.cos(angle), math.sin(angle), 0])
        np.testing.assert_array_equal(params["push_start_times"], [e.push_time_s])
        np.testing.assert_allclose(params["push_forces"], [force], rtol=0, atol=1e-12)
        done = False
        while not done:
            _, _, term, trunc, info = env.step(np.zeros(28, dtype=np.float32))
            done = term or trunc
        falls += bool(info["fell"])
    env.close()
    assert card["agents"]["osc"]["falls"] == falls
    assert card["agents"]["osc"]["episodes"] == len(indices)


class _InfoRecorder(gym.Wrapper):
    """Keeps every step's info of the episodes run through it."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.episodes: list[list[dict[str, Any]]] = []

    def reset(self, **kwargs: Any) -> Any:
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self.episodes[-1].append(out[4])
        return out


@pytest.mark.parametrize("name", ["push-v1", "push-latency-v1"])
def test_scorecard_health_is_the_aggregate_of_the_step_infos(name: str) -> None:
    """The scorecard's health equals a direct aggregation of every step info of its episodes."""
    protocol = get_protocol(name)
    episodes = [e for e in protocol.episodes("test") if e.impulse_Ns >= 12.5][:3]
    agent = AnalyticAgent("kdc")
    env = _InfoRecorder(runner.make_env(agent, protocol))
    records = [runner.run_bench_episode(env, protocol, e, None) for e in episodes]
    env.close()
    health = build_scorecard(protocol, "test", {"kdc": records})["agents"]["kdc"]["health"]
    steps = [i for ep in env.episodes for i in ep]
    ticks = np.array([i["ticks"] for i in steps], dtype=float)
    sat = np.array([i["torque_saturation_frac"] for i in steps])
    assert health["torque_saturation_frac"] == pytest.approx(float(ticks @ sat / ticks.sum()))
    assert health["torque_saturation_frac"] > 0  # the pushes saturate KDC's torques
    assert health["torque_over_limit_max_Nm"] == max(i["torque_over_limit_max"] for i in steps)
    assert health["task_jacobian_sigma_min"] == min(i["task_jacobian_sigma_min"] for i in steps)
    assert health["qp_iterations_mean"] == pytest.approx(
        float(np.mean([i["qp_iterations"] for i in steps]))
    )
    assert health["qp_kkt_residual_max"] == max(i["qp_kkt_residual"] for i in steps)
    assert health["qp_fallbacks"] == sum(ep[-1]["qp_fallbacks"] for ep in env.episodes)


def test_records_without_health_still_score() -> None:
    """Episode records written before the health metrics existed give None, not an error."""
    records = run_agents(
        {"osc": AnalyticAgent("osc")}, PUSH, "test", limit=2, serial=True, progress=False
    )["osc"]
    new_keys = {c[1] for c in HEALTH_COLUMNS} - {"qp_failures"}
    old = [{k: v for k, v in r.items() if k not in new_keys} for r in records]
    assert all("qp_kkt_residual_max" in r for r in records)
    card = build_scorecard(PUSH, "test", {"osc": old, "new": records}, reference="osc")
    assert all(v is None for k, v in card["agents"]["osc"]["health"].items() if k != "qp_fallbacks")
    assert card["agents"]["new"]["health"]["task_jacobian_sigma_min"] > 0
    text = markdown(card)
    assert "| osc | - | - | - | - | - | 0 |" in text
    card.pop("paired")
    del card["agents"]["osc"]["health"], card["agents"]["new"]["health"]
    card["paired"] = {}
    assert "Controller health" not in markdown(card)  # a scorecard written before it


def test_callable_zero_residual_is_the_baseline() -> None:
    """A CallableAgent returning the zero residual gives the baseline's records exactly."""
    agents: dict[str, Agent] = {
        "idc": AnalyticAgent("idc"),
        "zero": CallableAgent(lambda obs: np.zeros(28, dtype=np.float32), "idc"),
    }
    recs = run_agents(agents, PUSH, "validation", limit=2, serial=True, progress=False)
    assert recs["idc"] == recs["zero"]


def test_resume_skips_finished_episodes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A re-run into the same out dir runs only the episodes not there yet."""
    asked: list[int] = []
    job = runner._episodes_job

    def spy(agent: Any, protocol: Protocol, split: str, indices: list[int]) -> list[dict]:
        asked.extend(indices)
        return job(agent, protocol, split, indices)

    monkeypatch.setattr(runner, "_episodes_job", spy)
    agents: dict[str, Agent] = {"kdc": AnalyticAgent("kdc")}
    first = run_agents(agents, PUSH, "test", out=tmp_path, limit=2, serial=True, progress=False)
    assert asked == [0, 1]
    second = run_agents(agents, PUSH, "test", out=tmp_path, limit=3, serial=True, progress=False)
    assert asked == [0, 1, 2]
    assert second["kdc"][:2] == first["kdc"]
    with pytest.raises(ValueError, match="holds another run"):
        run_agents(agents, PUSH, "validation", out=tmp_path, limit=1, serial=True, progress=False)


def test_ray_and_serial_scorecards_are_bitwise_equal(tmp_path: Path) -> None:
    """The CLI's scorecard.json is byte-identical from Ray tasks and from a serial run."""
    pytest.importorskip("ray")
    common = [
        "benchmark",
        "--agent",
        "osc",
        "--agent",
        "kdc",
        "--reference",
        "osc",
        "--limit",
        "3",
        "--quiet",
    ]
    assert main([*common, "--out", str(tmp_path / "serial"), "--serial"]) == 0
    assert main([*common, "--out", str(tmp_path / "ray"), "--workers", "2"]) == 0
    a = (tmp_path / "serial" / "scorecard.json").read_bytes()
    b = (tmp_path / "ray" / "scorecard.json").read_bytes()
    assert a == b
    card = json.loads(a)
    assert card["partial"] and card["episodes"] == 3
    assert card["protocol"] == "push-v1" and card["protocol_version"] == 1
    for key in ("falls", "fall_rate", "fall_rate_ci", "critical_impulse_Ns", "com_error_rms_m"):
        assert key in card["agents"]["kdc"]
    for key in ("reference", "falls_diff", "falls_diff_ci", "mcnemar_p", "com_error_rms_common_m"):
        assert key in card["paired"]["kdc"]


def test_cli_errors_are_clear(capsys: pytest.CaptureFixture[str]) -> None:
    """Bad specs, protocols and flag combinations exit 2 with a message naming the fault."""
    assert main(["benchmark", "--agent", "pid", "--serial"]) == 2
    assert "unknown agent 'pid'" in capsys.readouterr().err
    assert main(["benchmark", "--agent", "osc", "--protocol", "push-v0"]) == 2
    assert "unknown protocol 'push-v0'" in capsys.readouterr().err
    assert main(["benchmark", "--agent", "osc", "--serial", "--workers", "2"]) == 2
    assert "--serial runs without Ray" in capsys.readouterr().err
    assert main(["tune", "--controller", "osc", "--budget", "1", "--serial"]) == 2
    assert "--budget must be an int" in capsys.readouterr().err


# ------------------------------------------------------------------ statistics
def test_wilson_matches_its_formula() -> None:
    """The Wilson interval equals the closed form at random (k, n)."""
    rng = np.random.default_rng(0)
    z = stats.norm.ppf(0.975)
    for _ in range(20):
        n = int(rng.integers(1, 400))
        k = int(rng.integers(0, n + 1))
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        np.testing.assert_allclose(wilson(k, n), [centre - half, centre + half], atol=1e-9)


def test_critical_impulse_recovers_a_known_threshold() -> None:
    """J50 is exact for a linear fall-rate curve, censored outside the grid, and monotone."""
    levels = [5.0, 7.5, 10.0, 12.5, 15.0]
    n = [100] * 5
    falls = [0, 25, 50, 75, 100]
    assert critical_impulse(levels, falls, n) == {"value": 10.0, "censored": None}
    assert critical_impulse(levels, [60] * 5, n)["censored"] == "below"
    assert critical_impulse(levels, [10] * 5, n)["censored"] == "above"
    rng = np.random.default_rng(1)
    for _ in range(20):
        f = np.sort(rng.integers(0, 101, size=5))
        if f[0] >= 50 or f[-1] < 50:
            continue
        more = np.minimum(f + rng.integers(0, 10, size=5), 100)  # more falls everywhere
        assert (
            critical_impulse(levels, list(more), n)["value"]
            <= critical_impulse(levels, list(f), n)["value"] + 1e-12
        )


def _records(survival: np.ndarray, seed: int) -> list[dict[str, Any]]:
    """Records with one episode per cell, falling where survival is 0."""
    return [
        {"index": c, "cell": c, "fell": not bool(up), "seed": seed} for c, up in enumerate(survival)
    ]


def test_group_iqm_and_probability_of_improvement() -> None:
    """IQM is scipy's 25 % trimmed mean over (seed, cell); P(X>Y) is 1/2 against itself."""
    rng = np.random.default_rng(2)
    cells = 24
    scores = rng.integers(0, 2, size=(3, cells))
    members = {f"p_seed{i}": _records(scores[i], i) for i in range(3)}
    g = group_scores(members, {"p_seed0": members["p_seed0"]}, "p_seed0", cells)
    assert g["iqm_survival"] == pytest.approx(stats.trim_mean(scores.ravel(), 0.25))
    lo, hi = g["iqm_survival_ci"]
    assert lo <= g["iqm_survival"] <= hi
    expected = np.mean(
        [
            np.mean([(x > scores[0, c]) + 0.5 * (x == scores[0, c]) for x in scores[:, c]])
            for c in range(cells)
        ]
    )
    assert g["prob_improvement"] == pytest.approx(expected)
    same = group_scores(members, members, "p", cells)
    assert same["prob_improvement"] == pytest.approx(0.5)


def test_tune_serial_end_to_end(tmp_path: Path) -> None:
    """A 2-trial serial search writes a preset whose best trial is the lowest objective."""
    pytest.importorskip("optuna")
    pytest.importorskip("cmaes")
    from etsc_gym.benchmark.tune import TuneSettings, tune_gains

    settings = TuneSettings(controller="idc", budget=2, episodes=1)
    preset, path = tune_gains(settings, tmp_path, serial=True)
    data = json.loads(path.read_text())
    trials = data["search"]["trials"]
    assert len(trials) == 2 and data["search"]["nominal"]["action"] == [0.0] * 10
    assert data["search"]["best"]["objective"] == min(t["objective"] for t in trials)
    assert list(preset.action) == data["search"]["best"]["action"]


def test_importing_the_benchmark_imports_neither_torch_nor_ray() -> None:
    """import etsc_gym.benchmark (and parsing analytic specs) loads neither torch nor Ray."""
    import subprocess
    import sys

    code = (
        "import sys, etsc_gym.benchmark as b\n"
        "b.parse_agent('osc'); b.parse_agent('kdc:gains=kp_com:0.5')\n"
        "assert 'torch' not in sys.modules and 'ray' not in sys.modules, 'imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)
