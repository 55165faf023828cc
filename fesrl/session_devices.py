"""The person of a ``scenario=real`` session (``fesrl.real_session``): the devices, or a simulated volunteer.

``hardware_plant`` opens the RehaStim and the two BNO055 IMUs, aligns the IMUs and yields a ``HardwarePlant``,
stopping everything after; ``q`` or Enter on the terminal (``operator_keys``), SIGINT and SIGTERM stop stimulation.
``stimulator=sim`` gives a ``SimulatedPerson`` instead (``session_plant`` picks), at full simulation speed.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import sys
import termios
import threading
import tty
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from fesrl.envs.scenarios import REAL_MODEL_SCENARIO
from fesrl.logging.run_record import write_json_atomic
from fesrl.plants.arm import ArmPlant
from fesrl.plants.hardware import AngleSample, HardwareError, HardwarePlant, first_line
from fesrl.runner.hardware_config import stimulator_settings
from fesrl.session_progress import SessionProgress, record_progress
from fesrl.termination import EXIT_TERMINATED, terminate

MODEL_SCENARIO = REAL_MODEL_SCENARIO
"""The simulated scenario a person's arm is identified as (pre-training, PID gains, test trajectories)."""
MODEL_PERSON = "nominal"
"""The prior model of a simulated session's volunteer (``stimulator=sim``, where ``person`` is the volunteer):
identification fits its strength and threshold (``fesrl.envs.identification`` varies the nominal person's), and the
controller is prepared on the fitted model."""


class ImuAngleSource:
    """``ElbowImu``'s background reader as the plant's ``AngleSource`` (raw quaternions kept for the log)."""

    def __init__(self, imu: Any) -> None:
        self.imu = imu

    @property
    def timeouts(self) -> int:
        """Background reads that timed out and were retried."""
        return int(self.imu.timeouts)

    def reader_stats(self) -> dict[str, float]:
        """The reader's longest read of both sensors and longest gap between new readings since ``reset_stats``,
        in ms."""
        return {"angle_read_max_ms": 1e3 * self.imu.longest_read_s, "angle_gap_max_ms": 1e3 * self.imu.longest_gap_s}

    def reset_stats(self) -> None:
        self.imu.reset_stats()

    def latest(self) -> AngleSample | None:
        reading, _age = self.imu.latest()
        if reading is None:
            return None
        raw = {}
        for name, q in (("upper", reading.upper_q), ("forearm", reading.forearm_q)):
            if q is not None:
                raw.update({f"{name}_q{axis}": float(v) for axis, v in zip("wxyz", q, strict=True)})
        return AngleSample(float(reading.angle_deg), float(reading.time_s), raw)

    def close(self) -> None:
        self.imu.close()


@contextlib.contextmanager
def operator_keys(stop_event: threading.Event) -> Iterator[None]:
    """While inside, ``q`` or Enter on the controlling terminal sets ``stop_event`` (no-op without a TTY)."""
    if not sys.stdin.isatty():
        yield
        return
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    done = threading.Event()

    def watch() -> None:
        while not done.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready and os.read(fd, 1) in (b"q", b"Q", b"\n", b"\r"):
                stop_event.set()
                return

    tty.setcbreak(fd)
    thread = threading.Thread(target=watch, name="operator keys", daemon=True)
    thread.start()
    print("fesrl: press q or Enter to stop stimulation at any moment", file=sys.stderr)
    try:
        yield
    finally:
        done.set()
        thread.join(timeout=0.5)
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def _device_error_types() -> tuple[type[BaseException], ...]:
    from fesrl.sensors.bno055 import SensorError
    from fesrl.stim.rehastim import StimulatorError

    return (SensorError, StimulatorError, OSError, ValueError)


@contextlib.contextmanager
def hardware_plant(cfg: DictConfig, run_dir: Path, progress: SessionProgress | None = None) -> Iterator[HardwarePlant]:
    """Open the stimulator and the IMUs, align the IMUs, and yield the plant; everything is stopped after.

    ``progress``: what a resumed session had finished; with its IMU alignment, ``imu_alignment.json`` is reused.
    A new alignment is recorded as finished once written. Inside, SIGINT and SIGTERM stop the stimulator first
    (``stop_on_signals``), then raise; so does a key.
    """
    from fesrl.sensors.elbow_angle import ElbowAlignment
    from fesrl.sensors.elbow_imu import ElbowImu
    from fesrl.stim.rehastim import make_stimulator, stop_on_signals

    sensor = cfg.scenario.sensor
    errors = _device_error_types()
    stop_event = threading.Event()
    try:
        stimulator = make_stimulator(str(cfg.stimulator.name), **stimulator_settings(cfg))
    except errors as error:
        raise HardwareError(f"stimulator {cfg.stimulator.port}: {first_line(error)}") from error
    plant: HardwarePlant | None = None
    imu = ElbowImu.from_ports(str(sensor.upper_arm_port), str(sensor.forearm_port), timeout_s=float(sensor.timeout_s))
    try:
        with stop_on_signals(stimulator), operator_keys(stop_event):
            try:
                imu.open()
                saved = run_dir / "imu_alignment.json"
                if progress is not None and progress.imu_alignment:
                    imu.alignment = ElbowAlignment.from_dict(json.loads(saved.read_text()))
                    print(f"IMU alignment: reused from {saved} (start a new session if the IMUs were moved)")
                else:
                    alignment = imu.align(
                        float(sensor.reference_angle_deg), n_samples=int(sensor.alignment_samples),
                        axis=tuple(float(a) for a in sensor.axis),
                    )  # fmt: skip
                    saved.write_text(json.dumps(alignment.to_dict(), indent=2) + "\n")
                    record_progress(run_dir, imu_alignment=True)
                imu.start(float(sensor.rate_hz))
            except errors as error:
                raise HardwareError(f"IMU: {first_line(error)}") from error
            plant = HardwarePlant(
                stimulator, ImuAngleSource(imu), float(cfg.scenario.loop_period_s),
                max_sample_age_s=float(sensor.max_sample_age_s), stop_event=stop_event,
            )  # fmt: skip
            yield plant
    except SystemExit as error:  # stop_on_signals' SIGTERM: the stimulator is stopped; end like any SIGTERM
        if error.code != EXIT_TERMINATED:
            raise
        terminate()
    finally:
        if plant is not None:
            plant.close()
        else:
            with contextlib.suppress(*errors):
                stimulator.close()
            imu.close()


class SimulatedPerson(ArmPlant):
    """The volunteer of a simulated session (``stimulator=sim``): the vertical arm of the config's ``person``, at
    full simulation speed; nothing to stop between episodes and no real-time loop to time."""

    def stop(self) -> None:
        """Stimulation off between episodes: nothing to do, the next step applies what it is given."""

    def timing(self) -> None:
        """No real-time loop: no jitter statistics (``metrics.json`` has ``timing: null``)."""
        return None


SIMULATED_PERSON_FILE = "simulated_person.json"
"""A simulated session's volunteer, the values identification estimates (what ``fesrl report`` compares the fit
with; a person's true values are never known)."""


def simulated_person_truth(person: Any) -> dict[str, Any]:
    """The simulated volunteer's true strength (recruitable fraction) and recruitment threshold (normalised)."""
    return {
        "name": person.name,
        "recruitable_fraction": float(person.arm.reachable_fraction),
        "recruitment_threshold": float(person.arm.recruitment.threshold),
    }


@contextlib.contextmanager
def session_plant(cfg: DictConfig, run_dir: Path, progress: SessionProgress) -> Iterator[Any]:
    """The person of this session: the devices (``hardware_plant``) or, with ``stimulator=sim``, a
    ``SimulatedPerson`` of ``person`` (closed after)."""
    if cfg.stimulator.name != "sim":
        with hardware_plant(cfg, run_dir, progress) as plant:
            yield plant
        return
    from fesrl.plants.person import person_from_mapping

    values = OmegaConf.to_container(cfg.person, resolve=True)
    assert isinstance(values, dict)
    person = person_from_mapping(values)
    print(f"simulated session: {person.name} (person=...), the model is person={MODEL_PERSON}")
    write_json_atomic(run_dir / SIMULATED_PERSON_FILE, simulated_person_truth(person))
    plant = SimulatedPerson(MODEL_SCENARIO, person, random_initial_fitness=1.0)
    try:
        yield plant
    finally:
        plant.close()


def timing_of(plant: Any) -> dict[str, Any] | None:
    """The real-time loop's jitter statistics and the angle's health of a session's plant (None for a simulated
    person)."""
    stats = plant.timing()
    return None if stats is None else {**stats.as_dict(), **plant.sensing_stats()}
