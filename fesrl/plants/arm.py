"""The 6-muscle elbow (``myoelbow_1dof6muscles`` from the PyPI package ``myo-sim``) under FES.

Muscles TRIlong, TRIlat, TRImed, BIClong, BICshort, BRA (OpenSim arm26 lineage, CC-BY 3.0; MyoSuite, Apache-2.0).
Shoulder fixed, elbow hinge ``r_elbow_flex`` from 0 to 130 deg, 2 ms timestep as shipped, viewer-only parts
stripped (``strip_for_speed``).

- ``vertical``: sagittal plane, gravity on; one channel spread equally over the biceps group.
- ``horizontal``: the same arm with every body gravity-compensated (``gravcomp = 1``), as if on rollers on a table;
  two channels, biceps group and triceps group.
"""

from __future__ import annotations

from importlib import resources
from typing import Literal

import mujoco
import numpy as np

from fesrl.physiology.recruitment import Recruitment
from fesrl.plants.fes_mujoco import FesMujocoPlant, PhysiologyConfig
from fesrl.plants.mujoco_muscles import drive_muscles_directly

Plane = Literal["vertical", "horizontal"]

ELBOW_JOINT = "r_elbow_flex"
BICEPS_GROUP = ("BIClong", "BICshort", "BRA")
TRICEPS_GROUP = ("TRIlong", "TRIlat", "TRImed")
ARM_MEASUREMENTS = ("elbow_angle_deg", "elbow_velocity_deg_s")

ARM_RECRUITMENT = Recruitment(threshold=0.1, saturation=1.0, shape="linear")
"""Default recruitment of both arm channels: linear above a 0.1 threshold (see ``ARM_RECRUITABLE_FRACTION``)."""

ARM_RECRUITABLE_FRACTION = 0.2
"""Fraction of each stimulated muscle's force that full surface FES recruits. The bare myoelbow muscles are far
stronger than its forearm's weight (biceps group at activation 0.125 holds 94 deg); 0.2 with a linear curve makes the
steady vertical angle rise gradually from about 31 deg (rest) to about 110 deg over the intensity range
(``tests/integration/test_arm_physiology.py`` checks the span and the largest step)."""


def myoelbow_path() -> str:
    """Path of ``myoelbow_1dof6muscles.xml`` inside the installed ``myo_sim`` package."""
    root = resources.files("myo_sim") / "models" / "legacy" / "elbow" / "myoelbow_1dof6muscles.xml"
    return str(root)


def load_arm_model(plane: Plane) -> mujoco.MjModel:
    """Compile the elbow for ``plane`` with direct-drive muscles; one fresh model per call."""
    if plane not in ("vertical", "horizontal"):
        raise ValueError(f"arm plane must be 'vertical' or 'horizontal', got {plane!r}")
    spec = mujoco.MjSpec.from_file(myoelbow_path())
    drive_muscles_directly(spec)
    strip_for_speed(spec)
    if plane == "horizontal":
        for body in spec.bodies:
            body.gravcomp = 1.0
    return spec.compile()


def strip_for_speed(spec: mujoco.MjSpec) -> None:
    """Drop what only the viewer needs: bone meshes, contacts (none occur) and static bodies (fused into parents).

    Inertias are explicit in the model, so the dynamics are unchanged (same muscle forces and angles to the last
    digit); ``mj_step`` gets about 1.7x faster.
    """
    for geom in list(spec.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            spec.delete(geom)
    spec.compiler.fusestatic = True
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT


DEG_PER_RAD = 180.0 / np.pi
SETTLE_S = 3.0
"""Time the unstimulated arm is simulated before a test trajectory so that it starts at rest, in s."""


class ArmPlant(FesMujocoPlant):
    """The elbow plant. Measurements: ``[elbow_angle_deg, elbow_velocity_deg_s]``.

    Args:
        plane: ``vertical`` (1 channel: biceps) or ``horizontal`` (2 channels: biceps, triceps).
        physiology: physiology settings; ``None`` uses the arm defaults above.
        initial_angle_range_deg: range of random initial elbow angles.
    """

    measurement_names = ARM_MEASUREMENTS

    def __init__(
        self,
        plane: Plane,
        physiology: PhysiologyConfig | None = None,
        initial_angle_range_deg: tuple[float, float] = (20.0, 110.0),
    ) -> None:
        model = load_arm_model(plane)
        if plane == "vertical":
            channels, groups = ("biceps",), (BICEPS_GROUP,)
        else:
            channels, groups = ("biceps", "triceps"), (BICEPS_GROUP, TRICEPS_GROUP)
        physiology = physiology or PhysiologyConfig(
            recruitment=ARM_RECRUITMENT, recruitable_fraction=ARM_RECRUITABLE_FRACTION
        )
        super().__init__(model, channels, groups, physiology)
        self.plane = plane
        self._joint = model.joint(ELBOW_JOINT)
        self._qpos = int(self._joint.qposadr[0])
        self._qvel = int(self._joint.dofadr[0])
        self.angle_limits_deg = tuple(float(x) for x in np.degrees(self._joint.range))
        self.initial_angle_range_deg = initial_angle_range_deg

    def _measure_values(self) -> np.ndarray:
        return np.array([self.data.qpos[self._qpos], self.data.qvel[self._qvel]]) * DEG_PER_RAD

    def _set_initial_state(self, rng: np.random.Generator | None, target: float | None) -> None:
        if rng is not None:
            low, high = self.initial_angle_range_deg
            self.data.qpos[self._qpos] = np.radians(rng.uniform(low, high))
            return
        # Default: the unstimulated arm at rest, found by letting it settle from the model's reference pose.
        self.data.ctrl[:] = 0.0
        mujoco.mj_step(self.model, self.data, nstep=round(SETTLE_S / self.model.opt.timestep))
        self.data.time = 0.0
