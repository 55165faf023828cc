"""Elbow-angle sources: the Bosch BNO055 IMU pair over serial, its emulator, and a serial-free emulated source.

``bno055_protocol`` (pure codecs) and ``elbow_angle`` (pure numpy) import no I/O; ``bno055`` and ``elbow_imu`` need
pyserial. The names below are imported on first use, so importing a pure submodule pulls in no I/O.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "fesrl.sensors.bno055": ("Bno055", "SensorError", "SensorLost", "SensorTimeout"),
    "fesrl.sensors.elbow_imu": ("ElbowImu",),
    "fesrl.sensors.elbow_angle": ("AngleReading", "ElbowAlignment", "align", "align_two_pose"),
    "fesrl.emulator.imu": ("ArmPose", "Bno055Emulator", "EmulatedAngleSource"),
    "fesrl.emulator.imu_server": ("PtyBno055Server", "TcpBno055Server"),
}
_HOME = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    """Import a re-exported name's module on first use, so ``fesrl.sensors.bno055_protocol`` needs no pyserial."""
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_HOME[name]), name)


__all__ = [
    "AngleReading",
    "ArmPose",
    "Bno055",
    "Bno055Emulator",
    "ElbowAlignment",
    "ElbowImu",
    "EmulatedAngleSource",
    "PtyBno055Server",
    "SensorError",
    "SensorLost",
    "SensorTimeout",
    "TcpBno055Server",
    "align",
    "align_two_pose",
]
