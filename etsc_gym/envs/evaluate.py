"""Evaluate a policy (by default the analytic baseline: the zero residual) through the envs.

:func:`evaluate_baseline` runs episodes and returns one metrics dict per episode; the
``etsc-gym evaluate`` command (:mod:`etsc_gym.cli`) prints them. This module never imports
:mod:`etsc_gym.rl`: a trained policy is evaluated by :mod:`etsc_gym.rl.evaluate`, which calls
:func:`evaluate_baseline` with the policy (the CLI dispatches ``evaluate --policy`` there).

Metrics per episode (the study's, from the env's per-step infos): ``return``, ``length``
[steps], ``fell``, ``diverged``, ``duration_s`` (simulated), ``com_error_rms_m`` (RMS over the
control ticks of ‖e_G‖), ``null_error_rms`` (RMS of ‖ė_N‖ [1/s]), ``foot_slip_max_m`` (max
horizontal drift of a foot in contact from its reference), ``torque_rms_Nm`` (RMS of τ over
joints and ticks), ``qp_failures``, the controller's health (``torque_saturation_frac``: the
fraction of ticks with a saturated joint, ``torque_over_limit_max_Nm``: the largest excess of a
commanded torque over its limit, ``task_jacobian_sigma_min``: the smallest σ_min(Ĵ_T) of the
episode's steps, ``qp_iterations_mean``: QP iterations per step, ``qp_kkt_residual_max``: the
largest KKT residual of the steps' last QPs) and ``reward_<term>`` sums.

To evaluate something else than the baseline pass ``policy``: a callable mapping an observation
to an action (e.g. a trained RL policy's ``predict``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]

#: Columns of the printed table: (metric key, header, format, multiplier).
TABLE_COLUMNS: tuple[tuple[str, str, str, float], ...] = (
    ("return", "return", "{:9.2f}", 1.0),
    ("length", "steps", "{:6.0f}", 1.0),
    ("fell", "fell", "{:5.2f}", 1.0),
    ("com_error_rms_m", "CoM RMS [mm]", "{:12.3f}", 1000.0),
    ("null_error_rms", "null RMS [1/s]", "{:14.5f}", 1.0),
    ("foot_slip_max_m", "slip max [mm]", "{:13.3f}", 1000.0),
    ("torque_rms_Nm", "tau RMS [N m]", "{:13.3f}", 1.0),
    ("qp_failures", "QP fail", "{:7.1f}", 1.0),
    ("torque_saturation_frac", "sat. ticks", "{:10.4f}", 1.0),
    ("torque_over_limit_max_Nm", "over lim [N m]", "{:14.3f}", 1.0),
    ("task_jacobian_sigma_min", "min sigma(J_T)", "{:14.5f}", 1.0),
    ("qp_iterations_mean", "QP iters", "{:8.2f}", 1.0),
    ("qp_kkt_residual_max", "max KKT res", "{:11.2e}", 1.0),
)


def _make_env(env_id: str, controller: str, env_kwargs: dict[str, Any] | None, render: bool) -> Any:
    import gymnasium as gym

    from etsc_gym.envs.registration import register_envs

    register_envs()
    kwargs = dict(env_kwargs or {})
    for key in ("controller", "render_mode"):
        if key in kwargs:
            raise ValueError(f"env_kwargs must not contain {key!r}: it is set by evaluate_baseline")
    if env_id not in gym.registry:
        known = sorted(k for k in gym.registry if k.startswith("ETSC"))
        raise ValueError(f"unknown env {env_id!r}; registered: {known}")
    return gym.make(
        env_id, controller=controller, render_mode="rgb_array" if render else None, **kwargs
    )


def run_episode(
    env: Any, policy: Policy | None, seed: int | None, frames: list[np.ndarray] | None = None
) -> dict[str, Any]:
    """One episode until termination or truncation; returns its metrics (see the module docs)."""
    unwrapped = env.unwrapped
    obs, _ = env.reset(seed=seed)
    if frames is not None:
        frames.append(env.render())
    baseline = unwrapped.baseline_action()
    total = 0.0
    length = ticks = 0
    com_sq = null_sq = tau_sq = 0.0
    slip = 0.0
    saturated = over_limit = qp_iterations = kkt = 0.0
    sigma_min = math.inf
    terms: dict[str, float] = {}
    info: dict[str, Any] = {}
    terminated = truncated = False
    while not (terminated or truncated):
        action = baseline if policy is None else policy(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        if frames is not None:
            frames.append(env.render())
        total += float(reward)
        length += 1
        n = int(info["ticks"])
        ticks += n
        com_sq += n * info["com_error_rms"] ** 2
        null_sq += n * info["null_error_rms"] ** 2
        tau_sq += n * info["torque_rms"] ** 2
        slip = max(slip, float(info["foot_slip"]))
        # Controller health (info's, see the env docs): weighted by ticks, peaks, minima.
        saturated += n * float(info["torque_saturation_frac"])
        over_limit = max(over_limit, float(info["torque_over_limit_max"]))
        sigma_min = min(sigma_min, float(info["task_jacobian_sigma_min"]))
        qp_iterations += float(info["qp_iterations"])
        kkt = max(kkt, float(info["qp_kkt_residual"]))
        for key, value in info.items():
            if key.startswith("reward_"):
                terms[key] = terms.get(key, 0.0) + float(value)
    n = max(ticks, 1)
    return {
        "return": total,
        "length": length,
        "fell": bool(info.get("fell", False)),
        "diverged": bool(info.get("diverged", False)),
        "duration_s": float(info.get("time", 0.0)),
        "com_error_rms_m": math.sqrt(com_sq / n),
        "null_error_rms": math.sqrt(null_sq / n),
        "foot_slip_max_m": slip,
        "torque_rms_Nm": math.sqrt(tau_sq / n),
        "qp_failures": int(info.get("qp_failures", 0)),
        "torque_saturation_frac": saturated / n,
        "torque_over_limit_max_Nm": over_limit,
        "task_jacobian_sigma_min": sigma_min if math.isfinite(sigma_min) else 0.0,
        "qp_iterations_mean": qp_iterations / max(length, 1),
        "qp_kkt_residual_max": kkt,
        "controller": str(info.get("controller", unwrapped.controller_kind)),
        **terms,
    }


def evaluate_baseline(
    controller: str = "idc",
    episodes: int = 1,
    seed: int | None = 0,
    env_kwargs: dict[str, Any] | None = None,
    video_path: str | Path | None = None,
    policy: Policy | None = None,
    env_id: str = "ETSCMarch-v0",
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run `episodes` episodes of an environment and return their metrics.

    Args:
        controller: the base controller, "kdc", "idc" or "osc".
        episodes: number of episodes (>= 1); episode i is reset with seed ``seed + i`` (with
            the default ``reset_noise_scale = 0`` all episodes are the same deterministic run).
        seed: base seed, or None for unseeded resets.
        env_kwargs: other ``ETSCMarchEnv`` arguments (not ``controller`` / ``render_mode``).
        video_path: if given, every episode is rendered ("rgb_array", the tracking camera) and
            written there (see :func:`write_video`; the path written is in each dict's
            ``"video"``).
        policy: ``policy(obs) -> action``; None is the analytic baseline
            (``env.unwrapped.baseline_action()``: the zero residual / nominal gains).
        env_id: a registered environment, e.g. "ETSCMarch-v0" or "ETSCMarchPush-v0".
        progress: show a tqdm progress bar over the episodes on stderr.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    env = _make_env(env_id, controller, env_kwargs, render=video_path is not None)
    frames: list[np.ndarray] | None = [] if video_path is not None else None
    results = []
    from tqdm import tqdm

    bar = tqdm(total=episodes, desc=f"{env_id} {controller}", unit="episode", disable=not progress)
    try:
        for i in range(episodes):
            results.append(run_episode(env, policy, None if seed is None else seed + i, frames))
            bar.set_postfix(falls=sum(r["fell"] for r in results), refresh=False)
            bar.update(1)
        fps = env.metadata["render_fps"]
    finally:
        bar.close()
        env.close()
    if video_path is not None and frames:
        written = write_video(video_path, frames, fps)
        for r in results:
            r["video"] = str(written)
    return results


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write RGB frames with imageio; returns the path written.

    An ``.mp4`` (or other ffmpeg format) needs ``imageio-ffmpeg`` (the ``video`` extra); without
    it the video is written as a ``.gif`` next to the requested path, with a message on stderr.
    """
    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError("writing a video needs imageio: pip install 'etsc-gym[video]'") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            gif = path.with_suffix(".gif")
            print(
                f"imageio-ffmpeg is not installed: writing {gif} instead of {path} "
                "(pip install 'etsc-gym[video]' for mp4)",
                file=sys.stderr,
            )
            path = gif
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, list(frames), duration=1000.0 / fps, loop=0)
    else:
        writer: Any = imageio.get_writer(path, fps=fps, macro_block_size=1)
        with writer:
            for frame in frames:
                writer.append_data(frame)
    return path


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Mean over episodes of each numeric metric (booleans as fractions)."""
    keys = [k for k, v in results[0].items() if isinstance(v, (int, float))]
    return {k: float(np.mean([float(r[k]) for r in results])) for k in keys}


def format_table(results: Sequence[dict[str, Any]]) -> str:
    """The per-episode table with a mean row."""
    header = "episode " + " ".join(h for _, h, _, _ in TABLE_COLUMNS)
    widths = [len(h) for _, h, _, _ in TABLE_COLUMNS]
    lines = [header]

    def row(label: str, values: dict[str, Any]) -> str:
        cells = []
        for (key, _, fmt, mult), width in zip(TABLE_COLUMNS, widths, strict=True):
            cells.append(fmt.format(float(values[key]) * mult).rjust(width))
        return f"{label:<7s} " + " ".join(cells)

    for i, r in enumerate(results):
        lines.append(row(str(i), r))
    lines.append(row("mean", summarize(results)))
    return "\n".join(lines)
