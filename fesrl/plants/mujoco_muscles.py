"""Compile MuJoCo models whose muscles are driven by fesrl's FES physiology instead of MuJoCo's own activation.

MuJoCo's muscle actuators integrate their own activation (``dyntype="muscle"``, explicit Euler, overshooting above
about 2 ms timesteps). FES-evoked activation follows its own, slower, first-order dynamics and fatigue
(``fesrl.physiology``), so here every muscle actuator gets ``dyntype=none``: its control input *is* the drive.

With ``gaintype=muscle`` and ``biastype=muscle`` MuJoCo computes ``force = -F0 * FL(l) * FV(v) * ctrl - F0 * FP(l)``
(MuJoCo docs, "Muscles"): the control scales the active term only. fesrl therefore sends
``ctrl = fitness * activation``, which scales active force by fitness and leaves passive force untouched, without
writing to the shared ``MjModel``.
"""

from __future__ import annotations

import mujoco
import numpy as np


def drive_muscles_directly(spec: mujoco.MjSpec) -> list[str]:
    """Turn every muscle actuator of ``spec`` into a direct-drive one (``dyntype=none``, ctrl in [0, 1]).

    Lengthranges stay as the model gives them (``mj_setLengthRange`` at run time is unreliable; docs/DESIGN.md).

    Returns:
        names of the converted actuators, in actuator order.
    """
    names = []
    for actuator in spec.actuators:
        if actuator.gaintype != mujoco.mjtGain.mjGAIN_MUSCLE:
            continue
        actuator.dyntype = mujoco.mjtDyn.mjDYN_NONE
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = np.array([0.0, 1.0])
        names.append(actuator.name)
    return names


def actuator_ids(model: mujoco.MjModel, names: tuple[str, ...] | list[str]) -> np.ndarray:
    """Actuator indices of ``names``; raises ``KeyError`` naming the first unknown one."""
    ids = []
    for name in names:
        index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if index < 0:
            raise KeyError(f"model has no actuator named {name!r}")
        ids.append(index)
    return np.asarray(ids, dtype=np.intp)
