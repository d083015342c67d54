"""ETSCMarch-v0 rendering: offscreen rgb_array frames, human mode, videos, MUJOCO_GL choice."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (sets MUJOCO_GL before MuJoCo is imported)
from etsc_gym.envs.evaluate import evaluate_baseline, write_video
from etsc_gym.envs.march import ETSCMarchEnv

HAS_DISPLAY = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _can_render() -> bool:
    env = ETSCMarchEnv(render_mode="rgb_array", width=32, height=24)
    try:
        env.reset(seed=0)
        env.render()
        return True
    except Exception:  # no GL backend on this machine
        return False
    finally:
        env.close()


needs_gl = pytest.mark.skipif(not _can_render(), reason="no OpenGL backend (MUJOCO_GL)")


@needs_gl
def test_rgb_array_shows_the_robot() -> None:
    """rgb_array is (height, width, 3) uint8 and the robot is visible (hiding it changes it)."""
    env = ETSCMarchEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(28, np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # not a blank frame
    model = env.sim.model
    robot = model.geom_bodyid != 0  # every geom but the floor's (world body)
    model.geom_rgba[robot, 3] = 0.0
    hidden = env.render()
    changed = np.any(frame != hidden, axis=2).mean()
    assert changed > 0.02, changed  # the robot covers a good part of the tracking view
    env.close()


@needs_gl
def test_render_size_and_camera_track() -> None:
    """A frame larger than the MJCF's offscreen buffer works; the camera follows the robot."""
    env = ETSCMarchEnv(render_mode="rgb_array", width=800, height=600)
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (600, 800, 3)
    env.sim.data.qpos[0] += 0.05  # move the robot; trackcom keeps it in view
    import mujoco

    mujoco.mj_forward(env.sim.model, env.sim.data)
    again = env.render()
    assert again is not None and again.std() > 5.0
    env.close()


@needs_gl
def test_close_releases_renderer() -> None:
    """close() frees the renderer; closing twice is fine; rendering after close works again."""
    env = ETSCMarchEnv(render_mode="rgb_array", width=32, height=24)
    env.reset(seed=0)
    env.render()
    assert env.sim.renderer_open
    env.close()
    assert not env.sim.renderer_open
    env.close()
    assert env.render().shape == (24, 32, 3)
    env.close()


@needs_gl
def test_render_checkers() -> None:
    """Gymnasium's and SB3's checkers pass with render_mode="rgb_array"."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(ETSCMarchEnv(render_mode="rgb_array", width=32, height=24, episode_duration=1.4))
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and "Not able to test alternative render modes" in msgs[0], msgs
    if HAS_DISPLAY:
        check_env(gym.make("ETSCMarch-v0", episode_duration=1.4).unwrapped)


def test_render_without_mode_warns() -> None:
    """render() without a render_mode returns None with a warning."""
    env = ETSCMarchEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.skipif(HAS_DISPLAY, reason="checks the headless error")
def test_human_mode_without_display_raises() -> None:
    """render_mode="human" with no display raises a clear RuntimeError (no process exit)."""
    env = ETSCMarchEnv(render_mode="human")
    with pytest.raises(RuntimeError, match="display"):
        env.reset(seed=0)
    env.close()


@pytest.mark.skipif(not HAS_DISPLAY, reason="needs a display")
def test_human_mode_with_display() -> None:
    """render_mode="human" opens the viewer on reset and updates it each step."""
    env = ETSCMarchEnv(render_mode="human", episode_duration=1.4)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(28, np.float32))
    env.close()
    assert env._viewer is None


@needs_gl
def test_evaluate_writes_video(tmp_path: Path) -> None:
    """evaluate_baseline(video_path=...) renders every step into an mp4 (or gif fallback)."""
    imageio = pytest.importorskip("imageio.v2")
    path = tmp_path / "march.mp4"
    results = evaluate_baseline(
        "idc", 1, 0, {"episode_duration": 1.4, "width": 64, "height": 48}, video_path=path
    )
    written = Path(results[0]["video"])
    assert written.is_file() and written.stat().st_size > 0
    frames = imageio.mimread(written, memtest=False)
    assert len(frames) == 71  # the reset frame + 70 steps
    assert frames[0].shape[:2] == (48, 64)


def test_video_gif_fallback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without imageio-ffmpeg an mp4 request writes a gif instead and says so."""
    pytest.importorskip("imageio")
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    frames = [np.full((8, 8, 3), i * 20, np.uint8) for i in range(5)]
    written = write_video(tmp_path / "v.mp4", frames, fps=50)
    assert written == tmp_path / "v.gif" and written.is_file()
    assert "v.gif" in capsys.readouterr().err


def test_mujoco_gl_selection() -> None:
    """Without a display, import etsc_gym picks osmesa/egl; an explicit MUJOCO_GL is kept."""
    code = "import os, etsc_gym; print(os.environ.get('MUJOCO_GL'))"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)
    chosen = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    import ctypes.util

    expected = "osmesa" if ctypes.util.find_library("OSMesa") else "egl"
    if expected == "egl" and not ctypes.util.find_library("EGL"):
        expected = "None"
    assert chosen == expected
    env["MUJOCO_GL"] = "glfw"
    kept = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert kept == "glfw"
    env.pop("MUJOCO_GL")
    env["DISPLAY"] = ":99"
    with_display = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert with_display == "None"
