"""The push-recovery benchmark: a registered, versioned protocol any agent is scored on.

- :mod:`~etsc_gym.benchmark.protocol`: the protocol (grid, splits, seeds), ``push-v1``;
- :mod:`~etsc_gym.benchmark.agents`: the :class:`Agent` protocol and the agent specs;
- :mod:`~etsc_gym.benchmark.runner`: the episodes as Ray tasks or serially, resumable;
- :mod:`~etsc_gym.benchmark.scorecard`: the scorecard (JSON, Markdown, figures);
- :mod:`~etsc_gym.benchmark.tune`: tuned analytic presets (Optuna's CMA-ES, Ray tasks), and
  :mod:`~etsc_gym.benchmark.front` the front of falls against CoM error they reach.

``etsc-gym benchmark`` and ``etsc-gym tune`` are the commands (docs/benchmark.md). Nothing
here imports torch or Ray at import time.
"""

from __future__ import annotations

from etsc_gym.benchmark.agents import (
    Agent,
    AnalyticAgent,
    CallableAgent,
    PolicyAgent,
    parse_agent,
)
from etsc_gym.benchmark.protocol import PROTOCOLS, SPLITS, BenchEpisode, Protocol, get_protocol
from etsc_gym.benchmark.runner import run_agents
from etsc_gym.benchmark.scorecard import build_scorecard, write_scorecard

__all__ = [
    "PROTOCOLS",
    "SPLITS",
    "Agent",
    "AnalyticAgent",
    "BenchEpisode",
    "CallableAgent",
    "PolicyAgent",
    "Protocol",
    "build_scorecard",
    "get_protocol",
    "parse_agent",
    "run_agents",
    "write_scorecard",
]
