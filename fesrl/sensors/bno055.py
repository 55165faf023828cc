"""BNO055 over a serial port (pyserial): one sensor (``Bno055``); the two-sensor elbow is ``fesrl.sensors.elbow_imu``.

The port is anything ``serial.serial_for_url`` opens: a device (``/dev/ttyUSB0``), a pty path (the emulator in
``fesrl.emulator.imu``) or ``socket://host:port``. Settings are the chip's: 115200 bps 8N1 (datasheet 4.7).
Why the BNO055 (on-chip fusion outputs quaternions; a small documented register protocol): see ``bno055_protocol``.

Failures raise one of three exceptions with a one-line message naming the sensor and port: ``SensorTimeout`` (no
complete answer within the timeout), ``SensorLost`` (the port went away: unplugged adapter, closed pty or socket)
and ``SensorError`` (anything else the chip said or did wrong). ``BUS_OVER_RUN_ERROR``, which the chip reports
when its fusion computation kept it from emptying the UART buffer, is retried: resending is the documented remedy.
"""

from __future__ import annotations

import termios
import time
from collections.abc import Sequence

import numpy as np
import serial

from fesrl.sensors import bno055_protocol as proto
from fesrl.sensors.bno055_protocol import OperationMode, Register, Status

DEFAULT_TIMEOUT_S = 0.1
"""Longest wait for a whole response, s. A 10-byte quaternion answer takes 0.9 ms at 115200 bps."""
DEFAULT_OVERRUN_RETRIES = 5
OVERRUN_RETRY_DELAY_S = 0.002
"""Pause before resending after BUS_OVER_RUN_ERROR, s; fusion runs every 10 ms (datasheet Table 3-14)."""
FUSION_START_TIMEOUT_S = 0.5
"""How long ``open`` waits for the first non-zero quaternion after entering NDOF, s."""
_POLL_S = 0.005
"""Port read timeout; the read loop checks its own deadline between polls, s."""
_MIN_NORM = 0.5
"""A quaternion shorter than this is the all-zero output of a chip not running fusion."""
_PORT_ERRORS = (serial.SerialException, OSError, termios.error)
"""What a vanished port raises: pyserial wraps read/write errors, ``in_waiting`` and flushing raise raw OS errors."""


def _describe(exc: BaseException) -> str:
    """One line for an OS-level error; ``termios.error`` carries a bare ``(errno, text)`` tuple."""
    if isinstance(exc, termios.error) and len(exc.args) == 2:
        return f"[Errno {exc.args[0]}] {exc.args[1]}"
    return str(exc) or type(exc).__name__


class SensorError(RuntimeError):
    """The sensor answered wrongly or not as configured."""


class SensorTimeout(SensorError):
    """No complete answer within the timeout."""


class SensorLost(SensorError):
    """The port is gone (adapter unplugged, pty or socket closed)."""


class Bno055:
    """One BNO055 on a UART.

    Args:
        port: device path, pty path or ``socket://host:port``.
        name: label used in error messages (e.g. ``upper_arm``).
        timeout_s: longest wait for one response, s.
        overrun_retries: resends after BUS_OVER_RUN_ERROR before giving up.
    """

    def __init__(
        self,
        port: str,
        *,
        name: str = "bno055",
        timeout_s: float = DEFAULT_TIMEOUT_S,
        overrun_retries: int = DEFAULT_OVERRUN_RETRIES,
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.port, self.name, self.timeout_s, self.overrun_retries = port, name, timeout_s, overrun_retries
        self._serial: serial.SerialBase | None = None
        self._decoder = proto.ResponseDecoder()
        self.overruns = 0
        """BUS_OVER_RUN_ERROR answers seen (and retried) so far."""

    def __repr__(self) -> str:
        return f"Bno055({self.port!r}, name={self.name!r})"

    def _fail(self, cls: type[SensorError], what: str) -> SensorError:
        return cls(f"{self.name} on {self.port}: {what}")

    # -- life cycle ---------------------------------------------------------------------------------------------

    def open(self, mode: OperationMode = OperationMode.NDOF) -> None:
        """Open the port, check CHIP_ID, go to CONFIGMODE, then to ``mode``, and wait for fusion output.

        Raises:
            SensorError: wrong chip, or the mode does not stick; SensorTimeout / SensorLost as for any request.
        """
        if self._serial is not None:
            return
        try:
            self._serial = serial.serial_for_url(
                self.port,
                baudrate=proto.BAUD_RATE,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=_POLL_S,
                write_timeout=self.timeout_s,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise self._fail(SensorError, f"cannot open port ({exc})") from exc
        try:
            self._configure(mode)
        except BaseException:
            self.close()
            raise

    def _configure(self, mode: OperationMode) -> None:
        chip_id = self.read_registers(Register.CHIP_ID, 1)[0]
        if chip_id != proto.CHIP_ID_VALUE:
            expected = proto.CHIP_ID_VALUE
            raise self._fail(SensorError, f"CHIP_ID 0x{chip_id:02X}, expected 0x{expected:02X}: not a BNO055")
        self.write_registers(Register.PAGE_ID, [0])
        self.set_mode(OperationMode.CONFIG)
        if mode != OperationMode.CONFIG:
            self.set_mode(mode)
        if mode.is_fusion:
            deadline = time.monotonic() + FUSION_START_TIMEOUT_S
            while np.linalg.norm(self._read_raw_quaternion()) < _MIN_NORM:
                if time.monotonic() > deadline:
                    what = f"no fusion output {FUSION_START_TIMEOUT_S} s after entering {mode.name}"
                    raise self._fail(SensorError, what)
                time.sleep(proto.CONFIG_TO_OPERATION_S)

    def close(self) -> None:
        """Close the port (the chip keeps its mode); safe to call twice."""
        port, self._serial = self._serial, None
        if port is not None:
            try:
                port.close()
            except _PORT_ERRORS:
                pass

    def __enter__(self) -> Bno055:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    # -- registers ----------------------------------------------------------------------------------------------

    def _exchange(self, request: bytes) -> proto.ReadResponse | proto.StatusResponse:
        port = self._serial
        if port is None:
            raise self._fail(SensorError, "not open")
        self._decoder.reset()
        try:
            port.reset_input_buffer()  # a late answer to an earlier, timed-out request must not be taken for this one
            port.write(request)
            deadline = time.monotonic() + self.timeout_s
            while True:
                for frame in self._decoder.feed(port.read(port.in_waiting or 1)):
                    if not isinstance(frame, proto.ResponseError):
                        return frame
                if time.monotonic() > deadline:
                    raise self._fail(SensorTimeout, f"no answer within {self.timeout_s * 1e3:.0f} ms")
        except serial.SerialTimeoutException as exc:
            raise self._fail(SensorTimeout, f"write timed out ({exc})") from exc
        except _PORT_ERRORS as exc:
            raise self._fail(SensorLost, f"port lost ({_describe(exc)})") from exc

    def _transact(self, request: bytes) -> proto.ReadResponse | proto.StatusResponse:
        for _ in range(self.overrun_retries):
            frame = self._exchange(request)
            if not (isinstance(frame, proto.StatusResponse) and frame.status == Status.BUS_OVER_RUN_ERROR):
                return frame
            self.overruns += 1
            time.sleep(OVERRUN_RETRY_DELAY_S)
        return self._exchange(request)

    def read_registers(self, register: int, length: int) -> bytes:
        """``length`` bytes from ``register`` on (current page).

        Raises:
            SensorError: the chip answered an error status or the wrong length.
        """
        frame = self._transact(proto.encode_read(register, length))
        if isinstance(frame, proto.StatusResponse):
            raise self._fail(SensorError, f"read 0x{register:02X} x{length} failed: {frame.name}")
        if len(frame.data) != length:
            raise self._fail(SensorError, f"read 0x{register:02X}: {len(frame.data)} bytes, asked for {length}")
        return frame.data

    def write_registers(self, register: int, data: bytes | Sequence[int]) -> None:
        """Write ``data`` from ``register`` on.

        Raises:
            SensorError: anything but WRITE_SUCCESS (e.g. WRITE_FAIL outside CONFIGMODE).
        """
        frame = self._transact(proto.encode_write(register, data))
        if not isinstance(frame, proto.StatusResponse) or not frame.ok:
            what = frame.name if isinstance(frame, proto.StatusResponse) else "a read response"
            raise self._fail(SensorError, f"write 0x{register:02X} answered {what}")

    def set_mode(self, mode: OperationMode) -> None:
        """Write OPR_MODE and wait the datasheet's switching time (Table 3-6: 19 ms to CONFIG, 7 ms from it)."""
        self.write_registers(Register.OPR_MODE, [mode])
        time.sleep(proto.OPERATION_TO_CONFIG_S if mode == OperationMode.CONFIG else proto.CONFIG_TO_OPERATION_S)
        actual = self.operation_mode()
        if actual != mode:
            raise self._fail(SensorError, f"OPR_MODE reads {actual.name} after writing {mode.name}")

    def operation_mode(self) -> OperationMode:
        value = self.read_registers(Register.OPR_MODE, 1)[0] & 0x0F
        try:
            return OperationMode(value)
        except ValueError as exc:
            raise self._fail(SensorError, f"OPR_MODE reads unknown mode 0x{value:X}") from exc

    def calibration_status(self) -> dict[str, int]:
        """CALIB_STAT as levels 0 (uncalibrated) .. 3 (fully calibrated): ``sys``, ``gyr``, ``acc``, ``mag``."""
        value = self.read_registers(Register.CALIB_STAT, 1)[0]
        return {"sys": value >> 6 & 3, "gyr": value >> 4 & 3, "acc": value >> 2 & 3, "mag": value & 3}

    def system_status(self) -> proto.SystemStatus:
        value = self.read_registers(Register.SYS_STATUS, 1)[0]
        try:
            return proto.SystemStatus(value)
        except ValueError as exc:
            raise self._fail(SensorError, f"SYS_STATUS reads unknown value {value}") from exc

    def _read_raw_quaternion(self) -> np.ndarray:
        data = self.read_registers(Register.QUA_DATA_W_LSB, proto.QUATERNION_BYTES)
        return np.array(proto.decode_quaternion(data))

    def read_quaternion(self) -> np.ndarray:
        """Orientation (w, x, y, z), normalised, from QUA_Data (one 8-byte read, so all four are consistent).

        Raises:
            SensorError: if it reads (near) zero, i.e. fusion is not running.
        """
        q = self._read_raw_quaternion()
        norm = float(np.linalg.norm(q))
        if norm < _MIN_NORM:
            raise self._fail(SensorError, f"quaternion norm {norm:.3f}: sensor fusion not running")
        return q / norm
