"""Record a video of ETSCMarch-v0 from the tracking camera (offscreen, no display needed).

    python examples/record_video.py --steps 150 --out march.mp4

Runs the analytic baseline (zero action) or, with ``--random``, uniform random actions scaled
by 0.3. Writes an mp4 with imageio-ffmpeg, or a gif if it is not installed.
"""

from __future__ import annotations

import argparse

import numpy as np

from etsc_gym.control.config import CONTROLLERS
from etsc_gym.envs.evaluate import write_video
from etsc_gym.envs.march import ETSCMarchEnv


def _frame(env: ETSCMarchEnv) -> np.ndarray:
    image = env.render()
    assert image is not None  # render_mode="rgb_array"
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150, help="env steps (50 Hz)")
    parser.add_argument("--controller", choices=CONTROLLERS, default="idc")
    parser.add_argument("--random", action="store_true", help="random actions instead of zero")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--out", default="march.mp4")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = ETSCMarchEnv(
        controller=args.controller, render_mode="rgb_array", width=args.width, height=args.height
    )
    rng = np.random.default_rng(args.seed)
    env.reset(seed=args.seed)
    frames = [_frame(env)]
    for _ in range(args.steps):
        action = env.baseline_action()
        if args.random:
            action = (0.3 * rng.uniform(-1.0, 1.0, env.action_space.shape)).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        frames.append(_frame(env))
        if terminated or truncated:
            env.reset()
    path = write_video(args.out, frames, env.metadata["render_fps"])
    env.close()
    print(f"wrote {path} ({len(frames)} frames at {env.metadata['render_fps']} fps)")


if __name__ == "__main__":
    main()
