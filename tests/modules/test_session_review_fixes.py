"""Review findings on the operator's session, in process: an unconfirmed stop of the threshold ramp (#4), the limits
of the measured ranges (#5), a zero ramp ceiling (#6), a resumed session's budget and rest (#9), thresholds of
another subject or device (#10), and which errors of an evaluation episode are the trajectory's (#16)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hydra import compose, initialize_config_module

from fesrl.config import ConfigError
from fesrl.plants.hardware import UnconfirmedStop
from fesrl.session.console import OperatorConsole, Stage
from fesrl.session.stages import SessionGuard
from fesrl.session.thresholds import ChannelThreshold, write_thresholds
from fesrl.stim.current import CurrentRange
from fesrl.stim.errors import StopUnconfirmed


def real(*overrides: str):
    with initialize_config_module("fesrl.configs", version_base="1.3"):
        return compose("config", ["scenario=real", "stimulator=rehastim2", "stimulator.port=/dev/null",
                                  "session.go_ahead=stdin", "stimulator.ack_timeout_s=0.1", *overrides])  # fmt: skip


# --- #4: an unconfirmed stop of the threshold ramp is UnconfirmedStop (exit 3), never masked ---------------------
class SilentStopDriver:
    """The ramp's driver whose device never acknowledges a stop (``stop_on`` = "stop": the ramp's own stop; "close":
    only the close's)."""

    channels = (1,)

    def __init__(self, stop_on: str) -> None:
        self.stop_on, self.stimulated_s, self.closed = stop_on, 0.0, False

    def start(self) -> None:
        pass

    def set_intensity(self, intensity: np.ndarray) -> np.ndarray:
        self.stimulated_s += 0.02
        return np.asarray([float(np.floor(intensity[0] * 40.0))])

    def stop(self) -> None:
        if self.stop_on == "stop":
            raise StopUnconfirmed("RehaStim2 on /dev/null: the device did not acknowledge the stop; EMERGENCY")

    def close(self) -> None:
        self.closed = True
        raise StopUnconfirmed("RehaStim2 on /dev/null: the device did not acknowledge the stop; EMERGENCY")


class QuitAtOnce:
    """The operator presses q at the first tick."""

    reads_keys, mode = True, "stdin"

    def drain(self) -> None:
        pass

    def say(self, line: str) -> None:
        pass

    def key(self, timeout_s: float) -> str:
        return "q"


@pytest.mark.parametrize("stop_on", ["stop", "close"])
def test_an_unconfirmed_stop_of_the_ramp_is_unconfirmed_stop(monkeypatch, stop_on: str) -> None:
    import fesrl.stim.rehastim as rehastim
    from fesrl.runner.hardware_config import stimulator_settings
    from fesrl.session.threshold_stage import measure_on_device

    driver = SilentStopDriver(stop_on)
    monkeypatch.setattr(rehastim, "make_stimulator", lambda name, **settings: driver)
    cfg = real()
    used: list[float] = []
    with pytest.raises(UnconfirmedStop, match="did not acknowledge the stop"):  # not OperatorStop/HardwareError
        measure_on_device(cfg, stimulator_settings(cfg), QuitAtOnce(), lambda stage: None, used.append)
    assert driver.closed and used == [pytest.approx(0.02)]  # the seconds it stimulated are reported anyway


# --- #5: the limits follow the ranges the driver drives ------------------------------------------------------------
def test_the_session_driver_and_the_env_gate_get_the_limits_of_the_measured_ranges() -> None:
    from fesrl.real_session import gate_limits
    from fesrl.runner.hardware_config import stimulation_limits, stimulator_settings
    from fesrl.session.threshold_stage import with_thresholds

    cfg = real("stimulator.current_min_ma=[20.0]", "stimulator.max_slew_ma_per_s=30")
    settings = stimulator_settings(cfg)
    assert settings["limits"].max_slew_per_s == pytest.approx((1.5,))  # 30 mA/s over the configured 20 mA
    measured = [ChannelThreshold(1, 5.0, 40.0, 5.0, 40.0, 300, "operator")]
    session = with_thresholds(cfg, settings, measured, 0.0)
    assert session["current_ranges"] == [CurrentRange(5.0, 40.0, 300)]
    assert session["limits"].max_slew_per_s == pytest.approx((30.0 / 35.0,))  # over the measured 35 mA
    plant = SimpleNamespace(stimulator=SimpleNamespace(limits=session["limits"]))
    assert gate_limits(cfg, plant) == session["limits"]  # the env's gate: the driver's limits
    assert gate_limits(cfg, SimpleNamespace()) == stimulation_limits(cfg)  # a simulated person: the config's


def test_a_zero_span_channel_keeps_the_ma_per_s_limit_of_the_others() -> None:
    from fesrl.runner.hardware_config import NO_SLEW_LIMIT_PER_S, stimulation_limits

    cfg = real("stimulator.channels=[1,2]", "stimulator.current_min_ma=[20.0,10.0]",
               "stimulator.current_max_ma=[20.0,40.0]", "stimulator.pulse_width_us=[300,300]",
               "stimulator.max_slew_per_s=null", "stimulator.max_slew_ma_per_s=30")  # fmt: skip
    slew = stimulation_limits(cfg).max_slew_per_s
    assert slew is not None and slew[1] == pytest.approx(1.0)  # 30 mA/s over 30 mA, still limited
    assert slew[0] == NO_SLEW_LIMIT_PER_S


# --- #6: a ramp with no current to rise to is a one-line config error before the driver opens ---------------------
def test_a_zero_ramp_ceiling_is_a_config_error_before_any_driver(monkeypatch) -> None:
    import fesrl.stim.rehastim as rehastim
    from fesrl.runner.hardware_config import stimulator_settings
    from fesrl.session.threshold_stage import measure_on_device

    monkeypatch.setattr(rehastim, "make_stimulator", lambda name, **settings: pytest.fail("a driver was opened"))
    cfg = real("stimulator.current_max_ma=[20.0]", "stimulator.max_intensity=0.03")
    with pytest.raises(ConfigError, match=r"max_intensity=0\.03 x current_max_ma=20") as caught:
        measure_on_device(cfg, stimulator_settings(cfg), QuitAtOnce(), lambda stage: None)
    assert "\n" not in str(caught.value)


# --- #9: a resumed session's budget and first rest -----------------------------------------------------------------
class CountingDriver:
    def __init__(self) -> None:
        self.stimulated_s = 0.0
        self.session_budget_left_s = 100.0


def test_stage_ends_are_persisted_with_the_seconds_used(tmp_path: Path) -> None:
    from fesrl.session_devices import record_usage
    from fesrl.session_progress import read_progress

    driver = CountingDriver()
    guard = SessionGuard(OperatorConsole("auto", out=io.StringIO()), driver, 30.0, (40.0,), clock=lambda: 5.0,
                         wall_clock=lambda: 1000.0, used_before_s=200.0,
                         on_stage_end=lambda used, at: record_usage(tmp_path, used, at))  # fmt: skip
    driver.stimulated_s = 12.0
    guard.stage_ended()
    progress = read_progress(tmp_path)
    assert progress is not None and (progress.stimulated_s, progress.last_stimulation_end) == (212.0, 1000.0)
    guard.wall_clock = lambda: 2000.0
    guard.stage_ended()  # a stop between stages: nothing stimulated since, the end stays
    assert read_progress(tmp_path).last_stimulation_end == 1000.0


def test_a_resumed_session_rests_what_is_left_since_the_last_stage() -> None:
    clock = [50.0]
    out = io.StringIO()
    guard = SessionGuard(OperatorConsole("auto", out=out), CountingDriver(), 30.0, (40.0,), clock=lambda: clock[0],
                         sleep=lambda s: clock.__setitem__(0, clock[0] + s), wall_clock=lambda: 1010.0,
                         used_before_s=200.0)  # fmt: skip
    guard.resume_rest(1000.0)  # the earlier process's last stage ended 10 s ago
    guard.before(Stage("staircase", (22.0,), 16.0))
    assert clock[0] == pytest.approx(70.0)  # 20 s of rest left
    assert "rest: 20 s before the next stage" in out.getvalue() and "200 s stimulated so far" in out.getvalue()


def test_the_resumed_driver_s_budget_starts_from_what_was_used() -> None:
    from fesrl.runner.hardware_config import stimulator_settings
    from fesrl.session.threshold_stage import configured_thresholds, with_thresholds

    cfg = real()
    settings = stimulator_settings(cfg)
    session = with_thresholds(cfg, settings, configured_thresholds(settings), 700.0)
    assert session["max_session_s"] == pytest.approx(1800.0 - 700.0)


def test_usage_in_session_json_is_read_back_strictly(tmp_path: Path) -> None:
    from fesrl.session_progress import ProgressError, read_progress, record_progress

    record_progress(tmp_path, stimulated_s=12.5, last_stimulation_end=1.7e9)
    assert read_progress(tmp_path).stimulated_s == 12.5
    for bad in (-1.0, "12", math.inf, True):
        (tmp_path / "session.json").write_text(json.dumps({"stimulated_s": bad}) if bad != math.inf
                                               else '{"stimulated_s": Infinity}')  # fmt: skip
        with pytest.raises(ProgressError, match="stimulated_s"):
            read_progress(tmp_path)


# --- #10: thresholds of another subject or device are refused with one line --------------------------------------
def saved_thresholds(tmp_path: Path, subject: str | None, device: str) -> Path:
    thresholds = [ChannelThreshold(1, 14.0, 36.0, 14.0, 32.0, 300, "operator")]
    return write_thresholds(tmp_path, thresholds, {"name": device}, subject)


@pytest.mark.parametrize(("subject", "device", "says"), [
    ("S01", "rehastim2", "thresholds of subject 'S01', this session's session.subject.id='S02'"),
    ("S02", "rehastim1", "measured on stimulator 'rehastim1', this session's stimulator='rehastim2'"),
    (None, "rehastim2", "thresholds of subject None, this session's session.subject.id='S02'"),
])  # fmt: skip
def test_from_file_of_another_subject_or_device_is_refused_before_any_device(tmp_path, subject, device, says):
    from fesrl.runner.checks import check_session

    path = saved_thresholds(tmp_path, subject, device)
    assert json.loads(path.read_text())["subject"] == subject
    with pytest.raises(ConfigError, match=says) as caught:
        check_session(real("session.subject.id=S02", f"session.threshold.from_file={path}"))
    assert "\n" not in str(caught.value)
    same_subject = [] if subject is None else [f"session.subject.id={subject}"]  # the file's own subject and device
    check_session(real(*same_subject, f"stimulator={device}", f"session.threshold.from_file={path}"))


def test_a_resume_with_another_subject_s_thresholds_is_refused(tmp_path: Path) -> None:
    from fesrl.runner.checks import check_real_resume
    from fesrl.session_progress import record_progress

    saved_thresholds(tmp_path, "S01", "rehastim2")
    record_progress(tmp_path, thresholds=True)
    cfg = real("session.subject.id=S02", f"resume={tmp_path}", "command=run")
    with pytest.raises(ConfigError, match=r"thresholds of subject 'S01'.*'S02'"):
        check_real_resume(cfg, tmp_path)


# --- #16: only the trajectory's own error is the user's ---------------------------------------------------------
@pytest.mark.parametrize("error", [ValueError("a driver bug"), ZeroDivisionError("x")])
def test_an_error_of_the_episode_is_not_a_trajectory_error(monkeypatch, tmp_path, error) -> None:
    from fesrl.envs.trajectories import TrajectoryError
    from fesrl.runner import evaluation

    def episode(*args, **kwargs):
        raise error

    stops: list[int] = []
    monkeypatch.setattr(evaluation, "logged_episode", episode)
    env = SimpleNamespace(channel_names=["biceps"], task=SimpleNamespace(tracked_index=0),
                          plant=SimpleNamespace(channel_muscles=["biceps"], measurement_names=["elbow_angle_deg"]))
    cfg = real()
    with pytest.raises(type(error), match=str(error)):
        evaluation.evaluate_trajectory(cfg, None, tmp_path, env, "pid", "x", "x", lambda: stops.append(1))
    error_of_trajectory = TrajectoryError("trajectory targets must lie in [0, 120]")
    monkeypatch.setattr(evaluation, "logged_episode", lambda *a, **k: (_ for _ in ()).throw(error_of_trajectory))
    with pytest.raises(ConfigError, match=r"task.trajectory: trajectory targets must lie"):
        evaluation.evaluate_trajectory(cfg, None, tmp_path, env, "pid", "x", "x", lambda: stops.append(1))
    assert stops == [1, 1]  # stimulation stopped either way
