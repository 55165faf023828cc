"""The FES-cycling plant: 18-muscle legs on a crank (``cycling_model``), 6 stimulated muscles, cadence measured.

Measurements: ``[crank_angle_deg, cadence_rpm]``; crank angle 0 = right pedal at the top, increasing forward.
"""

from __future__ import annotations

import numpy as np

from fesrl.physiology.cycling_pattern import CHANNEL_NAMES
from fesrl.plants.cycling_model import (
    cadence_rpm,
    crank_angle_deg,
    load_cycling_model,
    set_pose_at_crank_angle,
)
from fesrl.plants.fes_mujoco import FesMujocoPlant, PhysiologyConfig
from fesrl.plants.person import Person, nominal_person

CYCLING_MUSCLE_ROLES = {"rect_fem": "knee_extensors", "glut_max": "generic", "hamstrings": "generic"}
"""3CC-r muscle group of each stimulated muscle (``fesrl.plants.person``)."""

CRANK_LOAD_NM_S_RAD = 0.5
"""Viscous trainer load on the crank in N m s/rad (about 2 N m at 40 RPM); our assumption. The model's crank is
frictionless, and unloaded no constant stimulation settles below ~250 RPM (only the muscles' force-velocity curve
limits it), so cadence could not be controlled by intensity at all; de Sousa's rig loaded the crank too."""

RANDOM_CADENCE_RANGE_RPM = (20.0, 55.0)
"""Initial cadence of random training episodes."""


class CyclingPlant(FesMujocoPlant):
    """FES cycling on a recumbent trike with a viscous trainer load.

    Args:
        person: the simulated person (``None``: ``person=nominal``); its ``legs`` settings apply.
        physiology: physiology settings that replace the person's.
        random_initial_fitness: lowest fitness of a random training episode's initial state.
        crank_load_nm_s_rad: viscous crank load in N m s/rad (``CRANK_LOAD_NM_S_RAD``); 0 is the frictionless,
            unloaded crank.
    """

    measurement_names = ("crank_angle_deg", "cadence_rpm")

    def __init__(
        self,
        person: Person | None = None,
        physiology: PhysiologyConfig | None = None,
        crank_load_nm_s_rad: float = CRANK_LOAD_NM_S_RAD,
        random_initial_fitness: float = 0.6,
    ) -> None:
        model = load_cycling_model(crank_damping_nm_s_rad=crank_load_nm_s_rad)
        person = person or nominal_person()
        roles = tuple(CYCLING_MUSCLE_ROLES[name.rsplit("_", 1)[0]] for name in CHANNEL_NAMES)
        physiology = physiology or person.physiology("legs", roles, random_initial_fitness)
        self.person = person
        super().__init__(model, CHANNEL_NAMES, tuple((name,) for name in CHANNEL_NAMES), physiology)

    def _measure_values(self) -> np.ndarray:
        return np.array([crank_angle_deg(self.model, self.data), cadence_rpm(self.model, self.data)])

    def _set_initial_state(self, rng: np.random.Generator | None, target: float | None) -> None:
        if rng is not None:
            angle, cadence = rng.uniform(0.0, 360.0), rng.uniform(*RANDOM_CADENCE_RANGE_RPM)
        else:  # a test starts at the first target cadence, as if a motor had brought the crank up to speed
            angle, cadence = 0.0, 0.0 if target is None else float(target)
        set_pose_at_crank_angle(self.model, self.data, angle, cadence)
