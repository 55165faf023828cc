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

from fesrl.plants.fes_mujoco import FesMujocoPlant, PhysiologyConfig
from fesrl.plants.mujoco_muscles import drive_muscles_directly
from fesrl.plants.person import Person, nominal_person

Plane = Literal["vertical", "horizontal"]

ELBOW_JOINT = "r_elbow_flex"
BICEPS_GROUP = ("BIClong", "BICshort", "BRA")
TRICEPS_GROUP = ("TRIlong", "TRIlat", "TRImed")
ARM_MEASUREMENTS = ("elbow_angle_deg", "elbow_velocity_deg_s")

ARM_MUSCLE_ROLES = {"biceps": ("elbow_flexors",) * 3, "triceps": ("elbow_extensors",) * 3}
"""3CC-r muscle group of each muscle a channel stimulates (``fesrl.plants.person``)."""


def myoelbow_path() -> str:
    """Path of ``myoelbow_1dof6muscles.xml`` inside the installed ``myo_sim`` package."""
    root = resources.files("myo_sim") / "models" / "legacy" / "elbow" / "myoelbow_1dof6muscles.xml"
    return str(root)


FOREARM_BODY = "r_ulna_radius_hand"
PASSIVE_FORCE_PARAM = 7
"""Index of ``fpmax`` (passive force at ``lmax``, in units of F0) in a MuJoCo muscle's ``biasprm`` (MuJoCo docs)."""


def load_arm_model(
    plane: Plane,
    flexor_passive_scale: float = 1.0,
    extensor_passive_scale: float = 1.0,
    forearm_mass_kg: float | None = None,
) -> mujoco.MjModel:
    """Compile the elbow for ``plane`` with direct-drive muscles; one fresh model per call.

    Args:
        plane: ``vertical`` or ``horizontal``.
        flexor_passive_scale: factor on the passive force (``fpmax``) of the biceps group; 1 = myoelbow as shipped.
        extensor_passive_scale: the same for the triceps group.
        forearm_mass_kg: mass of the forearm-and-hand body in kg (its inertia scales with it); ``None`` keeps the
            model's 1.53 kg.
    """
    if plane not in ("vertical", "horizontal"):
        raise ValueError(f"arm plane must be 'vertical' or 'horizontal', got {plane!r}")
    spec = mujoco.MjSpec.from_file(myoelbow_path())
    drive_muscles_directly(spec)
    strip_for_speed(spec)
    for actuator in spec.actuators:
        flexor = actuator.name in BICEPS_GROUP
        actuator.biasprm[PASSIVE_FORCE_PARAM] *= flexor_passive_scale if flexor else extensor_passive_scale
    if forearm_mass_kg is not None:
        forearm = spec.body(FOREARM_BODY)
        forearm.inertia = forearm.inertia * (forearm_mass_kg / forearm.mass)
        forearm.mass = forearm_mass_kg
    if plane == "horizontal":
        for body in spec.bodies:
            body.gravcomp = 1.0
    return spec.compile()


def strip_for_speed(spec: mujoco.MjSpec) -> None:
    """Drop what only the viewer needs: bone meshes, contacts (none occur) and static bodies (fused into parents).

    Inertias are explicit in the model, so the dynamics are unchanged (same muscle forces and angles to the last
    digit); ``mj_step`` gets faster (docs/notes.md, "Models"; ``scripts/bench_sim.py``).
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
        person: the simulated person (``None``: ``person=nominal``): passive force and forearm mass, and the
            physiology unless ``physiology`` is given.
        physiology: physiology settings that replace the person's (e.g. an emulated person's recruitment).
        initial_angle_range_deg: range of random initial elbow angles.
        random_initial_fitness: lowest fitness of a random training episode's initial state.
    """

    measurement_names = ARM_MEASUREMENTS

    def __init__(
        self,
        plane: Plane,
        person: Person | None = None,
        physiology: PhysiologyConfig | None = None,
        initial_angle_range_deg: tuple[float, float] = (0.0, 110.0),
        random_initial_fitness: float = 0.6,
    ) -> None:
        person = person or nominal_person()
        arm = person.arm
        model = load_arm_model(plane, arm.flexor_passive_scale, arm.extensor_passive_scale, arm.forearm_mass_kg)
        channels = ("biceps",) if plane == "vertical" else ("biceps", "triceps")
        groups = tuple(BICEPS_GROUP if channel == "biceps" else TRICEPS_GROUP for channel in channels)
        roles = tuple(role for channel in channels for role in ARM_MUSCLE_ROLES[channel])
        physiology = physiology or person.physiology("arm", roles, random_initial_fitness)
        super().__init__(model, channels, groups, physiology)
        self.person = person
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
