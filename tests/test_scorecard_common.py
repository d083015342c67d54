"""The scorecard's like-for-like CoM error: ``paired.NAME.com_error_rms_common_m``.

Hand-built episode records (no simulation): the count, the means and the difference over the
episodes neither agent fell on against a direct computation, its interval, the empty case and
the Markdown of the paired table.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from etsc_gym.benchmark.protocol import get_protocol
from etsc_gym.benchmark.scorecard import build_scorecard, markdown, paired_scores

PUSH = get_protocol("push-v1")
N = 24


def _records(
    fell: list[bool], com: list[float], errors: tuple[int, ...] = ()
) -> list[dict[str, Any]]:
    """Records of the first len(fell) test episodes; the indices in `errors` raised."""
    out: list[dict[str, Any]] = []
    for e, f, c in zip(PUSH.episodes("test"), fell, com, strict=False):
        base = {
            "index": e.index,
            "cell": e.cell,
            "seed": e.seed,
            "impulse_Ns": e.impulse_Ns,
            "direction_deg": e.direction_deg,
            "phase": e.phase,
        }
        if e.index in errors:
            out.append({**base, "error": "RuntimeError: boom"})
            continue
        out.append(
            {
                **base,
                "fell": f,
                "diverged": False,
                "qp_failures": 0,
                "com_error_rms_m": c,
                "foot_slip_max_m": 0.001,
                "null_error_rms": 0.1,
                "torque_rms_Nm": 20.0,
            }
        )
    return out


def _case() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Agent and reference records: falls on either side, on both, one error on each side."""
    rng = np.random.default_rng(3)
    agent_fell = [bool(x) for x in rng.random(N) < 0.3]
    ref_fell = [bool(x) for x in rng.random(N) < 0.4]
    agent_fell[0], ref_fell[0] = True, False  # only the agent
    agent_fell[1], ref_fell[1] = False, True  # only the reference
    agent_fell[2], ref_fell[2] = True, True  # both
    agent_fell[3], ref_fell[3] = False, False  # neither, but the agent's record is an error
    agent_fell[4], ref_fell[4] = False, False  # neither, but the reference's is an error
    agent_fell[5], ref_fell[5] = False, False  # neither: common
    agent = _records(agent_fell, list(rng.uniform(0.005, 0.03, N)), errors=(3,))
    ref = _records(ref_fell, list(rng.uniform(0.005, 0.03, N)), errors=(4,))
    return agent, ref


def test_common_com_error_equals_a_direct_computation() -> None:
    """Count, agent / reference means and mean diff over both-up, error-free pairs are exact."""
    agent, ref = _case()
    common = paired_scores(agent, ref, "ref")["com_error_rms_common_m"]
    by_index = {r["index"]: r for r in ref if "error" not in r}
    both = [
        (a, by_index[a["index"]])
        for a in agent
        if "error" not in a and a["index"] in by_index
        if not a["fell"] and not by_index[a["index"]]["fell"]
    ]
    indices = {a["index"] for a, _ in both}
    assert 5 in indices and not indices & {0, 1, 2, 3, 4}
    mine = np.array([a["com_error_rms_m"] for a, _ in both])
    theirs = np.array([r["com_error_rms_m"] for _, r in both])
    assert common["episodes"] == len(both) > 2
    assert common["agent"] == float(mine.mean())
    assert common["reference"] == float(theirs.mean())
    assert common["diff"] == float((mine - theirs).mean())


def test_common_com_interval_contains_the_diff() -> None:
    """The paired bootstrap 95 % interval of the both-up CoM difference contains the diff."""
    agent, ref = _case()
    common = paired_scores(agent, ref, "ref")["com_error_rms_common_m"]
    lo, hi = common["diff_ci"]
    assert lo <= common["diff"] <= hi and lo < hi


def test_no_common_episode_gives_none_and_zero() -> None:
    """Without an episode both survived: 0 episodes, None values, no exception, Markdown '-'."""
    agent = _records([True, False, True], [0.02, 0.01, 0.03])
    ref = _records([False, True, True], [0.01, 0.02, 0.03])
    common = paired_scores(agent, ref, "ref")["com_error_rms_common_m"]
    assert common == {
        "episodes": 0,
        "agent": None,
        "reference": None,
        "diff": None,
        "diff_ci": None,
    }
    assert paired_scores([], [], "ref")["com_error_rms_common_m"]["episodes"] == 0
    card = build_scorecard(PUSH, "test", {"ref": ref, "agent": agent}, reference="ref")
    assert "| - (0) |" in markdown(card)


def test_scorecard_json_and_markdown_show_the_common_com_error() -> None:
    """The scorecard holds the common-episode CoM dict (JSON-safe) and the table shows it."""
    agent, ref = _case()
    card = build_scorecard(PUSH, "test", {"ref": ref, "agent": agent}, reference="ref")
    common = card["paired"]["agent"]["com_error_rms_common_m"]
    assert json.loads(json.dumps(common)) == common
    text = markdown(card)
    assert "CoM RMS diff, both up [mm] (episodes)" in text
    assert f"({common['episodes']}) |" in text
    # A scorecard written before the key existed still renders.
    del card["paired"]["agent"]["com_error_rms_common_m"]
    assert "| agent |" in markdown(card)
