"""Quaternion maths, swing-twist, averaging and elbow calibration under sensor mounting misalignment."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fesrl.sensors.elbow_angle import (
    IDENTITY,
    ElbowAlignment,
    align,
    align_two_pose,
    average_quaternions,
    quat_angle_between,
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_axis_angle,
    relative_rotation,
    segment_orientations,
    swing_twist,
    twist_angle_rad,
)

ELBOW_AXIS = np.array([0.0, 0.0, 1.0])
"""Elbow axis in the upper-arm sensor's frame, as the simulated arm uses it."""

unit_vectors = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1)
angles_rad = st.floats(-math.pi + 1e-3, math.pi - 1e-3)


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    return quat_normalize(rng.normal(size=4))


def small_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    return quat_from_axis_angle(rng.normal(size=3), math.radians(rng.uniform(0, max_deg)))


def perpendicular(axis: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    v = np.cross(axis, rng.normal(size=3))
    return v / np.linalg.norm(v)


def static_samples(angle_deg, upper_q, mount_q, rng, n=50, noise_deg=0.2, axis=ELBOW_AXIS) -> np.ndarray:
    """``n`` noisy (upper, forearm) sensor pairs at a fixed pose, random sign per quaternion as a sensor may give."""
    q_upper, q_forearm = segment_orientations(angle_deg, upper_q, mount_q, axis)
    out = np.empty((n, 2, 4))
    for i in range(n):
        for j, q in enumerate((q_upper, q_forearm)):
            out[i, j] = quat_multiply(q, small_rotation(rng, noise_deg)) * rng.choice([-1.0, 1.0])
    return out


# -- quaternion maths -------------------------------------------------------------------------------------------


def test_hamilton_product_units() -> None:
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_allclose(quat_multiply(i, j), k)
    np.testing.assert_allclose(quat_multiply(j, i), -k)
    np.testing.assert_allclose(quat_multiply(i, i), -IDENTITY)
    np.testing.assert_allclose(quat_multiply(IDENTITY, [0.5, 0.1, -0.2, 0.3]), [0.5, 0.1, -0.2, 0.3])


def test_rotate_about_z_by_90_deg() -> None:
    q = quat_from_axis_angle([0, 0, 2.0], math.pi / 2)
    np.testing.assert_allclose(quat_rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(quat_rotate(quat_conjugate(q), [0.0, 1.0, 0.0]), [1.0, 0.0, 0.0], atol=1e-12)


@given(unit_vectors, st.floats(0.01, math.pi - 0.01))
def test_axis_angle_round_trip(axis: list[float], angle: float) -> None:
    back_axis, back_angle = quat_to_axis_angle(quat_from_axis_angle(axis, angle))
    np.testing.assert_allclose(back_axis, np.asarray(axis) / np.linalg.norm(axis), atol=1e-9)
    assert back_angle == pytest.approx(angle, abs=1e-9)


@given(unit_vectors, angles_rad, unit_vectors, angles_rad)
def test_product_composes_rotations_and_conjugate_inverts(a1, t1, a2, t2) -> None:
    qa, qb = quat_from_axis_angle(a1, t1), quat_from_axis_angle(a2, t2)
    v = np.array([0.3, -0.7, 0.2])
    np.testing.assert_allclose(quat_rotate(quat_multiply(qa, qb), v), quat_rotate(qa, quat_rotate(qb, v)), atol=1e-9)
    np.testing.assert_allclose(quat_multiply(qa, quat_conjugate(qa)), IDENTITY, atol=1e-12)


def test_normalize_rejects_zero() -> None:
    with pytest.raises(ValueError):
        quat_normalize(np.zeros(4))


def test_average_handles_sign_flips_where_a_plain_mean_fails() -> None:
    rng = np.random.default_rng(0)
    q_true = random_quaternion(rng)
    samples = np.array([quat_multiply(q_true, small_rotation(rng, 2.0)) for _ in range(200)])
    samples[::2] *= -1
    mean = average_quaternions(samples)
    assert math.degrees(quat_angle_between(mean, q_true)) < 0.3
    assert np.dot(mean, samples[0]) > 0  # sign of the first sample
    assert np.linalg.norm(samples.mean(axis=0)) < 0.2  # the naive mean nearly cancels out


@settings(max_examples=50)
@given(unit_vectors, angles_rad, st.floats(-math.pi * 0.9, math.pi * 0.9), st.integers(0, 2**31))
def test_twist_ignores_a_rotation_about_a_perpendicular_axis(axis, phi, psi, seed) -> None:
    n = np.asarray(axis) / np.linalg.norm(axis)
    p = perpendicular(n, np.random.default_rng(seed))
    twist, swing = quat_from_axis_angle(n, phi), quat_from_axis_angle(p, psi)
    for q in (quat_multiply(twist, swing), quat_multiply(swing, twist)):
        assert twist_angle_rad(q, n) == pytest.approx(phi, abs=1e-9)
        assert twist_angle_rad(-q, n) == pytest.approx(phi, abs=1e-9)  # q and -q: same rotation
    s, t = swing_twist(quat_multiply(swing, twist), n)
    np.testing.assert_allclose(quat_multiply(s, t), quat_multiply(swing, twist), atol=1e-9)
    assert abs(float(s[1:] @ n)) < 1e-9  # the swing has no component about the axis


# -- elbow ------------------------------------------------------------------------------------------------------


def test_segment_orientations_forward_model() -> None:
    rng = np.random.default_rng(1)
    upper, mount = random_quaternion(rng), random_quaternion(rng)
    q_upper, q_forearm = segment_orientations(0.0, upper, mount, ELBOW_AXIS)
    np.testing.assert_allclose(relative_rotation(q_upper, q_forearm), mount, atol=1e-12)
    _, q_forearm_60 = segment_orientations(60.0, upper, mount, ELBOW_AXIS)
    assert math.degrees(quat_angle_between(q_forearm, q_forearm_60)) == pytest.approx(60.0)


@pytest.mark.parametrize("seed", range(5))
def test_single_pose_calibration_within_half_a_degree_under_misalignment(seed: int) -> None:
    rng = np.random.default_rng(seed)
    upper = random_quaternion(rng)  # any upper-arm sensor orientation: it cancels
    # forearm sensor: any rotation about the elbow axis, plus up to 5 deg of tilt off it
    mount = quat_multiply(quat_from_axis_angle(ELBOW_AXIS, rng.uniform(-math.pi, math.pi)), small_rotation(rng, 5.0))
    cal = align(static_samples(90.0, upper, mount, rng), 90.0, axis=ELBOW_AXIS)
    for angle in (0.0, 20.0, 45.0, 90.0, 120.0, 145.0):
        q_upper, q_forearm = segment_orientations(angle, upper, mount, ELBOW_AXIS)
        assert cal.angle_deg(q_upper, q_forearm) == pytest.approx(angle, abs=0.5)


def test_a_badly_tilted_axis_is_detectably_wrong_and_two_pose_fixes_it() -> None:
    rng = np.random.default_rng(7)
    upper = random_quaternion(rng)
    mount = random_quaternion(rng)  # arbitrary forearm mounting: the nominal axis is meaningless
    samples_30 = static_samples(30.0, upper, mount, rng)
    nominal = align(samples_30, 30.0, axis=ELBOW_AXIS)
    cal = align_two_pose(samples_30, 30.0, static_samples(110.0, upper, mount, rng), 110.0)
    true_axis = quat_rotate(quat_conjugate(mount), ELBOW_AXIS)  # elbow axis in the forearm sensor's frame
    assert math.degrees(math.acos(np.clip(np.dot(cal.axis, true_axis), -1, 1))) < 1.0
    assert cal.method == "two_pose" and abs(cal.pose_rotation_error_deg) < 0.5
    q_upper, q_forearm = segment_orientations(130.0, upper, mount, ELBOW_AXIS)
    assert abs(nominal.angle_deg(q_upper, q_forearm) - 130.0) > 5.0
    assert cal.angle_deg(q_upper, q_forearm) == pytest.approx(130.0, abs=0.5)


def test_two_pose_axis_sign_follows_the_stated_angles() -> None:
    rng = np.random.default_rng(3)
    upper, mount = random_quaternion(rng), random_quaternion(rng)
    a = static_samples(100.0, upper, mount, rng, noise_deg=0.0)
    b = static_samples(40.0, upper, mount, rng, noise_deg=0.0)
    cal = align_two_pose(a, 100.0, b, 40.0)
    for angle in (10.0, 70.0, 140.0):
        assert cal.angle_deg(*segment_orientations(angle, upper, mount, ELBOW_AXIS)) == pytest.approx(angle, abs=1e-6)


def test_pronation_does_not_change_the_angle() -> None:
    rng = np.random.default_rng(4)
    upper, mount = random_quaternion(rng), small_rotation(rng, 3.0)
    cal = align_two_pose(static_samples(0.0, upper, mount, rng), 0.0, static_samples(90.0, upper, mount, rng), 90.0)
    long_axis = np.array([1.0, 0.0, 0.0])  # the forearm's long axis, perpendicular to the elbow axis
    for pronation_deg in (-60.0, 30.0, 80.0):
        pronated = quat_multiply(quat_from_axis_angle(long_axis, math.radians(pronation_deg)), mount)
        assert cal.angle_deg(*segment_orientations(75.0, upper, pronated, ELBOW_AXIS)) == pytest.approx(75.0, abs=0.5)


def test_sign_flipped_inputs_and_arrays() -> None:
    rng = np.random.default_rng(5)
    upper, mount = random_quaternion(rng), random_quaternion(rng)
    true_axis = quat_rotate(quat_conjugate(mount), ELBOW_AXIS)
    cal = align(static_samples(60.0, upper, mount, rng, noise_deg=0.0), 60.0, true_axis)
    q_upper, q_forearm = segment_orientations(100.0, upper, mount, ELBOW_AXIS)
    for su, sf in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        assert cal.angle_deg(su * q_upper, sf * q_forearm) == pytest.approx(100.0, abs=1e-6)
    pairs = [segment_orientations(a, upper, mount, ELBOW_AXIS) for a in (10.0, 50.0, 150.0)]
    batch = cal.angle_deg(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
    np.testing.assert_allclose(batch, [10.0, 50.0, 150.0], atol=1e-6)


def test_calibration_rejects_motion_close_poses_and_bad_shapes() -> None:
    rng = np.random.default_rng(6)
    moving = np.concatenate([static_samples(a, IDENTITY, IDENTITY, rng, n=5) for a in (40.0, 60.0)])
    with pytest.raises(ValueError, match="hold the arm still"):
        align(moving, 50.0)
    still = static_samples(40.0, IDENTITY, IDENTITY, rng)
    with pytest.raises(ValueError, match="axis undefined"):
        align_two_pose(still, 40.0, static_samples(45.0, IDENTITY, IDENTITY, rng), 45.0)
    with pytest.raises(ValueError, match="axis undefined"):  # stated 60 deg apart, measured ~0
        align_two_pose(still, 40.0, still, 100.0)
    with pytest.raises(ValueError, match="N x 2 x 4"):
        align(np.zeros((5, 4)), 0.0)


def test_calibration_json_round_trip() -> None:
    rng = np.random.default_rng(8)
    upper, mount = random_quaternion(rng), random_quaternion(rng)
    cal = align_two_pose(static_samples(20, upper, mount, rng), 20, static_samples(90, upper, mount, rng), 90)
    back = ElbowAlignment.from_dict(json.loads(json.dumps(cal.to_dict())))
    assert back == cal
    with pytest.raises(ValueError, match="unknown"):
        ElbowAlignment.from_dict({**cal.to_dict(), "offset": 1.0})
