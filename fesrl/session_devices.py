"""The person of a ``scenario=real`` session (``fesrl.real_session``): the devices, or a simulated volunteer.

``hardware_plant`` opens the two BNO055 IMUs (their calibration status checked), settles the thresholds, opens the
RehaStim with them, aligns the IMUs and yields a ``HardwarePlant`` wrapped in a ``SessionPlant`` (a rest and the
operator's go-ahead before each stage: ``fesrl.session``), stopping everything after; ``q`` on the terminal (or from a
scripted operator: ``fesrl.session.console``), SIGINT and SIGTERM stop stimulation.
``stimulator=sim`` gives a ``SimulatedPerson`` instead (``session_plant`` picks), at full simulation speed.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from fesrl.config import drives_device
from fesrl.logging.run_record import write_json_atomic
from fesrl.plants.arm import ArmPlant
from fesrl.plants.base import Measurement
from fesrl.plants.hardware import AngleSample, HardwareError, HardwarePlant, UnconfirmedStop, first_line
from fesrl.plants.sensing import DriftClock
from fesrl.runner.build import model_scenario
from fesrl.runner.hardware_config import stimulator_settings
from fesrl.session.console import OperatorConsole
from fesrl.session.imu_check import calibration_problem
from fesrl.session.stages import SessionGuard, SessionPlant
from fesrl.session.subject import recording, subject_record
from fesrl.session.threshold_stage import device_record, session_thresholds, simulated_thresholds, with_thresholds
from fesrl.session_progress import SessionProgress, record_progress, record_session
from fesrl.termination import EXIT_TERMINATED, terminate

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


def _device_error_types() -> tuple[type[BaseException], ...]:
    from fesrl.sensors.bno055 import SensorError
    from fesrl.stim.rehastim import StimulatorError

    return (SensorError, StimulatorError, OSError, ValueError)


@contextlib.contextmanager
def hardware_plant(cfg: DictConfig, run_dir: Path, progress: SessionProgress | None = None,
                   console: OperatorConsole | None = None) -> Iterator[SessionPlant]:  # fmt: skip
    """Open the IMUs, check their calibration and align them (the arm relaxed), settle the thresholds (the first
    stimulating stage), open the stimulator with them, and yield the plant (a ``SessionPlant``: a go-ahead and a
    rest before each stage); everything is stopped after.

    ``progress``: what a resumed session had finished; its thresholds and IMU alignment are reused. Inside, SIGINT
    and SIGTERM stop the stimulator first (``stop_on_signals``), then raise; so does a key (``console``: the
    operator's keys, by default ``session.go_ahead``'s).
    """
    from fesrl.sensors.elbow_imu import ElbowImu
    from fesrl.stim.rehastim import make_stimulator, stop_on_signals

    progress = progress or SessionProgress()
    sensor = cfg.scenario.sensor
    errors = _device_error_types()
    try:
        with contextlib.ExitStack() as stack:
            if console is None:
                console = stack.enter_context(OperatorConsole(str(cfg.session.go_ahead)))
            console.watching = True
            settings = stimulator_settings(cfg)
            imu = ElbowImu.from_ports(str(sensor.upper_arm_port), str(sensor.forearm_port),
                                      timeout_s=float(sensor.timeout_s))  # fmt: skip
            stack.callback(imu.close)
            try:
                imu.open()
                check_imu_calibration(cfg, imu, run_dir, console)
                align_imus(cfg, imu, run_dir, progress)  # the arm relaxed, before anything stimulates it
            except errors as error:
                raise HardwareError(f"IMU: {first_line(error)}") from error
            before_s = progress.stimulated_s  # a resumed session's earlier processes (session.json)
            budget = f"stimulation budget: max_session_s={settings['max_session_s']} s" + (
                f", {before_s:.0f} s used before this resume" if before_s else "")  # fmt: skip
            thresholds, used_s = session_thresholds(cfg, run_dir, progress, console, settings,
                                                    lambda stage: console.go_ahead(stage, budget))  # fmt: skip
            session_settings = with_thresholds(cfg, settings, thresholds, before_s + used_s)
            try:
                stimulator = make_stimulator(str(cfg.stimulator.name), **session_settings)
            except errors as error:
                raise HardwareError(f"stimulator {cfg.stimulator.port}: {first_line(error)}") from error
            record_session(run_dir, device=device_record(cfg, stimulator))
            stack.enter_context(subject_recording(cfg, run_dir))
            plant: HardwarePlant | None = None
            guard: SessionGuard | None = None
            try:
                with stop_on_signals(stimulator):
                    try:
                        imu.start(float(sensor.rate_hz))
                    except errors as error:
                        raise HardwareError(f"IMU: {first_line(error)}") from error
                    plant = HardwarePlant(
                        stimulator, ImuAngleSource(imu), float(cfg.scenario.loop_period_s),
                        max_sample_age_s=float(sensor.max_sample_age_s), stop_event=console.stop_event,
                    )  # fmt: skip
                    ceilings = tuple(float(r.current_max_ma) for r in session_settings["current_ranges"])
                    guard = SessionGuard(console, stimulator, float(cfg.session.rest_s), ceilings,
                                         used_before_s=before_s + used_s,
                                         on_stage_end=lambda used, at: record_usage(run_dir, used, at))  # fmt: skip
                    if used_s > 0 or (not progress.thresholds and thresholds[0].source == "operator"):
                        guard.stage_ended()  # the threshold stage stimulated: rest before the next one
                    elif progress.last_stimulation_end is not None:
                        guard.resume_rest(progress.last_stimulation_end)  # rest what is left since then
                    yield SessionPlant(plant, guard)
            finally:
                try:
                    if plant is not None:
                        plant.close()
                    else:
                        close_driver(stimulator, errors)
                finally:
                    if guard is not None:
                        with contextlib.suppress(OSError, ValueError):
                            guard.stage_ended()  # what this process stimulated, for a resume
    except SystemExit as error:  # stop_on_signals' SIGTERM: the stimulator is stopped; end like any SIGTERM
        if error.code != EXIT_TERMINATED:
            raise
        terminate()


def record_usage(run_dir: Path, stimulated_s: float, ended_at: float) -> None:
    """``session.json``: ``stimulated_s`` s of stimulation used so far, the last stimulating stage ended at
    ``ended_at`` (wall clock): a resumed session's budget and first rest start from them."""
    record_progress(run_dir, stimulated_s=float(stimulated_s), last_stimulation_end=float(ended_at))


def close_driver(stimulator: Any, errors: tuple[type[BaseException], ...]) -> None:
    """Close a driver no plant owns yet: an unconfirmed stop is ``UnconfirmedStop`` (never suppressed); other
    failures of the close are suppressed (the device acknowledged being stopped)."""
    try:
        stimulator.close()
    except errors as error:
        if getattr(error, "stop_unconfirmed", False):
            raise UnconfirmedStop(f"stimulator: {first_line(error)}") from error


def align_imus(cfg: DictConfig, imu: Any, run_dir: Path, progress: SessionProgress) -> None:
    """Align the IMUs at ``scenario.sensor.reference_angle_deg`` (``imu_alignment.json``, written atomically), or
    reuse a resumed session's alignment."""
    from fesrl.sensors.elbow_angle import ElbowAlignment

    sensor = cfg.scenario.sensor
    saved = run_dir / "imu_alignment.json"
    if progress.imu_alignment and saved.is_file():
        imu.alignment = ElbowAlignment.from_dict(json.loads(saved.read_text()))
        print(f"IMU alignment: reused from {saved} (start a new session if the IMUs were moved)")
        return
    alignment = imu.align(float(sensor.reference_angle_deg), n_samples=int(sensor.alignment_samples),
                          axis=tuple(float(a) for a in sensor.axis))  # fmt: skip
    write_json_atomic(saved, alignment.to_dict())
    record_progress(run_dir, imu_alignment=True)


def check_imu_calibration(cfg: DictConfig, imu: Any, run_dir: Path, console: OperatorConsole) -> None:
    """Refuse (``HardwareError``, one line) to go on while a BNO055 reports CALIB_STAT below
    ``session.imu_min_level`` (``fesrl.session.imu_check``), unless ``session.imu_calibration=ignore``; the status
    is recorded in ``session.json`` either way."""
    statuses = {sensor.name: sensor.calibration_status() for sensor in (imu.upper, imu.forearm)}
    problem = calibration_problem(statuses, int(cfg.session.imu_min_level))
    ignored = problem is not None and cfg.session.imu_calibration == "ignore"
    record_session(run_dir, imu_calibration={"status": statuses, "accepted": problem is None,
                                             "overridden": ignored})  # fmt: skip
    if problem is None:
        console.say("IMU calibration: " + ", ".join(f"{name} {levels}" for name, levels in statuses.items()))
    elif ignored:
        console.say(f"warning: {problem.split(' (')[0]}; going on (session.imu_calibration=ignore)")
    else:
        raise HardwareError(problem)


@contextlib.contextmanager
def subject_recording(cfg: DictConfig, run_dir: Path) -> Iterator[None]:
    """While inside, every episode's MCAP metadata carries the session's record of ``session.json`` (subject,
    device, thresholds); the subject is written there first."""
    values = OmegaConf.to_container(cfg.session.subject, resolve=True)
    assert isinstance(values, dict)
    record = record_session(run_dir, subject=subject_record(values))
    with recording(**{key: record.get(key) for key in ("subject", "device", "thresholds")}):
        yield


class SimulatedPerson(ArmPlant):
    """The volunteer of a simulated session (``stimulator=sim``): the vertical arm of the config's ``person``, at
    full simulation speed, behind ``device_model`` (``fesrl.envs.stimulation.SimulatedStimulator``: by default the
    hardware default device, ``fesrl.runner.build.HARDWARE_DEFAULT_DEVICE``); nothing to stop between episodes and
    no real-time loop to time.

    One person over the whole session, as the emulated person and a volunteer are: the muscles' fatigue carries from
    one episode to the next, recovering over ``rest_s`` s between them (``session.rest_s``, the rest a session takes
    between stages), and the efficacy drift counts the session's stimulated seconds (``drift_clock``, shared by the
    session's envs: ``fesrl.plants.sensing.DriftClock``).
    """

    def __init__(self, scenario: str, person: Any, device_model: Any, rest_s: float = 0.0, **kwargs: Any) -> None:
        super().__init__(scenario, person, **kwargs)
        self.device_model = device_model
        self.rest_s = float(rest_s)
        self.drift_clock = DriftClock()
        self._episodes = 0
        self._next_rest_s: float | None = None

    def threshold_ramp(self, currents_ma: Sequence[float], pulse_width_us: float, tick_s: float) -> float:
        """What a session's threshold procedure does to the person, without an operator: the ramp's delivered
        ``currents_ma`` (one per ``tick_s``, at ``pulse_width_us``, on the person's reference channel by
        strength-duration, scaled by the drift's efficacy), so that fatigue and the drift clock carry into the session
        as on the emulator; counts as the session's first stage. Returns the seconds stimulated."""
        from fesrl.physiology.strength_duration import equivalent_intensity
        from fesrl.plants.sensing import efficacy_gain

        self.reset(np.random.default_rng(0), randomize=False)
        drift = self.person.sensing.gain_drift_per_min
        stimulated = 0.0
        for current in currents_ma:
            intensity = float(equivalent_intensity(current, pulse_width_us, self.person.stimulus)) if current else 0.0
            gain = efficacy_gain(self.drift_clock.stimulated_s, drift) if drift else 1.0
            self.apply(np.array([min(max(intensity * gain, 0.0), 1.0)]), tick_s)
            if current > 0:
                self.drift_clock.stimulated_s += tick_s
                stimulated += tick_s
        return stimulated

    def reset(self, rng: np.random.Generator, randomize: bool, target: float | None = None) -> Measurement:
        """The next episode of the session: the arm at rest, the muscles as the last episode and a rest of
        ``rest_s`` left them (rested only before the first)."""
        carried = None
        if self._episodes:
            rest_s = self.rest_s if self._next_rest_s is None else self._next_rest_s
            self.fatigue.step(np.zeros_like(self.fatigue.fitness), rest_s)  # no activation: recovery only
            carried = self.fatigue.fitness
        self._next_rest_s = None
        measurement = super().reset(rng, randomize, target)
        self._episodes += 1
        if carried is None:
            return measurement
        self.fatigue.reset(carried)
        return self._measurement()

    def rest_next(self, seconds: float) -> None:
        """The person recovers for ``seconds`` before the next episode instead of ``rest_s``; later ones do not."""
        self._next_rest_s = float(seconds)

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
    if drives_device(cfg):
        with hardware_plant(cfg, run_dir, progress) as plant:
            yield plant
        return
    from fesrl.plants.person import person_from_mapping

    values = OmegaConf.to_container(cfg.person, resolve=True)
    assert isinstance(values, dict)
    person = person_from_mapping(values)
    print(f"simulated session: {person.name} (person=...), the model is person={MODEL_PERSON}")
    write_json_atomic(run_dir / SIMULATED_PERSON_FILE, simulated_person_truth(person))
    record_session(run_dir, device=device_record(cfg),
                   thresholds=simulated_thresholds(person, float(cfg.stimulator.max_intensity)))  # fmt: skip
    plant = SimulatedPerson(model_scenario(cfg), person, simulated_device_model(cfg, person),
                            rest_s=float(cfg.session.rest_s), random_initial_fitness=1.0)  # fmt: skip
    if runs_threshold_ramp(cfg):
        simulated_threshold_ramp(cfg, plant)
    try:
        with subject_recording(cfg, run_dir):
            yield plant
    finally:
        plant.close()


def runs_threshold_ramp(cfg: DictConfig) -> bool:
    """Whether a hardware session with this config ramps the thresholds (``session_thresholds``): the procedure is
    on, an operator marks it (not ``session.go_ahead=auto``) and no ``from_file`` gives them."""
    threshold = cfg.session.threshold
    return (bool(threshold.procedure) and str(cfg.session.go_ahead) != "auto"
            and threshold.get("from_file") is None)  # fmt: skip


def simulated_threshold_ramp(cfg: DictConfig, plant: SimulatedPerson) -> None:
    """The threshold procedure's ramp on a simulated session's person, as a hardware session runs it to reach the
    session's range: from ``session.threshold.start_ma`` at ``rate_ma_s`` up to the level tolerated, ``current_max_ma
    / (1 - margin_fraction)`` (within the device's maximum), on the device's current steps at the channel's pulse
    width; the operator's marks are the range itself (``simulated_thresholds``)."""
    from fesrl.session.thresholds import ramp_currents_ma

    model = plant.device_model
    channel = model.current_ranges[0]
    threshold = cfg.session.threshold
    tolerated = min(channel.current_max_ma / (1.0 - float(threshold.margin_fraction)), model.device.max_current_ma)
    step = float(model.device.current_step_ma)
    currents = ramp_currents_ma(float(threshold.start_ma), float(threshold.rate_ma_s), tolerated, step,
                                float(cfg.scenario.loop_period_s))  # fmt: skip
    seconds = plant.threshold_ramp(currents, channel.pulse_width_us, float(cfg.scenario.loop_period_s))
    print(f"threshold (simulated): the ramp from {float(threshold.start_ma):g} to {tolerated:g} mA stimulated the "
          f"person for {seconds:.0f} s (fatigue and drift carry into the session)")


def simulated_device_model(cfg: DictConfig, person: Any) -> Any:
    """The device model between a simulated session's gate and its volunteer: ``stimulator.device`` (null: the
    hardware default), ``stimulator.modulation`` and the channel's range (null entries: the person's reference)."""
    from fesrl.envs.stimulation import SimulatedStimulator
    from fesrl.runner.build import simulated_device
    from fesrl.stim.current import CurrentRange

    s, reference = cfg.stimulator, person.stimulus
    current_range = CurrentRange(
        float(reference.current_min_ma if s.current_min_ma is None else s.current_min_ma),
        float(reference.current_max_ma if s.current_max_ma is None else s.current_max_ma),
        int(reference.pulse_width_us if s.pulse_width_us is None else s.pulse_width_us),
    )
    return SimulatedStimulator(simulated_device(cfg), str(s.modulation), [current_range], reference,
                               float(s.off_below))  # fmt: skip


def timing_of(plant: Any) -> dict[str, Any] | None:
    """The real-time loop's jitter statistics and the angle's health of a session's plant (None for a simulated
    person)."""
    stats = plant.timing()
    return None if stats is None else {**stats.as_dict(), **plant.sensing_stats()}
