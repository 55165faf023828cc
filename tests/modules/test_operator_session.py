"""The operator's session, in process: the go-ahead over a pipe, the threshold ramp on a fake driver with an
injected clock, the rest's countdown, the IMU calibration rule and the subject record's checks."""

from __future__ import annotations

import io
import os
import threading
import time

import numpy as np
import pytest

from fesrl.plants.hardware import HardwareError, OperatorStop
from fesrl.session.console import Declined, OperatorConsole, Stage, check_go_ahead_mode
from fesrl.session.imu_check import calibration_problem
from fesrl.session.stages import SessionGuard, SessionPlant
from fesrl.session.subject import recording, session_metadata, subject_problem
from fesrl.session.thresholds import RampSettings, channel_range, measure_channel, ramp_current_ma

STAGE = Stage("staircase", (22.0,), 16.0)


class Pipe:
    """A scripted operator's pipe: keys written at the write end, the console reading the read end."""

    def __init__(self, keys: bytes = b"", close: bool = False) -> None:
        read_fd, self.write_fd = os.pipe()
        self.stream = os.fdopen(read_fd, "r")
        if keys:
            os.write(self.write_fd, keys)
        if close:
            os.close(self.write_fd)
            self.write_fd = -1

    def console(self) -> OperatorConsole:
        return OperatorConsole("stdin", stream=self.stream, out=io.StringIO())

    def close(self) -> None:
        if self.write_fd >= 0:
            os.close(self.write_fd)
        self.stream.close()


def answer_after_the_prompt(pipe: Pipe, console: OperatorConsole, keys: bytes, close: bool) -> None:
    deadline = time.monotonic() + 10.0
    while "press y" not in console.out.getvalue() and time.monotonic() < deadline:
        time.sleep(0.01)
    if keys:
        os.write(pipe.write_fd, keys)
    if close:  # forget the fd before closing it: the test's own close() (after the EOF) must not close it again
        fd, pipe.write_fd = pipe.write_fd, -1
        os.close(fd)


@pytest.mark.parametrize(("keys", "close", "given"), [(b"y\n", False, True), (b"n\n", False, False),
                                                       (b"", True, False), (b"\n \ny", False, True)])  # fmt: skip
def test_the_go_ahead_over_a_pipe_needs_a_y(keys, close, given):
    """The keys arrive after the prompt, as a scripted operator sends them: keys pressed before it are forgotten."""
    pipe = Pipe()
    try:
        with pipe.console() as console:
            threading.Thread(target=answer_after_the_prompt, args=(pipe, console, keys, close), daemon=True).start()
            if given:
                console.go_ahead(STAGE, "budget")
                assert "up to 22 mA for at most 16 s" in console.out.getvalue()
            else:
                with pytest.raises(Declined, match="no go-ahead for staircase"):
                    console.go_ahead(STAGE, "budget")
    finally:
        pipe.close()


def test_auto_gives_the_go_ahead_and_says_so():
    out = io.StringIO()
    OperatorConsole("auto", out=out).go_ahead(STAGE, "budget left 10 s")
    assert "given (session.go_ahead=auto)" in out.getvalue() and "budget left 10 s" in out.getvalue()


def test_ask_without_a_terminal_is_refused_and_the_opt_outs_are_not():
    assert "session.go_ahead=auto" in check_go_ahead_mode("ask", is_terminal=False)
    assert check_go_ahead_mode("ask", is_terminal=True) is None
    assert check_go_ahead_mode("stdin", is_terminal=False) is None and check_go_ahead_mode("auto", False) is None


def test_a_stop_key_during_a_stage_sets_the_stop_event():
    pipe = Pipe()
    try:
        with pipe.console() as console:
            console.watching = True
            os.write(pipe.write_fd, b"q")
            assert console.stop_event.wait(2.0)
    finally:
        pipe.close()


class FakeStimulator:
    """A driver of range 0..full_scale mA (intensity 1) in 2 mA steps, its gate's ceiling at ``max_intensity``,
    recording what it was sent."""

    channels = (1, 2)

    def __init__(self, ceiling_ma: float, max_intensity: float = 1.0) -> None:
        self.full_scale_ma, self.max_intensity = ceiling_ma / max_intensity, max_intensity
        self.ceiling_ma, self.sent, self.stimulating, self.stops = ceiling_ma, [], False, 0

    def start(self) -> None:
        self.stimulating = True

    def set_intensity(self, intensity: np.ndarray) -> np.ndarray:
        assert self.stimulating
        currents = np.floor(np.clip(intensity, 0, self.max_intensity) * self.full_scale_ma / 2 + 1e-9) * 2
        self.sent.append(currents.copy())
        return currents

    def stop(self) -> None:
        self.stimulating, self.stops = False, self.stops + 1


class ScriptedKeys:
    """A console stand-in whose operator presses ``key`` once the delivered current reaches ``at_ma``."""

    reads_keys = True

    def __init__(self, stimulator: FakeStimulator, marks: list[tuple[float, str]]) -> None:
        self.stimulator, self.marks, self.lines = stimulator, list(marks), []

    def drain(self) -> None:
        pass

    def say(self, line: str) -> None:
        self.lines.append(line)

    def key(self, timeout_s: float) -> str | None:
        if self.marks and self.stimulator.sent and self.stimulator.sent[-1].max() >= self.marks[0][0]:
            return self.marks.pop(0)[1]
        return None


def ramp(stimulator: FakeStimulator, marks: list[tuple[float, str]], index: int = 0):
    clock = [0.0]
    settings = RampSettings(start_ma=4.0, rate_ma_s=1.0, margin_fraction=0.1, step_ma=2.0, tick_s=0.02)
    result = measure_channel(stimulator, index, stimulator.ceiling_ma, stimulator.full_scale_ma, 300, settings,
                             ScriptedKeys(stimulator, marks), clock=lambda: clock[0],
                             sleep=lambda s: clock.__setitem__(0, clock[0] + s))  # fmt: skip
    return result, clock[0]


def test_the_ramp_marks_the_motor_threshold_and_the_tolerated_level():
    stimulator = FakeStimulator(40.0)
    result, elapsed_s = ramp(stimulator, [(16.0, "m"), (30.0, "t")])
    assert (result.motor_threshold_ma, result.tolerated_ma) == (16.0, 30.0)
    assert (result.current_min_ma, result.current_max_ma) == (16.0, 26.0)  # 30 mA less 10 %, down to 2 mA steps
    assert elapsed_s == pytest.approx(26.0, abs=0.1)  # 4 -> 30 mA at 1 mA/s
    sent = np.array(stimulator.sent)
    assert sent[:, 1].max() == 0 and sent[:, 0].max() == 30.0 and stimulator.stops == 1 and not stimulator.stimulating


def test_the_ramp_never_passes_the_ceiling_and_a_stop_key_stops_at_once():
    stimulator = FakeStimulator(24.0)
    result, _ = ramp(stimulator, [(14.0, "m")], index=1)
    assert result.tolerated_ma == 24.0 and np.array(stimulator.sent).max() == 24.0
    stimulator = FakeStimulator(40.0)
    with pytest.raises(OperatorStop, match=r"\(key 'q'\) at 12 mA"):
        ramp(stimulator, [(12.0, "q")])
    assert not stimulator.stimulating and np.array(stimulator.sent).max() == 12.0


def test_a_tolerance_mark_without_a_motor_threshold_is_an_error_with_stimulation_off():
    stimulator = FakeStimulator(40.0)
    with pytest.raises(HardwareError, match="no motor threshold marked"):
        ramp(stimulator, [(10.0, "t")])
    assert not stimulator.stimulating


def test_ramp_and_range_arithmetic():
    assert ramp_current_ma(3.0, 4.0, 1.0, 40.0) == 7.0 and ramp_current_ma(100.0, 4.0, 1.0, 40.0) == 40.0
    assert channel_range(14.0, 40.0, 0.1, 1.0) == (14.0, 36.0)
    with pytest.raises(ValueError, match="not above the motor threshold"):
        channel_range(20.0, 21.0, 0.1, 2.0)


def test_a_rest_counts_down_from_the_last_stage_and_q_ends_it():
    clock = [100.0]
    out = io.StringIO()
    console = OperatorConsole("auto", out=out)
    guard = SessionGuard(console, object(), 30.0, (40.0,), clock=lambda: clock[0],
                         sleep=lambda s: clock.__setitem__(0, clock[0] + s))  # fmt: skip
    guard.before(STAGE)  # the first stage: no rest
    assert "rest" not in out.getvalue()
    guard.stage_ended()
    clock[0] += 12.0  # the agent learned for 12 s: that was rest too
    guard.before(STAGE)
    assert clock[0] == pytest.approx(130.0) and "rest: 18 s before the next stage" in out.getvalue()
    assert "rest: 10 s" in out.getvalue() and "rest: 1 s" in out.getvalue()
    assert "stimulation budget: not reported" in out.getvalue()
    pipe = Pipe()
    try:
        with pipe.console() as keys:
            guard = SessionGuard(keys, object(), 30.0, (40.0,), clock=lambda: 0.0)  # a rest that never ends by itself
            guard.stage_ended()
            threading.Timer(0.3, os.write, (pipe.write_fd, b"q")).start()  # after the rest's drain()
            with pytest.raises(OperatorStop, match="during a rest"):
                guard.rest()
    finally:
        pipe.close()


def test_the_rest_before_the_tests_replaces_the_next_rest_only():
    """``rest_next`` (``session.rest_before_tests_s``) sets the rest before the next stage; the one after is
    ``rest_s`` again, and the countdown names the setting that set it."""
    clock = [0.0]
    out = io.StringIO()
    guard = SessionGuard(OperatorConsole("auto", out=out), object(), 30.0, (40.0,), clock=lambda: clock[0],
                         sleep=lambda s: clock.__setitem__(0, clock[0] + s))  # fmt: skip

    class Plant:
        def stop(self) -> None: ...
        def reset(self) -> str:
            return "reset"

    plant = SessionPlant(Plant(), guard)
    plant.reset()  # the first stage: no rest
    plant.stop()
    plant.rest_next(600.0)
    assert plant.reset() == "reset" and clock[0] == pytest.approx(600.0)
    assert "(session.rest_before_tests_s=600)" in out.getvalue()
    plant.stop()
    plant.reset()
    assert clock[0] == pytest.approx(630.0) and "rest: 30 s before the next stage (session.rest_s=30)" in out.getvalue()


def test_imu_calibration_rule():
    good = {"sys": 3, "gyr": 3, "acc": 1, "mag": 0}
    assert calibration_problem({"upper_arm": good, "forearm": good}, 1) is None  # the magnetometer is not needed
    problem = calibration_problem({"upper_arm": good, "forearm": {**good, "gyr": 0}}, 1)
    assert "forearm gyr=0" in problem and "session.imu_calibration=ignore" in problem and "upper" not in problem


@pytest.mark.parametrize("bad", ["Jane Doe", "", "a" * 33, "x/y"])
def test_a_subject_id_that_could_be_a_name_is_refused(bad):
    assert "pseudonymous id" in subject_problem({"id": bad})
    assert subject_problem({"id": "S-01_a.b", "operator": "op7", "notes": "left electrode re-wetted"}) is None


def test_the_record_is_in_the_metadata_only_inside_the_session():
    with recording(subject={"id": "S01"}, thresholds=None) as record:
        record["device"] = {"name": "rehastim1"}
        assert set(session_metadata()) == {"session_subject", "session_device"}
    assert session_metadata() == {}


def test_the_ramp_rises_at_rate_ma_s_when_max_intensity_is_below_1():
    """Review #6: the ramp driver's range is 0..current_max_ma (40 mA); at max_intensity=0.5 the ceiling is 20 mA,
    and the current still rises at 1 mA/s from start_ma (normalising by the ceiling doubled both)."""
    stimulator = FakeStimulator(20.0, max_intensity=0.5)
    result, elapsed_s = ramp(stimulator, [(10.0, "m"), (16.0, "t")])
    assert (result.motor_threshold_ma, result.tolerated_ma) == (10.0, 16.0)
    assert elapsed_s == pytest.approx(12.0, abs=0.1)  # 4 -> 16 mA at 1 mA/s
    assert np.array(stimulator.sent)[0, 0] == 4.0  # it starts at start_ma, not twice it


def test_a_zero_ramp_ceiling_is_one_line_naming_the_values():
    from fesrl.session.thresholds import ramp_ceilings_ma

    assert ramp_ceilings_ma([1, 2], [40.0, 21.0], 0.5, 2.0) == [20.0, 10.0]
    with pytest.raises(ValueError, match=r"channel 2: stimulator.max_intensity=0.03 x current_max_ma=20") as caught:
        ramp_ceilings_ma([1, 2], [40.0, 20.0], 0.03, 1.0)
    assert "\n" not in str(caught.value)
