"""The BNO055s' calibration status (CALIB_STAT, datasheet 4.3.54) before any stimulation (``session.imu_calibration``).

Each sensor reports a level 0 (uncalibrated) to 3 (fully calibrated) for the fusion system and its gyroscope,
accelerometer and magnetometer. The elbow angle is the relative orientation of two sensors, so the magnetometer's
heading cancels and is not required; ``sys``, ``gyr`` and ``acc`` must reach ``session.imu_min_level`` (default 1)
on both. ``session.imu_calibration=ignore`` goes on anyway (said on stdout and recorded in ``session.json``).
"""

from __future__ import annotations

from collections.abc import Mapping

REQUIRED = ("sys", "gyr", "acc")
"""The CALIB_STAT components the elbow angle depends on (the magnetometer's heading cancels between the sensors)."""


def calibration_problem(statuses: Mapping[str, Mapping[str, int]], min_level: int) -> str | None:
    """One line naming each sensor and component below ``min_level``, or None when all are calibrated (pure).

    Args:
        statuses: ``{sensor name: {"sys": 0-3, "gyr": ..., "acc": ..., "mag": ...}}``.
    """
    low = [f"{name} {part}={levels[part]}" for name, levels in statuses.items() for part in REQUIRED
           if int(levels[part]) < min_level]  # fmt: skip
    if not low:
        return None
    return (f"IMU not calibrated: {', '.join(low)} (CALIB_STAT levels 0-3, need >= {min_level}): move each sensor "
            "through a few orientations and hold it still, or set session.imu_calibration=ignore to go on anyway")
