"""Reading the feet from MuJoCo: the sole contact wrenches and the sole kinematics (Python).

:class:`ContactSensor` sums each foot's MuJoCo contact forces into a wrench about its sole
origin (the loop ``etsc_gym._native.Stepper.measure`` runs in C++) and reads the sole origins
and their velocities.
"""

from __future__ import annotations

import mujoco
import numpy as np

from etsc_gym.model.robot import FOOT_FRAMES
from etsc_gym.sim.records import Measured


def contact_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Per MuJoCo geom, the foot (0 left, 1 right) of a sole contact point, else -1.

    The paper robot's MJCF: the colliding geoms of the bodies ``left_foot`` and ``right_foot``
    (a described robot's are :func:`described_contact_geoms`).
    """
    geom_foot = np.full(model.ngeom, -1, dtype=np.intp)
    for k, side in enumerate(("left", "right")):
        body = model.body(f"{side}_foot").id
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == body and model.geom_contype[g]:
                geom_foot[g] = k
    if np.count_nonzero(geom_foot >= 0) != 8:
        raise ValueError(f"expected 4 contact geoms per foot, found {np.sum(geom_foot >= 0)}")
    return geom_foot


def described_contact_geoms(
    model: mujoco.MjModel, feet: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Per MuJoCo geom, the foot (0 left, 1 right) of a sole contact point, else -1.

    Args:
        model: the MjModel of ``etsc_gym.robots.build_mujoco``.
        feet: its ``MujocoRobot.contact_geoms``: each sole's contact sphere geom ids.
    """
    geom_foot = np.full(model.ngeom, -1, dtype=np.intp)
    for k, ids in enumerate(feet):
        if len(ids) == 0:
            raise ValueError(f"foot {k} has no contact geoms")
        geom_foot[np.asarray(ids, dtype=np.intp)] = k
    return geom_foot


class ContactSensor:
    """The feet of one MuJoCo model: which touch the floor, their wrenches and sole motion.

    Args:
        model: the robot's MjModel (the paper robot's sole sites are named as
            ``FOOT_FRAMES``).
        geom_foot: per geom the foot of its contact point, else -1 (default: the paper
            robot's, :func:`contact_geoms`).
        sole_sites: the (left, right) sole site ids (default: the sites ``FOOT_FRAMES``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        geom_foot: np.ndarray | None = None,
        sole_sites: tuple[int, int] | None = None,
    ) -> None:
        self.geom_foot = contact_geoms(model) if geom_foot is None else geom_foot
        sites = [model.site(name).id for name in FOOT_FRAMES] if sole_sites is None else sole_sites
        self.sole_sites = np.array(list(sites))
        self.sole_site_ids = tuple(int(i) for i in self.sole_sites)
        self._site_vel = np.zeros(6)  # mj_objectVelocity's output
        self._f6 = np.zeros(6)  # one contact's force in its contact frame (mj_contactForce)

    def measure(self, model: mujoco.MjModel, d: mujoco.MjData) -> Measured:
        """Which feet touch the floor, and each foot's contact wrench about its sole origin.

        A foot touches when one of its sole points has a contact that pushes it up. The
        contact normal points from geom1 to geom2, so the force on the robot is +f when the
        sole point is geom2 and -f when it is geom1.
        """
        sums = [[0.0] * 6, [0.0] * 6]
        touching = [False, False]
        if d.ncon:
            # A handful of contacts: Python floats beat numpy's per-call overhead here.
            con = d.contact
            geoms = con.geom
            foot1, foot2 = self.geom_foot[geoms[:, 0]], self.geom_foot[geoms[:, 1]]
            idx = np.flatnonzero((foot1 >= 0) | (foot2 >= 0)).tolist()
            if idx:
                frames = con.frame[idx].tolist()
                positions = con.pos[idx].tolist()
                soles = d.site_xpos[self.sole_sites].tolist()
                feet1, feet2 = foot1[idx].tolist(), foot2[idx].tolist()
                f6 = self._f6
                for j, i in enumerate(idx):
                    k, sign = (feet1[j], -1.0) if feet1[j] >= 0 else (feet2[j], 1.0)
                    mujoco.mj_contactForce(model, d, i, f6)
                    c0, c1, c2 = f6[0:3].tolist()
                    a = frames[j]  # rows: the contact normal and the two tangents
                    fx = sign * (a[0] * c0 + a[3] * c1 + a[6] * c2)
                    fy = sign * (a[1] * c0 + a[4] * c1 + a[7] * c2)
                    fz = sign * (a[2] * c0 + a[5] * c1 + a[8] * c2)
                    if fz <= 0.0:
                        continue
                    touching[k] = True
                    p, o = positions[j], soles[k]
                    rx, ry, rz = p[0] - o[0], p[1] - o[1], p[2] - o[2]
                    w = sums[k]
                    w[0] += fx
                    w[1] += fy
                    w[2] += fz
                    w[3] += ry * fz - rz * fy
                    w[4] += rz * fx - rx * fz
                    w[5] += rx * fy - ry * fx
        wrenches = np.array(sums)
        wrenches.flags.writeable = False
        return Measured(in_contact=(touching[0], touching[1]), wrenches=wrenches)

    def soles(self, model: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Sole origins (2, 3) [m] and their linear velocities (2, 3) [m/s], world axes."""
        vel = self._site_vel
        velocities = np.empty((2, 3))
        for k, site in enumerate(self.sole_site_ids):
            mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
            velocities[k] = vel[3:6]
        positions = d.site_xpos[self.sole_sites]  # fancy indexing: a copy
        positions.flags.writeable = False
        velocities.flags.writeable = False
        return positions, velocities
