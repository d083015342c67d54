"""Pictures of a simulation: an offscreen renderer kept between frames, and the passive viewer."""

from __future__ import annotations

import weakref
from typing import Any

import mujoco
import numpy as np


class OffscreenRenderer:
    """A ``mujoco.Renderer`` made on first use (and again for another size), kept until closed.

    A copy (pickle, deepcopy) starts without a renderer: a GL context does not travel.
    """

    def __init__(self) -> None:
        self._renderer: mujoco.Renderer | None = None
        self._size: tuple[int, int] = (0, 0)
        self._finalizer: weakref.finalize[Any, Any] | None = None

    def __reduce__(self) -> tuple[type[OffscreenRenderer], tuple[()]]:
        return (OffscreenRenderer, ())

    def render(
        self, model: mujoco.MjModel, data: mujoco.MjData, width: int, height: int, camera: str
    ) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of `data` from the MJCF camera `camera`."""
        renderer = self._renderer
        if renderer is None or self._size != (width, height):
            self.close()
            vis = model.vis.global_
            vis.offwidth = max(int(vis.offwidth), width)
            vis.offheight = max(int(vis.offheight), height)
            renderer = mujoco.Renderer(model, height=height, width=width)
            self._renderer, self._size = renderer, (width, height)
            # Free the GL context before interpreter shutdown if close() is never called
            # (the renderer's own __del__ fails then under OSMesa).
            self._finalizer = weakref.finalize(self, renderer.close)
        renderer.update_scene(data, camera=camera)
        return np.asarray(renderer.render(), dtype=np.uint8)

    @property
    def is_open(self) -> bool:
        """True while a renderer is held."""
        return self._renderer is not None

    def close(self) -> None:
        """Release the renderer (if one was made)."""
        if self._finalizer is not None:
            self._finalizer()
        self._renderer = None
        self._finalizer = None


def launch_viewer(model: mujoco.MjModel, data: mujoco.MjData, camera: str) -> Any:
    """A passive ``mujoco.viewer`` on (model, data), looking through the MJCF camera `camera`."""
    import mujoco.viewer

    viewer = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    viewer.cam.fixedcamid = model.camera(camera).id
    return viewer
