"""Elbow flexion from two orientation sensors (upper arm, forearm): quaternion maths and static alignment.

Conventions: quaternions are numpy arrays ``(w, x, y, z)`` (the BNO055 register order), Hamilton product, and a
sensor's orientation ``q`` maps sensor-frame vectors to the world: ``v_world = q v_sensor q*``. Functions broadcast
over leading axes (``(..., 4)``). Angles are rad in the maths helpers and deg at the elbow interface.

The elbow angle: the forearm sensor relative to the upper-arm sensor is ``q_rel = conj(q_upper) * q_forearm``.
With ``q_upper`` the upper-arm sensor, ``a`` the elbow axis in it, ``M`` the forearm sensor's mounting and ``theta``
the flexion, ``q_rel = R(a, theta) M``; relative to a reference pose ``q_ref`` (flexion ``theta_0``)
``conj(q_ref) q_rel = R(conj(M) a, theta - theta_0)``: a pure rotation about the elbow axis expressed in the forearm
sensor's frame, whatever the mountings. The angle is ``theta_0`` plus the twist of that rotation about the
aligned axis (swing-twist decomposition), so forearm pronation about a perpendicular axis is ignored.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

ArrayLike = np.ndarray | Sequence[float] | Sequence[Sequence[float]]
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
DEFAULT_MAX_SPREAD_DEG = 5.0
"""Largest rotation of any alignment sample away from the mean: above it the arm was not held still."""
DEFAULT_MIN_SEPARATION_DEG = 20.0
"""Two alignment poses closer than this give a poorly defined elbow axis."""
_EPS = 1e-12


# -- quaternion maths -------------------------------------------------------------------------------------------


def quat_multiply(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), shape ``(..., 4)``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> np.ndarray:
    """``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: ArrayLike) -> np.ndarray:
    """Unit quaternion(s) in the direction of ``q``.

    Raises:
        ValueError: if any ``q`` is (near) zero.
    """
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < _EPS):
        raise ValueError("cannot normalise a zero quaternion")
    return q / norm


def quat_rotate(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Rotate vector(s) ``v`` (``(..., 3)``) by unit quaternion(s) ``q``: ``q v q*``."""
    v = np.asarray(v, dtype=float)
    qv = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    return quat_multiply(quat_multiply(q, qv), quat_conjugate(q))[..., 1:]


def quat_from_axis_angle(axis: ArrayLike, angle_rad: float | np.ndarray) -> np.ndarray:
    """Rotation by ``angle_rad`` (rad, right-handed) about ``axis`` (any non-zero length)."""
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < _EPS):
        raise ValueError("rotation axis must be non-zero")
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis / norm], axis=-1)


def quat_to_axis_angle(q: ArrayLike) -> tuple[np.ndarray, float]:
    """Axis (unit, 3) and angle (rad, in [0, pi]) of one rotation; the axis is x for the identity."""
    q = quat_normalize(q)
    if q[0] < 0:
        q = -q
    sin_half = float(np.linalg.norm(q[1:]))
    angle = 2.0 * math.atan2(sin_half, float(q[0]))
    axis = q[1:] / sin_half if sin_half > _EPS else np.array([1.0, 0.0, 0.0])
    return axis, angle


def quat_angle_between(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) between orientations ``a`` and ``b``; sign of either is irrelevant."""
    dot = np.abs(np.sum(quat_normalize(a) * quat_normalize(b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def average_quaternions(qs: ArrayLike, weights: ArrayLike | None = None) -> np.ndarray:
    """Mean orientation of ``qs`` (``(N, 4)``): the principal eigenvector of ``sum w q q^T``.

    Markley et al., "Averaging Quaternions", J. Guid. Control Dyn. 30(4), 2007. ``q q^T`` is the same for ``q`` and
    ``-q``, so sign flips between samples do not matter; the result is returned with the sign of the first sample.
    """
    qs = quat_normalize(np.atleast_2d(np.asarray(qs, dtype=float)))
    w = np.ones(len(qs)) if weights is None else np.asarray(weights, dtype=float)
    m = np.einsum("n,ni,nj->ij", w, qs, qs)
    _, vectors = np.linalg.eigh(m)
    mean = vectors[:, -1]
    return mean if float(mean @ qs[0]) >= 0 else -mean


def twist_angle_rad(q: ArrayLike, axis: ArrayLike) -> np.ndarray:
    """Angle (rad, in [-pi, pi]) of the twist of ``q`` about unit ``axis`` (swing-twist decomposition).

    The twist is ``normalise(w, (v . n) n)``; the same for ``q = swing * twist`` and ``q = twist * swing'``, and for
    ``q`` and ``-q``. It is undefined for a 180 deg rotation about an axis perpendicular to ``n`` (0 returned).
    """
    q = np.asarray(q, dtype=float)
    n = np.asarray(axis, dtype=float)
    n = n / np.linalg.norm(n)
    angle = 2.0 * np.arctan2(q[..., 1:] @ n, q[..., 0])
    return np.arctan2(np.sin(angle), np.cos(angle))  # wrap to [-pi, pi]


def swing_twist(q: ArrayLike, axis: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Split unit ``q`` into ``swing * twist``: twist about ``axis``, swing about an axis perpendicular to it."""
    twist = quat_from_axis_angle(axis, twist_angle_rad(q, axis))
    return quat_multiply(q, quat_conjugate(twist)), twist


# -- elbow ------------------------------------------------------------------------------------------------------


def relative_rotation(q_upper: ArrayLike, q_forearm: ArrayLike) -> np.ndarray:
    """``conj(q_upper) * q_forearm``: the forearm sensor's orientation in the upper-arm sensor's frame."""
    return quat_multiply(quat_conjugate(q_upper), q_forearm)


class AngleReading(NamedTuple):
    """One elbow measurement."""

    angle_deg: float
    """Elbow flexion, deg."""
    time_s: float
    """``time.monotonic()`` when it was taken, s."""
    upper_q: np.ndarray | None = None
    """Upper-arm sensor orientation (w, x, y, z) as read; None for sources without IMUs."""
    forearm_q: np.ndarray | None = None
    """Forearm sensor orientation (w, x, y, z) as read; None for sources without IMUs."""


@dataclass(frozen=True)
class ElbowAlignment:
    """What turns two sensor orientations into an elbow angle (see the module docstring)."""

    reference_q: tuple[float, float, float, float]
    """Mean relative rotation ``conj(q_upper) q_forearm`` at the reference pose, (w, x, y, z)."""
    reference_angle_deg: float
    """Elbow flexion at the reference pose, deg."""
    axis: tuple[float, float, float]
    """Unit elbow axis in the forearm sensor's frame; flexion is positive about it."""
    method: str = "single_pose"
    """``single_pose`` (axis given) or ``two_pose`` (axis estimated)."""
    pose_rotation_error_deg: float | None = None
    """Two-pose only: measured rotation between the poses minus the stated angle difference, deg."""

    def angle_deg(self, q_upper: ArrayLike, q_forearm: ArrayLike) -> float | np.ndarray:
        """Elbow flexion, deg, for one pair of orientations (float) or ``(..., 4)`` arrays of them."""
        delta = quat_multiply(quat_conjugate(self.reference_q), relative_rotation(q_upper, q_forearm))
        angle = self.reference_angle_deg + np.degrees(twist_angle_rad(delta, self.axis))
        return float(angle) if np.ndim(angle) == 0 else angle

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict."""
        return {
            "reference_q": list(self.reference_q),
            "reference_angle_deg": self.reference_angle_deg,
            "axis": list(self.axis),
            "method": self.method,
            "pose_rotation_error_deg": self.pose_rotation_error_deg,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ElbowAlignment:
        """Inverse of ``to_dict``; rejects unknown keys.

        Raises:
            ValueError: on unknown keys or malformed quaternion/axis.
        """
        unknown = set(data) - {"reference_q", "reference_angle_deg", "axis", "method", "pose_rotation_error_deg"}
        if unknown:
            raise ValueError(f"unknown ElbowAlignment keys: {sorted(unknown)}")
        q = _unit(np.asarray(data["reference_q"], dtype=float).reshape(4))
        axis = _unit(np.asarray(data["axis"], dtype=float).reshape(3))
        error = data.get("pose_rotation_error_deg")
        return cls(
            reference_q=_as_tuple(q),
            reference_angle_deg=float(data["reference_angle_deg"]),
            axis=_as_tuple(axis),
            method=str(data.get("method", "single_pose")),
            pose_rotation_error_deg=None if error is None else float(error),
        )


def _unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to length 1; returned as is when already unit, so that dict round trips are exact."""
    norm = float(np.linalg.norm(v))
    if norm < _EPS:
        raise ValueError("elbow axis and reference quaternion must be non-zero")
    return v if abs(norm - 1.0) < 1e-12 else v / norm


def _as_tuple(v: np.ndarray) -> Any:
    return tuple(float(x) for x in v)


def mean_relative_rotation(samples: ArrayLike, max_spread_deg: float = DEFAULT_MAX_SPREAD_DEG) -> np.ndarray:
    """Mean ``conj(q_upper) q_forearm`` of static samples ``(N, 2, 4)`` (upper, forearm per sample).

    Raises:
        ValueError: on a wrong shape, or if a sample lies more than ``max_spread_deg`` from the mean (arm moved).
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 3 or samples.shape[1:] != (2, 4) or len(samples) == 0:
        raise ValueError(f"alignment samples must be N x 2 x 4 (upper, forearm quaternions), got {samples.shape}")
    rel = relative_rotation(quat_normalize(samples[:, 0]), quat_normalize(samples[:, 1]))
    mean = average_quaternions(rel)
    spread_deg = float(np.degrees(np.max(quat_angle_between(rel, mean))))
    if spread_deg > max_spread_deg:
        raise ValueError(f"alignment samples spread {spread_deg:.1f} deg > {max_spread_deg} deg: hold the arm still")
    return mean


def align(
    samples: ArrayLike,
    reference_angle_deg: float,
    axis: ArrayLike = (0.0, 0.0, 1.0),
    max_spread_deg: float = DEFAULT_MAX_SPREAD_DEG,
) -> ElbowAlignment:
    """Single-pose alignment: static samples at a known flexion, elbow axis given.

    Args:
        samples: ``(N, 2, 4)`` orientations (upper arm, forearm) held still at the reference pose.
        reference_angle_deg: elbow flexion at that pose, deg (e.g. 90 with the forearm horizontal).
        axis: elbow axis in the forearm sensor's frame (e.g. z when the sensor's z is strapped along the axis).
            An axis off by ``b`` deg reads a rotation ``phi`` as ``2 atan(cos(b) tan(phi / 2))``: about 0.2 deg
            low at 90 deg for ``b = 5``; use ``align_two_pose`` to estimate it instead.
        max_spread_deg: see ``mean_relative_rotation``.
    """
    mean = mean_relative_rotation(samples, max_spread_deg)
    return ElbowAlignment(_as_tuple(mean), float(reference_angle_deg), _as_tuple(_unit(np.asarray(axis, float))))


def align_two_pose(
    samples_a: ArrayLike,
    angle_a_deg: float,
    samples_b: ArrayLike,
    angle_b_deg: float,
    max_spread_deg: float = DEFAULT_MAX_SPREAD_DEG,
    min_separation_deg: float = DEFAULT_MIN_SEPARATION_DEG,
) -> ElbowAlignment:
    """Two-pose alignment: the elbow axis is the axis of the rotation between two static poses.

    Pose ``a`` is the reference. The axis is signed so that flexion grows from ``a`` to ``b`` when
    ``angle_b_deg > angle_a_deg``. Any swing between the poses (e.g. pronation) tilts the estimate: keep the
    forearm's roll the same in both.

    Raises:
        ValueError: if the poses are less than ``min_separation_deg`` apart (measured or stated), or see
            ``mean_relative_rotation``.
    """
    stated_deg = float(angle_b_deg) - float(angle_a_deg)
    if abs(stated_deg) < min_separation_deg:
        raise ValueError(f"poses {abs(stated_deg):.1f} deg apart < {min_separation_deg} deg: axis undefined")
    mean_a = mean_relative_rotation(samples_a, max_spread_deg)
    mean_b = mean_relative_rotation(samples_b, max_spread_deg)
    axis, angle_rad = quat_to_axis_angle(quat_multiply(quat_conjugate(mean_a), mean_b))
    measured_deg = math.degrees(angle_rad)
    if measured_deg < min_separation_deg:
        raise ValueError(f"poses measured {measured_deg:.1f} deg apart < {min_separation_deg} deg: axis undefined")
    if stated_deg < 0:
        axis = -axis
    return ElbowAlignment(
        reference_q=_as_tuple(mean_a),
        reference_angle_deg=float(angle_a_deg),
        axis=_as_tuple(axis),
        method="two_pose",
        pose_rotation_error_deg=measured_deg - abs(stated_deg),
    )


def segment_orientations(
    elbow_angle_deg: float,
    upper_arm_q: ArrayLike = IDENTITY,
    forearm_mount_q: ArrayLike = IDENTITY,
    axis: ArrayLike = (0.0, 0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray]:
    """World orientations of the two sensors at a given flexion (the forward model an emulator uses).

    Args:
        elbow_angle_deg: flexion, deg.
        upper_arm_q: world orientation of the upper-arm sensor (its mounting included).
        forearm_mount_q: forearm sensor relative to the forearm segment, whose frame equals the upper-arm
            sensor's at 0 deg; a non-identity value is a mounting misalignment that alignment must absorb.
        axis: elbow axis in the upper-arm sensor's frame.

    Returns:
        ``(q_upper, q_forearm)``, unit ``(w, x, y, z)``: ``q_forearm = q_upper R(axis, angle) forearm_mount_q``.
    """
    q_upper = quat_normalize(upper_arm_q)
    flexion = quat_from_axis_angle(axis, math.radians(elbow_angle_deg))
    q_forearm = quat_multiply(quat_multiply(q_upper, flexion), quat_normalize(forearm_mount_q))
    return q_upper, q_forearm
