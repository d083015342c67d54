"""The robot protocols (g1-push-v1, talos-push-v1), robot-bound gains presets and tune on a robot.

The protocol-level properties shared with push-v1 (determinism, the seeds of every cell,
disjoint splits, onsets in their gait phase) are tests/test_benchmark.py's, parametrized over
every registered protocol; here: push-v1 stays what it was, a robot protocol runs its robot
and pushes its push body, a preset is bound to its robot, and ``tune`` on a robot protocol
writes a robot preset that replays its search.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the envs)
from etsc_gym.benchmark import runner
from etsc_gym.benchmark.agents import AnalyticAgent, agent_robot
from etsc_gym.benchmark.protocol import PHASES, PROTOCOLS, SPLITS, Protocol, get_protocol
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.scorecard import build_scorecard, markdown
from etsc_gym.control.presets import GainPreset, load_preset, preset_names
from etsc_gym.robots import has_example_robot_data

needs_robots = pytest.mark.skipif(
    not has_example_robot_data(), reason="G1 and Talos need the robots extra"
)
ROBOT_PROTOCOLS = ("g1-push-v1", "talos-push-v1")
#: SHA-256 of push-v1's episode lists (both splits' BenchEpisode.to_json()), its env kwargs
#: and a test episode's randomization, from the code before the robot protocols existed.
PUSH_V1_SHA256 = "1d30bee4996d718e72ccae4fb8432f163128e455a60d5d46dc9e94aad0c3cba7"


def _push_v1_fingerprint() -> str:
    proto = get_protocol("push-v1")
    payload = {
        "episodes": {s: [e.to_json() for e in proto.episodes(s)] for s in SPLITS},
        "env_kwargs": {
            k: list(v) if isinstance(v, tuple) else v for k, v in proto.env_kwargs().items()
        },
        "randomization": repr(proto.randomization(proto.episodes("test")[5])),
        "training": repr(proto.training_randomization()),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def test_push_v1_is_unchanged() -> None:
    """push-v1's episodes, env kwargs and pushes are bitwise those before robot protocols."""
    assert _push_v1_fingerprint() == PUSH_V1_SHA256
    assert get_protocol("push-v1").robot == "humanoid"


@pytest.mark.parametrize("name", ROBOT_PROTOCOLS)
def test_robot_protocol_covers_the_grid_and_names_its_robot(name: str) -> None:
    """A robot protocol has every direction x phase at each level, one seed per cell and split."""
    proto = get_protocol(name)
    robot = name.removesuffix("-push-v1")
    assert proto.robot == robot and proto.to_json()["robot"] == robot
    assert proto.env_kwargs()["robot"] == robot
    assert proto.directions == 8 and proto.phases == tuple(p[0] for p in PHASES)
    for split in SPLITS:
        eps = proto.episodes(split)
        assert len(eps) == proto.n_cells == len(proto.impulses_Ns) * 32
        assert {(e.impulse_Ns, e.direction_deg, e.phase) for e in eps} == set(proto.cells())


def test_bad_protocol_robot_is_a_clear_error() -> None:
    """An unknown Protocol.robot names the shipped robots."""
    with pytest.raises(ValueError, match=r"Protocol.robot must be a shipped robot.*'g1'"):
        Protocol(name="x", version=1, impulses_Ns=(5.0,), robot="atlas")


@needs_robots
def test_robot_protocol_episode_runs_its_robot_and_pushes_its_body() -> None:
    """g1-push-v1's env is G1 and the episode's push acts on G1's torso_link at its onset."""
    proto = get_protocol("g1-push-v1")
    env = runner.make_env(AnalyticAgent("osc"), proto, backend="native")
    unwrapped: Any = env.unwrapped
    assert unwrapped.robot.name == "g1" and unwrapped.action_space.shape == (35,)
    episode = next(e for e in proto.episodes("validation") if e.phase == "double_support")
    unwrapped.randomization = proto.randomization(episode)
    assert unwrapped.randomization.push_body == "torso_link"
    env.reset(seed=episode.seed)
    sim = unwrapped.sim
    body = sim.model.body("torso_link").id
    zero = np.zeros(35, dtype=np.float32)
    while sim.data.time < episode.push_time_s + 0.01:
        env.step(zero)
    force = np.asarray(proto.randomization(episode).force)
    np.testing.assert_allclose(sim.data.xfrc_applied[body, :3], force)
    env.close()


def test_preset_robot_is_validated() -> None:
    """A GainPreset names a shipped robot; check_robot refuses another robot, naming both."""
    with pytest.raises(ValueError, match="robot must be one of"):
        GainPreset(name="x", controller="osc", action=(0.0,) * 10, robot="atlas")
    preset = GainPreset(name="x", controller="osc", action=(0.0,) * 10, robot="g1")
    preset.check_robot("g1")
    with pytest.raises(ValueError, match=r"holds gains of robot 'g1': it needs robot='g1'"):
        preset.check_robot("humanoid")
    assert load_preset("osc_tuned").robot == "humanoid"  # a file without a robot


@pytest.mark.parametrize("name", [n for n in preset_names() if load_preset(n).robot != "humanoid"])
def test_wrong_robot_preset_is_a_clear_error(name: str) -> None:
    """A robot's preset in the paper robot's env, or scored on push-v1, raises ValueError."""
    preset = load_preset(name)
    with pytest.raises(ValueError, match=f"holds gains of robot '{preset.robot}'"):
        gym.make("ETSCMarch-v0", controller=preset.controller, gains_preset=name)
    agent = AnalyticAgent(preset.controller, preset=name)
    assert agent_robot(agent) == preset.robot
    with pytest.raises(ValueError, match=f"acts on robot '{preset.robot}'"):
        run_agents({name: agent}, get_protocol("push-v1"), "test", limit=1, serial=True)


@needs_robots
def test_tune_on_a_robot_protocol_writes_a_robot_preset_that_replays(tmp_path: Path) -> None:
    """tune --protocol g1-push-v1 (2 trials x 2 episodes) writes g1_osc_tuned; it replays."""
    pytest.importorskip("optuna")
    pytest.importorskip("cmaes")
    from etsc_gym.benchmark.tune import TuneSettings, tune_gains

    settings = TuneSettings(controller="osc", protocol="g1-push-v1", budget=2, episodes=2)
    preset, path = tune_gains(settings, tmp_path / "tune", serial=True)
    assert preset.name == "g1_osc_tuned" and preset.robot == "g1"
    loaded = load_preset("g1_osc_tuned", tmp_path / "tune")
    assert (loaded.robot, loaded.controller, loaded.action) == ("g1", "osc", preset.action)
    data = json.loads(path.read_text())
    assert data["robot"] == "g1" and data["search"]["robot"] == "g1"
    best = loaded.search["best"] if loaded.search else {}
    replay = run_agents(
        {"p": AnalyticAgent("osc", "gains", loaded.action)},
        get_protocol("g1-push-v1"),
        "validation",
        indices=settings.indices(),
        serial=True,
        progress=False,
    )["p"]
    assert [bool(r["fell"]) for r in replay] == [e["fell"] for e in best["per_episode"]]
    assert [r["com_error_rms_m"] for r in replay] == [
        e["com_error_rms_m"] for e in best["per_episode"]
    ]
    card = build_scorecard(get_protocol("g1-push-v1"), "validation", {"p": replay})
    assert card["protocol_definition"]["robot"] == "g1"
    assert "robot `g1`" in markdown(card)


def test_every_registered_protocol_is_listed() -> None:
    """The registered protocols: push-v1, push-latency-v1 and one per shipped real robot."""
    assert sorted(PROTOCOLS) == sorted(["push-v1", "push-latency-v1", *ROBOT_PROTOCOLS])
