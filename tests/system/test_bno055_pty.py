"""The BNO055 driver against the emulator over real pseudo-terminals (and one TCP socket): no mocked ports."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest

from fesrl.sensors import (
    ArmPose,
    Bno055,
    Bno055Emulator,
    ElbowImu,
    PtyBno055Server,
    SensorError,
    SensorLost,
    SensorTimeout,
    TcpBno055Server,
)
from fesrl.sensors import bno055_protocol as proto
from fesrl.sensors.bno055_protocol import OperationMode, Register, Status
from fesrl.sensors.elbow_angle import align_two_pose, quat_angle_between, quat_from_axis_angle, quat_multiply

UPPER_ARM_Q = quat_from_axis_angle([0.2, 1.0, -0.4], 1.1)
"""Upper-arm sensor in the world: arbitrary."""
FOREARM_MOUNT_Q = quat_multiply(quat_from_axis_angle([0, 0, 1], 0.6), quat_from_axis_angle([1, 1, 0], 0.35))
"""Forearm sensor strapped 20 deg off the elbow axis and turned about it."""
LSB_DEG = math.degrees(2.0 / proto.QUATERNION_LSB_PER_UNIT)
"""Rough size of one quaternion LSB as a rotation, deg."""


@pytest.fixture
def pose() -> ArmPose:
    return ArmPose(30.0, upper_arm_q=UPPER_ARM_Q, forearm_mount_q=FOREARM_MOUNT_Q)


@pytest.fixture
def servers(pose: ArmPose) -> Iterator[tuple[PtyBno055Server, PtyBno055Server]]:
    upper = PtyBno055Server(Bno055Emulator(pose.upper_orientation))
    forearm = PtyBno055Server(Bno055Emulator(pose.forearm_orientation))
    yield upper, forearm
    upper.close()
    forearm.close()


@pytest.fixture
def sensor(servers) -> Iterator[Bno055]:
    with Bno055(servers[0].device_path, name="upper_arm") as bno:
        yield bno


def settle() -> None:
    """Wait past one 100 Hz fusion period so the emulator latches the new pose."""
    time.sleep(0.015)


def test_open_checks_chip_and_enters_ndof_through_config(servers) -> None:
    emulator = servers[0].emulator
    emulator.receive(proto.encode_write(Register.OPR_MODE, [OperationMode.NDOF]))  # left in NDOF by a last run
    with Bno055(servers[0].device_path) as bno:
        assert bno.read_registers(Register.CHIP_ID, 1) == b"\xa0"
        assert bno.operation_mode() == OperationMode.NDOF and emulator.operation_mode == OperationMode.NDOF
        assert bno.system_status() == proto.SystemStatus.FUSION_RUNNING
        assert bno.calibration_status() == {"sys": 3, "gyr": 3, "acc": 3, "mag": 3}
    _, (t_config, m_config), (t_ndof, m_ndof) = emulator.mode_log
    assert (m_config, m_ndof) == (OperationMode.CONFIG, OperationMode.NDOF)
    assert t_ndof - t_config >= proto.OPERATION_TO_CONFIG_S  # waited the datasheet's switching time


def test_quaternion_read_matches_the_emulated_orientation(sensor: Bno055, pose: ArmPose) -> None:
    for angle in (0.0, 70.0, 140.0):
        pose.angle_deg = angle
        settle()
        q = sensor.read_quaternion()
        assert math.degrees(quat_angle_between(q, pose.upper_orientation())) < LSB_DEG
        assert np.linalg.norm(q) == pytest.approx(1.0)


def test_wrong_chip_is_refused(tmp_path) -> None:
    with PtyBno055Server(Bno055Emulator(chip_id=0x42)) as server:
        with pytest.raises(SensorError, match="CHIP_ID 0x42"):
            Bno055(server.device_path).open()
    with pytest.raises(SensorError, match="cannot open port"):
        Bno055(str(tmp_path / "no-such-tty")).open()


def test_bus_overrun_is_retried_then_reported(sensor: Bno055, servers) -> None:
    emulator = servers[0].emulator
    emulator.inject_status(Status.BUS_OVER_RUN_ERROR, count=2)
    assert np.linalg.norm(sensor.read_quaternion()) == pytest.approx(1.0)
    assert sensor.overruns == 2
    emulator.inject_status(Status.BUS_OVER_RUN_ERROR, count=sensor.overrun_retries + 1)
    with pytest.raises(SensorError, match="BUS_OVER_RUN_ERROR"):
        sensor.read_quaternion()


def test_chip_error_statuses_become_sensor_errors(sensor: Bno055) -> None:
    with pytest.raises(SensorError, match="REGMAP_INVALID_ADDRESS"):
        sensor.read_registers(0x7F, 4)
    with pytest.raises(SensorError, match="REGMAP_WRITE_DISABLED"):
        sensor.write_registers(Register.CHIP_ID, [0])
    with pytest.raises(SensorError, match="WRITE_FAIL"):
        sensor.write_registers(Register.UNIT_SEL, [0])  # config-only register while in NDOF


def test_silent_sensor_times_out(sensor: Bno055, servers) -> None:
    servers[0].emulator.silent = True
    start = time.monotonic()
    with pytest.raises(SensorTimeout, match=r"upper_arm on /dev/.*no answer within 100 ms"):
        sensor.read_quaternion()
    assert time.monotonic() - start < 3 * sensor.timeout_s


def test_closed_server_is_a_lost_sensor_promptly(sensor: Bno055, servers) -> None:
    servers[0].close()
    start = time.monotonic()
    with pytest.raises(SensorLost, match="port lost"):
        sensor.read_quaternion()
    assert time.monotonic() - start < sensor.timeout_s


def test_socket_url(pose: ArmPose) -> None:
    with TcpBno055Server(Bno055Emulator(pose.forearm_orientation)) as server, Bno055(server.url) as bno:
        settle()
        assert math.degrees(quat_angle_between(bno.read_quaternion(), pose.forearm_orientation())) < LSB_DEG


def aligned_imu(servers, pose: ArmPose) -> ElbowImu:
    imu = ElbowImu.from_ports(servers[0].device_path, servers[1].device_path)
    imu.open()
    poses = []
    for angle in (30.0, 110.0):
        pose.angle_deg = angle
        settle()
        poses.append(imu.collect_static(10, interval_s=0.002))
    imu.alignment = align_two_pose(poses[0], 30.0, poses[1], 110.0)
    return imu


def test_elbow_imu_reads_the_emulated_angle_after_calibration(servers, pose: ArmPose) -> None:
    with aligned_imu(servers, pose) as imu:
        for angle in (0.0, 15.0, 60.0, 95.0, 145.0):
            pose.angle_deg = angle
            settle()
            reading = imu.read()
            assert reading.angle_deg == pytest.approx(angle, abs=0.1)
            assert reading.upper_q.shape == (4,) and abs(time.monotonic() - reading.time_s) < 0.5


def test_reading_rate_for_both_sensors(servers, pose: ArmPose) -> None:
    with aligned_imu(servers, pose) as imu:
        n, start = 0, time.monotonic()
        while time.monotonic() - start < 0.5:
            imu.read()
            n += 1
        rate_hz = n / (time.monotonic() - start)
    print(f"ElbowImu.read over two ptys: {rate_hz:.0f} Hz")
    assert rate_hz >= 100.0


def test_background_reader_keeps_the_latest_reading_and_reports_loss(servers, pose: ArmPose) -> None:
    with aligned_imu(servers, pose) as imu:
        assert imu.latest() == (None, math.inf)
        imu.start(rate_hz=200.0)
        pose.angle_deg = 80.0
        time.sleep(0.05)
        reading, age_s = imu.latest()
        assert reading.angle_deg == pytest.approx(80.0, abs=0.1) and 0.0 <= age_s < 0.1
        servers[1].close()
        deadline = time.monotonic() + 0.5
        with pytest.raises(SensorLost, match="background reader stopped: forearm"):
            while time.monotonic() < deadline:
                imu.latest()
                time.sleep(0.002)


def test_background_reader_survives_a_silent_spell_and_the_reading_ages(servers, pose: ArmPose) -> None:
    upper_emulator = servers[0].emulator
    with aligned_imu(servers, pose) as imu:
        imu.start(rate_hz=200.0)
        upper_emulator.silent = True
        time.sleep(0.35)
        _, age_s = imu.latest()
        assert age_s > 0.2  # no fresh reading while the chip is silent: a control loop sees it as stale
        assert imu.timeouts >= 1
        upper_emulator.silent = False
        pose.angle_deg = 70.0
        time.sleep(0.2)
        reading, age_s = imu.latest()
        assert reading.angle_deg == pytest.approx(70.0, abs=0.1) and age_s < 0.1
