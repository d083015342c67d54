r"""Hand-tune an analytic controller's gains for a pushed env: a grid of constant gain actions.

    python experiments/tune_gains.py --env ETSCMarchPushHard-v0 --controller osc --episodes 60 \
        --out runs/tune_gains.json
    python experiments/tune_gains.py --com 0 0.25 0.5 --base 0.25 0.5 0.75 --foot 0 -0.5 \
        --max-com-ratio 1.05 --out runs/tune_gains_matched.json

Each setting is a constant action of the env's "gains" mode (gain_i = nominal_i *
gain_range ** a_i) held for whole episodes: the analytic controller with other fixed gains, no
learning. The grid varies the CoM stiffness (kp_com) and the base orientation gains (kp_base
and kd_base together, keeping their damping ratio), the gains a one-at-a-time scan on
ETSCMarchPushHard-v0 found to change OSC's falls most (docs/rl.md). Every setting meets the
same episodes (seeds --seed ..; keep them disjoint from the experiment's validation and test
seeds). The nominal gains (the zero action) always run too, and each setting's CoM error is
compared with theirs on the same episodes (paired 95 % interval). The pick is the setting with
the fewest falls (ties: the lower mean CoM error), among those whose mean CoM error is at most
--max-com-ratio times the nominal gains' (default: any); it is printed as an entry for the
"references" of an rl-experiment config. A ratio near 1 (the second command: 1.05) asks for
fewer falls at matched CoM tracking, which a softer CoM cannot give; the first command's pick
(osc_tuned) trades CoM error for falls, the second's (osc_stiff) does not.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

from etsc_gym.envs.march.spaces import GAIN_NAMES
from etsc_gym.rl.comparison import agent_summary, verdict
from etsc_gym.rl.evaluate import Agent, evaluate_agents

NOMINAL = "nominal"


def gains_action(settings: dict[str, float]) -> tuple[float, ...]:
    """The gains-mode action setting the named exponents (the others 0: nominal)."""
    unknown = sorted(set(settings) - set(GAIN_NAMES))
    if unknown:
        raise ValueError(f"unknown gains {unknown}; valid: {GAIN_NAMES}")
    return tuple(float(settings.get(name, 0.0)) for name in GAIN_NAMES)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="ETSCMarchPushHard-v0")
    parser.add_argument("--controller", default="osc")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0, help="first episode seed")
    parser.add_argument("--com", type=float, nargs="+", default=[-0.5, -0.25, 0.0])
    parser.add_argument("--base", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    parser.add_argument(
        "--foot", type=float, nargs="+", default=[0.0], help="kp_foot exponents (default: 0)"
    )
    parser.add_argument(
        "--max-com-ratio",
        type=float,
        default=math.inf,
        help="pick only settings whose mean CoM error is at most this times the nominal's",
    )
    parser.add_argument("--serial", action="store_true", help="without Ray")
    parser.add_argument("--out", type=Path, default=None, help="write every row as JSON")
    args = parser.parse_args()
    if not args.max_com_ratio > 0.0:
        parser.error(f"--max-com-ratio must be > 0, got {args.max_com_ratio}")

    agents = {NOMINAL: Agent(args.controller, action_mode="gains", action=gains_action({}))}
    for c, b, f in itertools.product(args.com, args.base, args.foot):
        name = f"kp_com {c:+.2f}, base {b:+.2f}" + (f", kp_foot {f:+.2f}" if f else "")
        action = gains_action({"kp_com": c, "kp_base": b, "kd_base": b, "kp_foot": f})
        if any(action):
            agents[name] = Agent(args.controller, action_mode="gains", action=action)
    results = evaluate_agents(
        agents,
        args.episodes,
        args.seed,
        args.env,
        chunk=10,
        backend="serial" if args.serial else "auto",
        label="gain settings x episode chunks",
    )
    rows = []
    for name, episodes in results.items():
        summary = agent_summary(episodes)
        versus = verdict(episodes, results[NOMINAL])
        rows.append(
            {
                "name": name,
                "action": list(agents[name].action or ()),
                "falls": summary["falls"],
                "com_error_rms_mm": 1e3 * summary["com_error_rms_m"]["mean"],
                "paired_com_error_vs_nominal_mm": [1e3 * v for v in versus["paired_com_error_m"]],
                "paired_falls_vs_nominal": versus["paired_falls"],
                "mcnemar_vs_nominal": versus["mcnemar"],
                "return": summary["return"]["mean"],
                "fell": [bool(e["fell"]) for e in episodes],
                "com_error_rms_mm_per_episode": [1e3 * e["com_error_rms_m"] for e in episodes],
            }
        )
        lo, hi = rows[-1]["paired_com_error_vs_nominal_mm"]
        print(
            f"{name}: falls {rows[-1]['falls']}/{args.episodes} "
            f"(McNemar p vs nominal {versus['mcnemar']['p_value']:.3g}), "
            f"CoM RMS {rows[-1]['com_error_rms_mm']:.2f} mm (vs nominal [{lo:+.2f}, {hi:+.2f}]), "
            f"return {rows[-1]['return']:.0f}"
        )
    nominal = next(r for r in rows if r["name"] == NOMINAL)
    com_limit = args.max_com_ratio * nominal["com_error_rms_mm"]
    eligible = [r for r in rows if r["com_error_rms_mm"] <= com_limit]
    if not eligible:
        raise SystemExit(f"no setting has a mean CoM error <= {com_limit:.2f} mm")
    pick = min(eligible, key=lambda r: (r["falls"], r["com_error_rms_mm"]))
    limit_note = ""
    if math.isfinite(args.max_com_ratio):
        limit_note = f"; mean CoM error at most {args.max_com_ratio:g} x nominal"
    reference = {
        "controller": args.controller,
        "action_mode": "gains",
        "action": pick["action"],
        "description": (
            f"{args.controller} with constant gains ({pick['name']}; gain = nominal * 4 ** a): "
            f"the fewest falls of experiments/tune_gains.py's grid on {args.env} episodes "
            f"{args.seed}..{args.seed + args.episodes - 1} ({pick['falls']} falls, nominal "
            f"{nominal['falls']}{limit_note})"
        ),
    }
    print("pick:", json.dumps(reference))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        payload = {"env": args.env, "episodes": args.episodes, "seed": args.seed, "rows": rows}
        args.out.write_text(json.dumps(payload | {"pick": reference}, indent=2) + "\n")


if __name__ == "__main__":
    main()
