"""The emulated BNO055 register map and state machine, in process, with a stepped clock (no serial)."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.emulator.imu import RESET_TIME_S, Bno055Emulator, EmulatedAngleSource
from fesrl.sensors import bno055_protocol as proto
from fesrl.sensors.bno055_protocol import OperationMode, ReadResponse, Register, Status, StatusResponse
from fesrl.sensors.elbow_angle import quat_from_axis_angle


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def ask(emulator: Bno055Emulator, request: bytes) -> list:
    return proto.ResponseDecoder().feed(emulator.receive(request))


def read(emulator: Bno055Emulator, register: int, length: int = 1) -> bytes | int:
    (frame,) = ask(emulator, proto.encode_read(register, length))
    return frame.data if isinstance(frame, ReadResponse) else frame.status


def write(emulator: Bno055Emulator, register: int, *data: int) -> int:
    (frame,) = ask(emulator, proto.encode_write(register, bytes(data)))
    return frame.status


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def q_true() -> np.ndarray:
    return quat_from_axis_angle([0.3, -1.0, 0.5], 1.2)


@pytest.fixture
def emulator(clock: Clock, q_true: np.ndarray) -> Bno055Emulator:
    return Bno055Emulator(lambda: q_true, clock=clock)


def test_identity_registers(emulator: Bno055Emulator) -> None:
    assert read(emulator, Register.CHIP_ID, 4) == bytes.fromhex("A0 FB 32 0F")
    assert read(emulator, Register.OPR_MODE) == b"\x00" and emulator.operation_mode == OperationMode.CONFIG
    assert read(emulator, Register.SYS_STATUS) == b"\x00"


def test_quaternion_is_zero_until_the_mode_switch_time_has_passed(emulator, clock, q_true) -> None:
    assert read(emulator, Register.QUA_DATA_W_LSB, 8) == bytes(8)
    assert write(emulator, Register.OPR_MODE, OperationMode.NDOF) == Status.WRITE_SUCCESS
    assert read(emulator, Register.OPR_MODE) == b"\x0c"
    clock.now_s += 0.9 * proto.CONFIG_TO_OPERATION_S
    assert read(emulator, Register.QUA_DATA_W_LSB, 8) == bytes(8)
    assert read(emulator, Register.SYS_STATUS) == bytes([proto.SystemStatus.INITIALIZING])
    clock.now_s += 0.2 * proto.CONFIG_TO_OPERATION_S
    q = proto.decode_quaternion(read(emulator, Register.QUA_DATA_W_LSB, 8))
    np.testing.assert_allclose(q, q_true, atol=1 / proto.QUATERNION_LSB_PER_UNIT)
    assert read(emulator, Register.SYS_STATUS) == bytes([proto.SystemStatus.FUSION_RUNNING])
    assert read(emulator, Register.CALIB_STAT) == b"\xff"
    write(emulator, Register.OPR_MODE, OperationMode.CONFIG)
    assert read(emulator, Register.QUA_DATA_W_LSB, 8) == bytes(8)  # "all output data is reset to zero"
    assert [mode for _, mode in emulator.mode_log] == [OperationMode.NDOF, OperationMode.CONFIG]


def test_orientation_is_latched_at_the_fusion_rate(clock: Clock) -> None:
    angle = [0.0]
    emulator = Bno055Emulator(lambda: quat_from_axis_angle([0, 0, 1], angle[0]), clock=clock)
    write(emulator, Register.OPR_MODE, OperationMode.NDOF)
    clock.now_s += 0.01
    first = read(emulator, Register.QUA_DATA_W_LSB, 8)
    angle[0] = 0.5
    clock.now_s += 0.005
    assert read(emulator, Register.QUA_DATA_W_LSB, 8) == first  # 5 ms < one 100 Hz fusion period
    clock.now_s += 0.006
    assert read(emulator, Register.QUA_DATA_W_LSB, 8) != first


def test_error_statuses(emulator: Bno055Emulator) -> None:
    assert read(emulator, 0x7F, 2) == Status.REGMAP_INVALID_ADDRESS
    assert write(emulator, Register.CHIP_ID, 0x00) == Status.REGMAP_WRITE_DISABLED
    assert write(emulator, 0x43, 0x00) == Status.REGMAP_INVALID_ADDRESS  # reserved
    assert write(emulator, Register.OPR_MODE, 0x0D) == Status.WRITE_FAIL  # no such mode
    assert write(emulator, Register.UNIT_SEL, 0x01) == Status.WRITE_SUCCESS  # CONFIGMODE: writable
    write(emulator, Register.OPR_MODE, OperationMode.NDOF)
    assert write(emulator, Register.UNIT_SEL, 0x00) == Status.WRITE_FAIL  # only in CONFIGMODE
    frames = ask(emulator, bytes.fromhex("12 AA 01 00 00"))
    assert frames == [StatusResponse(Status.WRONG_START_BYTE), StatusResponse(Status.MIN_LENGTH_ERROR)]


def test_partial_request_times_out(emulator: Bno055Emulator, clock: Clock) -> None:
    assert emulator.receive(bytes.fromhex("AA 01 00")) == b""
    assert emulator.poll() == b""
    clock.now_s += 0.2
    assert emulator.poll() == proto.encode_status(Status.RECEIVE_CHARACTER_TIMEOUT)
    assert read(emulator, Register.CHIP_ID) == b"\xa0"


def test_injected_status_and_silence(emulator: Bno055Emulator) -> None:
    emulator.inject_status(Status.BUS_OVER_RUN_ERROR, count=2)
    assert [read(emulator, 0) for _ in range(3)] == [Status.BUS_OVER_RUN_ERROR] * 2 + [b"\xa0"]
    emulator.silent = True
    assert emulator.receive(proto.encode_read(0, 1)) == b""
    emulator.silent = False
    assert read(emulator, 0) == b"\xa0"


def test_page_switch_and_reset(emulator: Bno055Emulator, clock: Clock) -> None:
    assert write(emulator, Register.PAGE_ID, 1) == Status.WRITE_SUCCESS
    assert read(emulator, Register.PAGE_ID) == b"\x01" and read(emulator, Register.CHIP_ID) == b"\x00"
    assert write(emulator, Register.OPR_MODE, 0x0C) == Status.REGMAP_INVALID_ADDRESS  # page 1 has no OPR_MODE
    write(emulator, Register.PAGE_ID, 0)
    assert write(emulator, Register.SYS_TRIGGER, 0x20) == Status.WRITE_SUCCESS
    assert emulator.receive(proto.encode_read(0, 1)) == b""  # booting
    clock.now_s += RESET_TIME_S
    assert read(emulator, Register.CHIP_ID) == b"\xa0"


def test_emulated_angle_source_noise_needs_rng_and_is_reproducible() -> None:
    with pytest.raises(ValueError, match="rng"):
        EmulatedAngleSource(lambda: 10.0, noise_std_deg=1.0)
    exact = EmulatedAngleSource(lambda: 42.0)
    assert exact.read().angle_deg == 42.0 and exact.latest()[1] == 0.0
    a = [EmulatedAngleSource(lambda: 10.0, noise_std_deg=2.0, rng=np.random.default_rng(3)) for _ in range(2)]
    samples = [[s.read().angle_deg for _ in range(2000)] for s in a]
    assert samples[0] == samples[1]
    assert abs(np.mean(samples[0]) - 10.0) < 0.2 and abs(np.std(samples[0]) - 2.0) < 0.15
