r"""Which controller structure is most robust when each is tuned? A table from benchmark runs.

    etsc-gym benchmark --split test --out runs/bench_test --agent kdc --agent idc --agent osc \
        --agent osc_full --agent kdc_tuned --agent idc_tuned --agent osc_tuned \
        --agent osc_full_tuned
    python experiments/tuned_structures.py runs/bench_test

Reads the episode records of a benchmark directory and prints, per controller, the nominal
gains' and the tuned preset's falls (Wilson 95 % interval), critical impulse and CoM error, and
the preset against the nominal gains on the same episodes (exact McNemar p, paired bootstrap
interval of the fall-rate difference).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from etsc_gym.benchmark.protocol import get_protocol
from etsc_gym.benchmark.scorecard import agent_scores, paired_scores
from etsc_gym.control.config import CONTROLLERS


def _records(out: Path, name: str) -> list[dict]:
    data = json.loads((out / "episodes" / f"{name}.json").read_text())
    return list(data["records"])


def _j50(card: dict) -> str:
    if card["critical_impulse_Ns"] is not None:
        return f"{card['critical_impulse_Ns']:.1f}"
    return {"below": "< 5", "above": "> 15"}.get(card["critical_impulse_censored"], "-")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a benchmark --out directory")
    parser.add_argument("--protocol", default="push-v1")
    args = parser.parse_args()
    first = json.loads(next((args.out / "episodes").glob("*.json")).read_text())
    protocol, split = get_protocol(args.protocol), first["split"]
    print(
        "| controller | nominal falls [%] | tuned falls [%] | tuned - nominal [pp] | "
        "McNemar p | J50 nominal / tuned [N s] | CoM RMS nominal / tuned [mm] |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind in CONTROLLERS:
        try:
            nominal, tuned = _records(args.out, kind), _records(args.out, f"{kind}_tuned")
        except FileNotFoundError:
            continue
        a, b = agent_scores(protocol, nominal), agent_scores(protocol, tuned)
        p = paired_scores(tuned, nominal, kind)
        lo, hi = p["falls_diff_ci"]

        def rate(card: dict) -> str:
            ci = card["fall_rate_ci"]
            return (
                f"{card['falls']}/{card['episodes']} = {100 * card['fall_rate']:.1f} "
                f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"
            )

        print(
            f"| {kind} | {rate(a)} | {rate(b)} | {100 * p['falls_diff']:+.1f} "
            f"[{100 * lo:+.1f}, {100 * hi:+.1f}] | {p['mcnemar_p']:.3g} | {_j50(a)} / {_j50(b)} | "
            f"{1e3 * a['com_error_rms_m']:.2f} / {1e3 * b['com_error_rms_m']:.2f} |"
        )
    print(f"\n({split} split of {protocol.name})")


if __name__ == "__main__":
    main()
