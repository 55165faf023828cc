"""The 18-muscle cycling model: pedal kinematics, de Sousa's stimulation windows, and a stimulated ride.

Rides: the selection pattern times one constant activation on the 6 stimulated muscles (the other 12 at 0, no
fatigue), ``ctrl`` written at 50 Hz, the crank loaded by ``TRAINER_DAMPING_NM_S_RAD`` (the rig's crank itself is
frictionless, and unloaded it spins up to ~270 RPM at any activation). Like de Sousa's motor-assisted start
(gear_load_v2.m: up to 200 deg/s), each ride starts at 200 deg/s; from rest the crank stalls at some angles (0 deg:
only rectus femoris is on there and its hip-flexion moment cancels most of its knee-extension one).
"""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from fesrl.physiology import cycling_pattern as cp
from fesrl.plants import cycling_model as cm
from fesrl.plants.mujoco_muscles import actuator_ids

CONTROL_PERIOD_S = 0.02
RIDE_S = 60.0
SETTLE_S = 10.0  # cadence averaged after this
START_CADENCE_RPM = 200.0 / 6.0  # de Sousa's motor start: 200 deg/s
ACTIVATIONS = (0.35, 0.5, 0.7)
ACTIVATION_FOR_30_RPM = 0.5
MAX_DRIFT_M = 2e-3


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return cm.load_cycling_model()


def test_names_order_and_frictionless_crank(model: mujoco.MjModel) -> None:
    names = tuple(model.actuator(i).name for i in range(model.nu))
    assert names == cm.MUSCLE_NAMES
    assert names[:9] == tuple(n.replace("_l", "_r") for n in names[9:])
    assert set(cp.CHANNEL_NAMES) <= set(names)
    assert model.opt.timestep == pytest.approx(0.002)
    crank_dof = model.joint(cm.CRANK_JOINT).dofadr[0]
    assert model.dof_damping[crank_dof] == 0.0 and model.dof_frictionloss[crank_dof] == 0.0
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    assert np.all(model.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE)


@pytest.mark.parametrize("angle_deg", np.arange(0.0, 360.0, 30.0))
def test_pose_at_crank_angle_meets_the_pedals(model: mujoco.MjModel, angle_deg: float) -> None:
    data = mujoco.MjData(model)
    cm.set_pose_at_crank_angle(model, data, angle_deg, cadence_rpm=45.0)
    assert cm.pedal_constraint_error_m(model, data) < 1e-3
    assert cm.crank_angle_deg(model, data) == pytest.approx(angle_deg, abs=1e-9)
    assert cm.cadence_rpm(model, data) == pytest.approx(45.0)
    equality_rows = data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert np.abs(data.efc_vel[: data.nefc][equality_rows]).max() < 1e-6  # velocities consistent with the crank
    for side in "rl":
        knee_deg = math.degrees(data.joint(f"knee_angle_{side}").qpos[0])
        assert -120.0 < knee_deg < -40.0  # flexed, the physiological way


def test_crank_angle_reads_any_real_angle(model: mujoco.MjModel) -> None:
    data = mujoco.MjData(model)
    cm.set_pose_at_crank_angle(model, data, -90.0)
    assert cm.crank_angle_deg(model, data) == pytest.approx(270.0)
    assert data.site("pedal_r").xpos[0] < data.site("pedal_l").xpos[0]  # right pedal behind (towards the rider)
    cm.set_pose_at_crank_angle(model, data, 90.0)
    assert data.site("pedal_r").xpos[0] > 0.1  # forward = away from the rider at 90 deg


@pytest.mark.parametrize(
    ("angle_deg", "cadence_rpm", "expected"),
    [
        (0.0, 0.0, [1, 0, 0, 0, 0, 0]),
        (35.0, 0.0, [1, 1, 0, 0, 0, 0]),
        (90.0, 0.0, [0, 1, 1, 0, 0, 0]),
        (150.0, 0.0, [0, 0, 1, 1, 0, 0]),
        (215.0, 0.0, [0, 0, 0, 1, 1, 0]),
        (299.9, 0.0, [0, 0, 0, 0, 0, 1]),
        (300.0, 0.0, [1, 0, 0, 0, 0, 1]),
        (-60.0, 0.0, [1, 0, 0, 0, 0, 1]),
        # 500 deg/s = 83.3 RPM: every window 30 deg earlier (quadriceps_r 270 -> 10, hamstrings_l 220 -> 320).
        (275.0, 500.0 / 6.0, [1, 0, 0, 0, 0, 1]),
        (12.0, 500.0 / 6.0, [0, 1, 0, 0, 0, 0]),
    ],
)
def test_selection_pattern_hand_checked(angle_deg: float, cadence_rpm: float, expected: list[int]) -> None:
    np.testing.assert_array_equal(cp.muscle_selection_pattern(angle_deg, cadence_rpm), expected)


def test_left_windows_are_right_plus_180() -> None:
    for angle in np.arange(0.0, 360.0, 7.5):
        for cadence in (0.0, 40.0):
            left = cp.muscle_selection_pattern(angle + 180.0, cadence)[3:]
            np.testing.assert_array_equal(left, cp.muscle_selection_pattern(angle, cadence)[:3])


def _ride(activation: float) -> dict[str, float]:
    """Ride ``RIDE_S`` with the pattern at ``activation``; every physics step sampled."""
    model = cm.load_cycling_model(crank_damping_nm_s_rad=cm.TRAINER_DAMPING_NM_S_RAD)
    data = mujoco.MjData(model)
    channels = actuator_ids(model, cp.CHANNEL_NAMES)
    legs = [model.joint(j).qposadr[0] for side in "rl" for j in cm.LEG_JOINTS[side]]
    crank = model.joint(cm.CRANK_JOINT).qposadr[0]
    substeps = round(CONTROL_PERIOD_S / model.opt.timestep)
    cm.set_pose_at_crank_angle(model, data, 0.0, START_CADENCE_RPM)
    cadences, poses, drift = [], [], 0.0
    for period in range(round(RIDE_S / CONTROL_PERIOD_S)):
        angle, cadence = cm.crank_angle_deg(model, data), cm.cadence_rpm(model, data)
        data.ctrl[:] = 0.0
        data.ctrl[channels] = activation * cp.muscle_selection_pattern(angle, cadence)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
            drift = max(drift, cm.pedal_constraint_error_m(model, data))
            poses.append(data.qpos[legs].copy())
        if period * CONTROL_PERIOD_S >= SETTLE_S:
            cadences.append(cm.cadence_rpm(model, data))
    poses_deg = np.degrees(np.array(poses))  # columns: hip_r, knee_r, hip_l, knee_l
    return {
        "mean_rpm": float(np.mean(cadences)),
        "min_rpm": float(np.min(cadences)),
        "revolutions": float(data.qpos[crank] / (2.0 * math.pi)),
        "drift_m": drift,
        "hip_min_deg": float(poses_deg[:, [0, 2]].min()),
        "hip_max_deg": float(poses_deg[:, [0, 2]].max()),
        "knee_min_deg": float(poses_deg[:, [1, 3]].min()),
        "knee_max_deg": float(poses_deg[:, [1, 3]].max()),
    }


@pytest.fixture(scope="module")
def rides() -> dict[float, dict[str, float]]:
    return {a: _ride(a) for a in ACTIVATIONS}


@pytest.mark.slow
def test_pattern_keeps_the_crank_turning(rides: dict[float, dict[str, float]]) -> None:
    ride = rides[ACTIVATION_FOR_30_RPM]
    assert ride["mean_rpm"] >= 30.0
    assert ride["min_rpm"] > 10.0  # never stalls over the last 50 s
    assert ride["revolutions"] > 30.0


@pytest.mark.slow
def test_cadence_rises_with_activation(rides: dict[float, dict[str, float]]) -> None:
    means = [rides[a]["mean_rpm"] for a in ACTIVATIONS]
    assert all(later > earlier + 5.0 for earlier, later in itertools.pairwise(means)), means


def test_constraints_and_joint_limits_hold_every_step(rides: dict[float, dict[str, float]]) -> None:
    for ride in rides.values():
        assert ride["drift_m"] < MAX_DRIFT_M
        assert -120.0 < ride["hip_min_deg"] and ride["hip_max_deg"] < 120.0
        assert -120.0 < ride["knee_min_deg"] and ride["knee_max_deg"] < 10.0
        # Knee flexion over a revolution: about 44 to 114 deg in de Sousa's model (cycling.md); ours has a pin knee.
        assert 40.0 < -ride["knee_max_deg"] < 50.0
        assert 108.0 < -ride["knee_min_deg"] < 118.0


def test_selection_pattern_broadcasts_over_arrays() -> None:
    angles = np.arange(-90.0, 450.0, 3.7)
    cadences = np.linspace(0.0, 80.0, len(angles))
    batch = cp.muscle_selection_pattern(angles, cadences)
    assert batch.shape == (len(angles), 6)
    pairs = zip(angles, cadences, strict=True)
    expected = np.stack([cp.muscle_selection_pattern(float(a), float(c)) for a, c in pairs])
    np.testing.assert_array_equal(batch, expected)
    assert cp.muscle_selection_pattern(angles[:, None], 40.0).shape == (len(angles), 1, 6)
