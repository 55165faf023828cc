"""Emulated BNO055 sensors: the chip's register map, the pose of an emulated arm, and a serial-free angle source.

``Bno055Emulator`` answers host bytes exactly as the UART protocol of the datasheet says (``bno055_protocol``), with
the page-0 register map, mode switching (quaternions read zero in CONFIGMODE and for the datasheet's switching time),
and error statuses for bad start bytes, lengths, addresses and read-only writes. Its quaternion registers are fed by
``orientation_fn() -> (w, x, y, z)``, sampled at the chip's fusion rate (100 Hz in NDOF, datasheet Table 3-14).

Feeding from a simulated arm: the servers call ``orientation_fn`` from their own threads, so it must be cheap and
thread-safe. ``ArmPose`` is such a source: the simulation thread sets ``pose.angle_deg``; the two emulators read
``pose.upper_orientation`` and ``pose.forearm_orientation``. ``PtyBno055Server(Bno055Emulator(fn))``
(``fesrl.emulator.imu_server``) then serves one sensor on ``.device_path``, which ``Bno055`` opens like a
USB-serial adapter.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from fesrl.sensors import bno055_protocol as proto
from fesrl.sensors.bno055_protocol import OperationMode, Register, Status
from fesrl.sensors.elbow_angle import IDENTITY, AngleReading, segment_orientations

FUSION_RATE_HZ = 100.0
"""Fusion output rate in NDOF mode, Hz (datasheet Table 3-14)."""
RESET_TIME_S = 0.65
"""Start-up time after a reset, s, during which the chip does not answer: the upper end of the datasheet's
400-650 ms (section 1.2, start-up times)."""
DEFAULT_CHAR_TIMEOUT_S = 0.1
"""Gap after which a partial request is answered RECEIVE_CHARACTER_TIMEOUT; not in the datasheet: our choice."""
RST_SYS = 0x20
"""SYS_TRIGGER bit 5: power-on reset triggered by software (datasheet 3.2, register 0x3F)."""

_DEFAULTS_PAGE0 = {
    Register.CHIP_ID: proto.CHIP_ID_VALUE,
    Register.ACC_ID: 0xFB,
    Register.MAG_ID: 0x32,
    Register.GYR_ID: 0x0F,
    Register.SW_REV_ID_LSB: 0x08,
    Register.SW_REV_ID_MSB: 0x03,
    Register.BL_REV_ID: 0x15,
    Register.ST_RESULT: 0x0F,
    0x41: 0x24,  # AXIS_MAP_CONFIG, placement P1
}
_READ_ONLY = frozenset(range(0x00, 0x07)) | frozenset(range(0x08, 0x3B))
_ANY_MODE = frozenset({Register.PAGE_ID, Register.OPR_MODE})
"""Writable outside CONFIGMODE (datasheet 3.3.1; the INT registers are on page 1, reached through PAGE_ID)."""
_CONFIG_ONLY = frozenset({0x3B, 0x3E, 0x3F, 0x40, 0x41, 0x42}) | frozenset(range(0x55, 0x6B))
_QUATERNION = range(Register.QUA_DATA_W_LSB, Register.QUA_DATA_W_LSB + proto.QUATERNION_BYTES)

OrientationFn = Callable[[], Sequence[float] | np.ndarray]


class Bno055Emulator:
    """The BNO055 as a state machine: ``receive(host bytes) -> chip bytes``. Thread-safe.

    Args:
        orientation_fn: world orientation of the sensor (w, x, y, z), called at most every 1/``fusion_rate_hz``
            while a fusion mode runs; None for a sensor at rest in the identity orientation.
        clock: monotonic time source, s (inject one to step time in tests).
        fusion_rate_hz: rate at which new orientations are latched into the quaternion registers, Hz.
        calib_stat: CALIB_STAT reported outside CONFIGMODE (0xFF: system, gyro, accel, mag all 3 = calibrated).
        char_timeout_s: see ``DEFAULT_CHAR_TIMEOUT_S``.
        chip_id: CHIP_ID content; anything but 0xA0 plays a different device on the port.
    """

    def __init__(
        self,
        orientation_fn: OrientationFn | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        fusion_rate_hz: float = FUSION_RATE_HZ,
        calib_stat: int = 0xFF,
        char_timeout_s: float = DEFAULT_CHAR_TIMEOUT_S,
        chip_id: int = proto.CHIP_ID_VALUE,
    ) -> None:
        if fusion_rate_hz <= 0:
            raise ValueError(f"fusion_rate_hz must be > 0, got {fusion_rate_hz}")
        self._orientation_fn = orientation_fn or (lambda: IDENTITY)
        self._clock = clock
        self._sample_period_s = 1.0 / fusion_rate_hz
        self._calib_stat = calib_stat
        self._char_timeout_s = char_timeout_s
        self._defaults = {**_DEFAULTS_PAGE0, Register.CHIP_ID: chip_id}
        self._lock = threading.Lock()
        self._decoder = proto.RequestDecoder()
        self._injected: list[int] = []
        self._last_rx_s = -math.inf
        self.silent = False
        """When True every byte is swallowed unanswered (a hung or unpowered chip)."""
        self.requests = 0
        """Complete requests answered so far."""
        self.mode_log: list[tuple[float, OperationMode]] = []
        """(time s, mode) for every OPR_MODE write accepted."""
        self._reset(-math.inf)

    @property
    def calib_stat(self) -> int:
        """CALIB_STAT reported outside CONFIGMODE (2 bits each: system, gyro, accel, mag; 0 = uncalibrated)."""
        return self._calib_stat

    @calib_stat.setter
    def calib_stat(self, value: int) -> None:
        if not 0 <= int(value) <= 0xFF:
            raise ValueError(f"calib_stat must be a byte, got {value}")
        with self._lock:
            self._calib_stat = int(value)

    def _reset(self, now: float) -> None:
        self._pages = [bytearray(proto.REGISTER_SPACE), bytearray(proto.REGISTER_SPACE)]
        for register, value in self._defaults.items():
            self._pages[0][register] = value
        self._page = 0
        self._mode = OperationMode.CONFIG
        self._mode_ready_s = now
        self._ready_s = now + RESET_TIME_S if now > -math.inf else now
        self._sampled_s = -math.inf

    @property
    def operation_mode(self) -> OperationMode:
        return self._mode

    def inject_status(self, status: Status, count: int = 1) -> None:
        """Answer the next ``count`` complete requests with ``EE status`` (e.g. ``BUS_OVER_RUN_ERROR``)."""
        with self._lock:
            self._injected.extend([int(status)] * count)

    def receive(self, data: bytes) -> bytes:
        """Bytes from the host in; the chip's answers out (possibly empty)."""
        with self._lock:
            now = self._clock()
            if self.silent or now < self._ready_s:
                self._decoder = proto.RequestDecoder()
                return b""
            self._last_rx_s = now
            return b"".join(self._answer(frame, now) for frame in self._decoder.feed(data))

    def poll(self) -> bytes:
        """Call when idle: ``EE 0A`` (RECEIVE_CHARACTER_TIMEOUT) once a partial request has waited too long."""
        with self._lock:
            if self._decoder.pending and self._clock() - self._last_rx_s >= self._char_timeout_s:
                error = self._decoder.expire()
                return proto.encode_status(error.status) if error and not self.silent else b""
            return b""

    def _answer(self, frame: proto.RequestFrame, now: float) -> bytes:
        if isinstance(frame, proto.RequestError):
            return proto.encode_status(frame.status)
        self.requests += 1
        if self._injected:
            return proto.encode_status(self._injected.pop(0))
        if isinstance(frame, proto.ReadRequest):
            result = self._read(frame.register, frame.length, now)
            return proto.encode_read_response(result) if isinstance(result, bytes) else proto.encode_status(result)
        return proto.encode_status(self._write(frame.register, frame.data, now))

    def _fusion_running(self, now: float) -> bool:
        return self._mode.is_fusion and now >= self._mode_ready_s

    def _refresh(self, start: int, stop: int, now: float) -> None:
        regs = self._pages[0]
        if start < _QUATERNION.stop and stop > _QUATERNION.start:
            if not self._fusion_running(now):
                regs[_QUATERNION.start : _QUATERNION.stop] = bytes(proto.QUATERNION_BYTES)
            elif now - self._sampled_s >= self._sample_period_s:
                q = np.asarray(self._orientation_fn(), dtype=float)
                regs[_QUATERNION.start : _QUATERNION.stop] = proto.encode_quaternion(q / np.linalg.norm(q))
                self._sampled_s = now
        if self._mode == OperationMode.CONFIG:
            status = proto.SystemStatus.IDLE
        elif now < self._mode_ready_s:
            status = proto.SystemStatus.INITIALIZING
        else:
            fusion = self._mode.is_fusion
            status = proto.SystemStatus.FUSION_RUNNING if fusion else proto.SystemStatus.RUNNING_WITHOUT_FUSION
        regs[Register.SYS_STATUS] = status
        regs[Register.CALIB_STAT] = 0 if self._mode == OperationMode.CONFIG else self._calib_stat

    def _read(self, register: int, length: int, now: float) -> bytes | Status:
        if register + length > proto.REGISTER_SPACE:
            return Status.REGMAP_INVALID_ADDRESS
        if self._page == 0:
            self._refresh(register, register + length, now)
        self._pages[self._page][Register.PAGE_ID] = self._page
        return bytes(self._pages[self._page][register : register + length])

    def _write_status(self, address: int) -> Status | None:
        if address == Register.PAGE_ID:
            return None
        if self._page != 0 or address not in _READ_ONLY | _ANY_MODE | _CONFIG_ONLY:
            return Status.REGMAP_INVALID_ADDRESS
        if address in _READ_ONLY:
            return Status.REGMAP_WRITE_DISABLED
        if address in _CONFIG_ONLY and self._mode != OperationMode.CONFIG:
            return Status.WRITE_FAIL
        return None

    def _write(self, register: int, data: bytes, now: float) -> Status:
        if register + len(data) > proto.REGISTER_SPACE:
            return Status.REGMAP_INVALID_ADDRESS
        for offset, value in enumerate(data):
            address = register + offset
            error = self._write_status(address)
            if error is None and address == Register.PAGE_ID and value not in (0, 1):
                error = Status.WRITE_FAIL
            if error is None and address == Register.OPR_MODE and value & 0x0F > OperationMode.NDOF:
                error = Status.WRITE_FAIL
            if error is not None:
                return error
        for offset, value in enumerate(data):
            self._apply(register + offset, value, now)
        return Status.WRITE_SUCCESS

    def _apply(self, address: int, value: int, now: float) -> None:
        if address == Register.PAGE_ID:
            self._page = value
            return
        self._pages[0][address] = value
        if address == Register.OPR_MODE:
            mode = OperationMode(value & 0x0F)
            to_config = mode == OperationMode.CONFIG and self._mode != OperationMode.CONFIG
            switch_s = proto.OPERATION_TO_CONFIG_S if to_config else proto.CONFIG_TO_OPERATION_S
            self._mode_ready_s = now + (switch_s if mode != self._mode else 0.0)
            self._mode = mode
            self._sampled_s = -math.inf
            self.mode_log.append((now, mode))
        elif address == Register.SYS_TRIGGER and value & RST_SYS:
            self._reset(now)


class ArmPose:
    """Elbow angle shared by a simulated arm (writer) and two emulated sensors (readers), thread-safe.

    Args: see ``elbow_angle.segment_orientations``; ``angle_deg`` is the initial flexion, deg.
    """

    def __init__(
        self,
        angle_deg: float = 0.0,
        *,
        upper_arm_q: Sequence[float] = IDENTITY,
        forearm_mount_q: Sequence[float] = IDENTITY,
        axis: Sequence[float] = (0.0, 0.0, 1.0),
    ) -> None:
        self._lock = threading.Lock()
        self._angle_deg = float(angle_deg)
        self._upper_arm_q, self._forearm_mount_q, self._axis = upper_arm_q, forearm_mount_q, axis

    @property
    def angle_deg(self) -> float:
        with self._lock:
            return self._angle_deg

    @angle_deg.setter
    def angle_deg(self, value: float) -> None:
        with self._lock:
            self._angle_deg = float(value)

    def orientations(self) -> tuple[np.ndarray, np.ndarray]:
        """(upper-arm sensor, forearm sensor) world orientations at the current angle."""
        return segment_orientations(self.angle_deg, self._upper_arm_q, self._forearm_mount_q, self._axis)

    def upper_orientation(self) -> np.ndarray:
        return self.orientations()[0]

    def forearm_orientation(self) -> np.ndarray:
        return self.orientations()[1]


class EmulatedAngleSource:
    """Elbow angle straight from a callable, plus optional Gaussian noise: the IMU pair without serial.

    Same ``read()``/``latest()`` shape as ``ElbowImu``, so a hardware plant can take either.

    Args:
        angle_fn: the true flexion now, deg.
        noise_std_deg: standard deviation of additive noise, deg.
        rng: required when ``noise_std_deg > 0``.
        clock: monotonic time source, s.
    """

    def __init__(
        self,
        angle_fn: Callable[[], float],
        *,
        noise_std_deg: float = 0.0,
        rng: np.random.Generator | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if noise_std_deg < 0:
            raise ValueError(f"noise_std_deg must be >= 0, got {noise_std_deg}")
        if noise_std_deg > 0 and rng is None:
            raise ValueError("noise_std_deg > 0 needs an explicit rng (np.random.Generator)")
        self._angle_fn, self._noise_std_deg, self._rng, self._clock = angle_fn, noise_std_deg, rng, clock

    def read(self) -> AngleReading:
        angle = float(self._angle_fn())
        if self._rng is not None and self._noise_std_deg > 0:
            angle += float(self._rng.normal(0.0, self._noise_std_deg))
        return AngleReading(angle, self._clock())

    def latest(self) -> tuple[AngleReading, float]:
        """A fresh reading and its age (0 s): nothing here goes stale."""
        return self.read(), 0.0

    def open(self) -> None:
        """Nothing to open; present for interface parity with ``ElbowImu``."""

    def close(self) -> None:
        """Nothing to close."""
