"""Applying an episode draw's masses and friction to a MuJoCo model, and restoring the nominal."""

from __future__ import annotations

import mujoco
import numpy as np

from etsc_gym.sim.randomization import EpisodeDraw


class NominalModel:
    """The nominal MjModel arrays that an :class:`EpisodeDraw` overwrites.

    Args:
        model: the simulation's MjModel, as loaded (its friction already set).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        # Friction: every colliding geom, i.e. the floor and the 8 sole contact points (MuJoCo
        # takes the larger coefficient of a contact pair's two geoms).
        self.friction_geoms = np.flatnonzero(
            (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        )
        self.friction = model.geom_friction[self.friction_geoms, 0].copy()
        self.mass = model.body_mass.copy()
        self.inertia = model.body_inertia.copy()
        self._mass_modified = False
        self._const_data = mujoco.MjData(model)  # scratch data of mj_setConst

    def apply(self, model: mujoco.MjModel, draw: EpisodeDraw | None) -> None:
        """Restore the nominal masses and friction of `model`, then apply the draw's (if any).

        Masses and inertias are scaled by ``draw.mass_scale`` (``mj_setConst`` updating the
        derived constants), the floor's and the soles' friction set to ``draw.friction``.
        """
        scale = None if draw is None else draw.mass_scale
        if scale is not None and scale.shape != (model.nbody,):
            raise ValueError(
                f"EpisodeDraw.mass_scale has shape {scale.shape}, expected ({model.nbody},) "
                "(one factor per MuJoCo body, the world body included)"
            )
        if scale is not None or self._mass_modified:
            model.body_mass[:] = self.mass
            model.body_inertia[:] = self.inertia
            if scale is not None:
                model.body_mass[:] = self.mass * scale
                model.body_inertia[:] = self.inertia * scale[:, None]
            # Body sub-tree masses, inverse weights (constraint softness), mean inertia.
            mujoco.mj_setConst(model, self._const_data)
            self._mass_modified = scale is not None
        model.geom_friction[self.friction_geoms, 0] = self.friction
        if draw is not None and draw.friction is not None:
            model.geom_friction[self.friction_geoms, 0] = draw.friction
