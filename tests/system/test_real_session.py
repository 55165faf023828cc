"""``scenario=real`` end to end against ``fesrl emulate`` over real ptys, in separate processes as on hardware.

Each test starts the emulator (an emulated person behind an emulated RehaStim and two BNO055s) and runs the
installed ``fesrl`` command against the device paths it prints.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from fesrl.logging.mcap_read import read_episode
from fesrl.stim.current import DEVICES, CurrentRange
from fesrl.stim.pulses import stimulus_pulses

pytestmark = pytest.mark.slow  # whole real-time sessions over ptys: 20-110 s each

FESRL = [sys.executable, "-m", "fesrl.cli"]
EVENT = re.compile(r"^stimulation (on|off).*monotonic ([0-9.]+) s")
TOLERANT = ["scenario.sensor.max_sample_age_s=0.3", "scenario.sensor.alignment_samples=10", "progress=false",
            "session.go_ahead=auto", "live.port=0"]
"""The hardware default staleness limit is 0.1 s; a test machine running other jobs on 2 cores can starve the IMU
reader thread for longer than that, which (correctly) ends the session. The stale-reading stop itself is tested in
tests/modules/test_hardware_plant.py. ``session.go_ahead=auto``: these tests are not about the go-ahead (that is
tests/system/test_operator_session.py, and the whole session below answers it by a scripted operator).
``live.port=0``: the live view on a free port, so a session running beside the tests (on the default 8765) adds no
"port in use" line to the stderr these tests read."""
SHORT_CALIBRATION = [*TOLERANT, "session.rest_s=0",
    "scenario.env.episode_s=4", "scenario.finetune.episodes=2", "scenario.finetune.episode_s=3",
    "scenario.staircase.levels=[0.2,0.35,0.3]", "scenario.staircase.hold_s=1", "scenario.staircase.rest_s=0.5",
    "scenario.identification.max_evaluations=12",
]  # fmt: skip
SHORT_SESSION = [*SHORT_CALIBRATION, "controller.train.episodes=2", "controller.agent.updates_per_episode=20",
                 "controller.agent.warmup_episodes=1"]  # fmt: skip


class Emulator:
    """``fesrl emulate`` in a subprocess; collects its stimulation on/off events (monotonic times)."""

    def __init__(self, protocol: str) -> None:
        self.process = subprocess.Popen(
            [*FESRL, "emulate", f"stimulator={protocol}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        self.lines: list[str] = []
        self.events: list[tuple[str, float]] = []
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip())
            if line.startswith("overrides: "):
                self.overrides = line.split(" ", 1)[1].split()
                break
        else:
            pytest.fail(f"emulator did not start: {self.lines}")
        self.stimulator_path = self.lines[0]
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip())
            match = EVENT.match(line)
            if match:
                self.events.append((match.group(1), float(match.group(2))))

    def wait_for(self, state: str, after_s: float, timeout_s: float) -> float:
        """Monotonic time of the first ``state`` event after ``after_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for kind, at in list(self.events):
                if kind == state and at >= after_s:
                    return at
            time.sleep(0.01)
        pytest.fail(f"no 'stimulation {state}' after {after_s:.3f} within {timeout_s} s: {self.lines[-5:]}")

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            self.process.wait(timeout=10)


@pytest.fixture(params=["rehastim1", "rehastim2"])
def protocol(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def emulator(protocol: str) -> Iterator[Emulator]:
    emulated = Emulator(protocol)
    yield emulated
    emulated.close()


def client(protocol: str, emulator: Emulator, command: str, run_dir: Path, *extra: str) -> subprocess.Popen:
    args = [*FESRL, command, "scenario=real", f"stimulator={protocol}", *emulator.overrides,
            f"hydra.run.dir={run_dir}", *extra]  # fmt: skip
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def trajectory_csv(tmp_path: Path, duration_s: float) -> Path:
    path = tmp_path / "trajectory.csv"
    path.write_text(f"time_s,target\n0,20\n{duration_s / 2},40\n{duration_s},40\n")  # the relaxed arm hangs at ~6 deg
    return path


def stimulating_eval(protocol: str, emulator: Emulator, tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    """A 60 s PID evaluation on the person holding 45 deg, returned once the emulator has stimulated for 0.5 s."""
    run_dir = tmp_path / "run"
    csv = tmp_path / "trajectory.csv"  # its episode: eval_trajectory
    csv.write_text("time_s,target\n0,45\n60,45\n")  # well above the relaxed arm: the PID stimulates while rising
    started = time.monotonic()
    proc = client(protocol, emulator, "eval", run_dir, "controller=pid", f"task.trajectory={csv}", *TOLERANT)
    emulator.wait_for("on", started, timeout_s=60)
    time.sleep(0.5)
    return proc, run_dir


def stop_while_stimulating(emulator: Emulator, stop: Callable[[], None], timeout_s: float = 30.0) -> float:
    """Call ``stop`` while the emulator's channel is on; the monotonic time it was called.

    The PID may switch the channel off by itself (an overshoot under ``off_below``); a stop sent then proves nothing,
    so this waits for stimulation to be on. Fails if an off event turns out to precede the stop (it was in flight).
    """
    deadline = time.monotonic() + timeout_s
    while not (emulator.events and emulator.events[-1][0] == "on"):
        assert time.monotonic() < deadline, emulator.lines[-5:]
        time.sleep(0.005)
    sent = time.monotonic()
    stop()
    time.sleep(0.05)  # an event already in the pipe arrives
    before = [kind for kind, at in emulator.events if at < sent]
    assert before[-1] == "on", f"stimulation had stopped before the stop was sent: {emulator.lines[-5:]}"
    return sent


SCRIPTED_OPERATOR = [sys.executable, "-m", "fesrl.session.scripted_operator", "--motor-ma", "16",
                     "--tolerated-ma", "40", "--"]  # fmt: skip
"""Marks a motor threshold at 16 mA (the emulated nominal person recruits from 10 mA at 300 us) and tolerates the
configured ceiling (40 mA): range 16-36 mA."""
SUBJECT = ["session.subject.id=S01", "session.subject.arm=right", "session.subject.operator=op1",
           "session.subject.placement='biceps motor point'"]  # fmt: skip


def test_a_whole_session_calibrates_identifies_finetunes_and_evaluates(protocol, emulator, tmp_path):
    """The operator's whole session, every go-ahead and the threshold marks given by a scripted operator."""
    run_dir = tmp_path / "run"
    csv = trajectory_csv(tmp_path, 3.0)
    args = [*SCRIPTED_OPERATOR, *FESRL, "run", "scenario=real", f"stimulator={protocol}", *emulator.overrides,
            f"hydra.run.dir={run_dir}", *SHORT_SESSION, f"task.trajectory={csv}", "session.go_ahead=stdin",
            "session.threshold.rate_ma_s=5", "session.rest_s=0.5", *SUBJECT]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    stages = [line.split(": ", 1)[1] for line in out.splitlines() if line.startswith("go-ahead given: ")]
    assert stages == ["threshold channel 1", "staircase", "fine-tuning episode 1 of 2", "fine-tuning episode 2 of 2",
                      "test trajectory"], out[-3000:]  # fmt: skip
    assert "rest: " in out and "stimulation budget left" in out
    record = json.loads((run_dir / "session.json").read_text())["record"]
    assert record["subject"]["id"] == "S01" and record["subject"]["arm"] == "right"
    assert record["device"]["name"] == protocol and record["device"]["port"] == emulator.stimulator_path
    (threshold,) = record["thresholds"]
    assert threshold["source"] == "operator" and threshold["motor_threshold_ma"] == 16.0
    assert (threshold["current_min_ma"], threshold["current_max_ma"]) == (16.0, 36.0)
    assert json.loads((run_dir / "thresholds.json").read_text())["channels"] == record["thresholds"]
    for mcap in ("staircase", "finetune_0002", "eval_trajectory"):
        metadata = read_episode(run_dir / "episodes" / f"{mcap}.mcap").metadata
        assert json.loads(metadata["session_subject"])["id"] == "S01", mcap
        assert json.loads(metadata["session_thresholds"]) == record["thresholds"]
        assert json.loads(metadata["session_device"])["port"] == emulator.stimulator_path
    on_currents = [int(line.split()[2]) for line in emulator.lines if line.startswith("stimulation on: ")]
    assert on_currents and max(on_currents) <= 40  # never beyond the configured ceiling
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["session"]["subject"]["id"] == "S01" and metrics["session"]["thresholds"] == record["thresholds"]
    fit = metrics["identification"]
    assert 0.02 <= fit["recruitable_fraction"] <= 1.0 and fit["rmse_deg"] < 10.0
    assert metrics["train"]["phases"] == {"pretrain": 2, "finetune": 2}
    assert [row["episode"] for row in metrics["train"]["history"]] == [0, 1, 2, 3]
    assert metrics["eval"]["trajectory"]["rmse"] < 60.0  # a 2 + 2 episode policy: an arm in range, not tracking
    timing = metrics["eval_timing"]  # its bounds are bench_realtime's; here: the record describes the loop that ran
    assert metrics["timing"]["ticks"] > 0
    assert timing["jitter_p50_ms"] <= timing["jitter_p99_ms"] <= timing["jitter_max_ms"]
    assert json.loads((run_dir / "imu_alignment.json").read_text())["reference_angle_deg"] > 0
    calibration = read_episode(run_dir / "episodes" / "staircase.mcap")
    assert calibration.complete and calibration.current_ma is not None
    assert calibration.current_ma.max() > 0  # the staircase really stimulated, in mA
    on = calibration.current_ma > 0  # what was delivered: the device model's pulses (the default, charge), 0 off
    model = [stimulus_pulses(u, [CurrentRange(16.0, 36.0, 300)], DEVICES[protocol], "charge", 0.02)
             for u in calibration.applied]  # fmt: skip
    assert calibration.current_ma[:, 0].tolist() == [float(p.current_ma[0]) for p in model]
    assert calibration.pulse_width_us is not None
    assert calibration.pulse_width_us[:, 0].tolist() == [float(p.pulse_width_us[0]) for p in model]
    assert set(calibration.pulse_width_us[~on]) <= {0.0}
    assert len(calibration.sensor_time_s) > 0 and calibration.sensor_time_s[-1] > 0  # the IMUs' raw readings
    assert {"upper_qw", "forearm_qw"} <= set(calibration.sensor)
    evaluation = read_episode(run_dir / "episodes" / "eval_trajectory.mcap")
    assert evaluation.complete and len(evaluation.time_s) == 30  # 3 s of 10 Hz actions, each over 5 loop ticks
    assert metrics["eval_timing"]["ticks"] == 5 * 30
    assert emulator.events and emulator.events[-1][0] == "off"  # the session ended with stimulation stopped
    assert (run_dir / "checkpoints" / "latest.pt").is_file() and (run_dir / "checkpoints" / "pretrained.pt").is_file()


@pytest.mark.parametrize("protocol", ["rehastim1"])
def test_a_pid_session_tunes_on_the_fitted_model_then_evaluates_on_the_person(protocol, emulator, tmp_path):
    run_dir = tmp_path / "run"
    tiny_tune = ["controller=pid", "controller.tune.evaluations=4", "controller.tune.episodes_per_evaluation=1",
                 "controller.tune.episode_s=5", "controller.tune.workers=1"]  # fmt: skip
    csv = trajectory_csv(tmp_path, 2.0)
    proc = client(protocol, emulator, "run", run_dir, *SHORT_CALIBRATION, *tiny_tune, f"task.trajectory={csv}")
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err[-2000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["tune"]["evaluations"] >= 4 and metrics["identification"]["evaluations"] >= 12
    assert (run_dir / "pid_gains.yaml").is_file() and metrics["eval"]["trajectory"]["rmse"] < 40.0
    tuned = read_episode(run_dir / "episodes" / "tune_best_0.mcap")  # tuned on the fitted model, in simulation,
    assert tuned.complete  # through the session's device model: RehaStim 1's 2 mA grid on the measured range
    assert set(np.unique(tuned.current_ma)) <= {0.0, *map(float, range(16, 41, 2))}


@pytest.mark.parametrize("protocol", ["rehastim1"])
def test_a_stopped_session_resumes_at_its_first_unfinished_stage(protocol, emulator, tmp_path):
    run_dir = tmp_path / "run"
    csv = trajectory_csv(tmp_path, 2.0)
    session = [*SHORT_SESSION, "scenario.finetune.episodes=3", f"task.trajectory={csv}"]
    proc = client(protocol, emulator, "run", run_dir, *session)
    assert proc.stdout is not None
    for line in proc.stdout:  # stop it during fine-tuning, once one fine-tuning episode is checkpointed
        if line.startswith("finetune episode 2:"):  # episodes count on from the 2 pre-training ones
            break
    deadline = time.monotonic() + 60
    while json.loads((run_dir / "session.json").read_text())["finetune_episodes"] < 1:
        assert time.monotonic() < deadline, "the first fine-tuning episode was never recorded"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err[-2000:]
    assert f"continue with: fesrl run resume={run_dir}" in err.strip().splitlines()[-1]
    stopped = json.loads((run_dir / "session.json").read_text())
    assert stopped["imu_alignment"] and stopped["identification"] and stopped["prepared"]
    assert 1 <= stopped["finetune_episodes"] < 3 and not stopped["evaluated"]
    assert stopped["stimulated_s"] > 0 and stopped["last_stimulation_end"] <= time.time()  # for the resume's budget
    staircase = (run_dir / "episodes" / "staircase.mcap").stat().st_mtime_ns
    resumed = client(protocol, emulator, "run", tmp_path / "again", *session, f"resume={run_dir}")
    out, err = resumed.communicate(timeout=240)
    assert resumed.returncode == 0, err[-2000:]
    for reused in ("thresholds: reused", "IMU alignment: reused", "identification: reused", "training: continues from"):
        assert reused in out, out[-2000:]
    assert "staircase: open-loop" not in out and "pretrain episode" not in out
    assert (run_dir / "episodes" / "staircase.mcap").stat().st_mtime_ns == staircase  # not recorded again
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["train"]["phases"] == {"pretrain": 2, "finetune": 3}
    assert [row["episode"] for row in metrics["train"]["history"]] == [0, 1, 2, 3, 4]
    assert metrics["eval"]["trajectory"]["rmse"] < 60.0  # a 2 + 2 episode policy: an arm in range, not tracking
    finished = json.loads((run_dir / "session.json").read_text())
    assert finished["evaluated"] and finished["stimulated_s"] > stopped["stimulated_s"]  # counted on, not from 0
    again = client(protocol, emulator, "run", tmp_path / "third", *session, f"resume={run_dir}")
    _, err = again.communicate(timeout=60)
    assert again.returncode == 0 and "nothing left to do" in err, err[-2000:]


@pytest.mark.parametrize("protocol", ["rehastim1"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_rehastim1_stop_is_sent_on_sigterm_and_sigint(protocol, emulator, tmp_path, signum):
    proc, run_dir = stimulating_eval(protocol, emulator, tmp_path)
    sent = stop_while_stimulating(emulator, lambda: proc.send_signal(signum))
    stopped = emulator.wait_for("off", sent, timeout_s=5)
    _, err = proc.communicate(timeout=30)
    assert stopped - sent < 0.5
    assert proc.returncode == (143 if signum == signal.SIGTERM else 130), err[-2000:]
    episode = read_episode(run_dir / "episodes" / "eval_trajectory.mcap")
    assert episode.complete and len(episode.time_s) >= 5  # 0.5 s of stimulation: 5 actions at 10 Hz


@pytest.mark.parametrize("protocol", ["rehastim2"])
def test_rehastim2_watchdog_stops_within_1_3_s_after_sigkill(protocol, emulator, tmp_path):
    proc, _ = stimulating_eval(protocol, emulator, tmp_path)
    killed = stop_while_stimulating(emulator, proc.kill)
    proc.wait(timeout=10)
    stopped = emulator.wait_for("off", killed, timeout_s=5)
    assert stopped - killed <= 1.3


def test_closing_the_emulator_ends_the_session_with_one_line_and_a_complete_log(protocol, emulator, tmp_path):
    proc, run_dir = stimulating_eval(protocol, emulator, tmp_path)
    emulator.close()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 3  # the device vanished while stimulating: no stop can be proven (docs/safety.md)
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines[-1].startswith("fesrl: error: ") and "Traceback" not in err, err[-2000:]
    assert "EMERGENCY SWITCH" in lines[-1]
    episode = read_episode(run_dir / "episodes" / "eval_trajectory.mcap")
    assert episode.complete and len(episode.time_s) >= 5


def test_a_simulated_scenario_refuses_a_hardware_stimulator():
    proc = subprocess.run([*FESRL, "eval", "controller=pid", "stimulator=rehastim1"], capture_output=True, text=True)
    assert proc.returncode == 2 and "scenario=real" in proc.stderr and len(proc.stderr.splitlines()) == 1
    proc = subprocess.run([*FESRL, "eval", "controller=pid", "scenario=real", "stimulator=nope"], capture_output=True,
                          text=True)  # fmt: skip
    assert proc.returncode == 2 and "unknown stimulator option 'nope'" in proc.stderr


def test_a_simulated_session_runs_the_same_recipe_on_a_drawn_person_without_devices(tmp_path):
    run_dir = tmp_path / "run"
    csv = trajectory_csv(tmp_path, 3.0)
    args = [*FESRL, "run", "scenario=real", "stimulator=sim", "person=population", "person.seed=1003",
            *SHORT_SESSION, "scenario.identification.max_evaluations=60", f"task.trajectory={csv}",
            f"hydra.run.dir={run_dir}"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "simulated session: population-1003" in proc.stdout
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["train"]["phases"] == {"pretrain": 2, "finetune": 2}
    assert metrics.get("timing") is None  # no real-time loop
    evaluation = read_episode(run_dir / "episodes" / "eval_trajectory.mcap")  # a 2-episode agent: any tracking
    assert len(evaluation.time_s) == 30 and evaluation.applied.max() > 0  # 3 s at 10 Hz, stimulating the person
    fit = metrics["identification"]
    assert fit["rmse_deg"] < fit["initial_rmse_deg"]  # the fitted nominal model replays the drawn person better
    calibration = read_episode(run_dir / "episodes" / "staircase.mcap")  # through the hardware default device model:
    assert calibration.complete  # RehaStim 1, charge, on the person's 10-40 mA at 300 us: levels 0.2, 0.35, 0.3 are
    assert set(np.unique(calibration.current_ma)) == {0.0, 16.0, 20.0, 18.0}  # 16, 20.5 and 19 mA rounded down to
    assert set(np.unique(calibration.pulse_width_us)) == {0.0, 300.0, 307.0, 316.0}  # its 2 mA grid, the width
    model = [stimulus_pulses(u, [CurrentRange(10.0, 40.0, 300)], DEVICES["rehastim1"], "charge", 0.02)
             for u in calibration.applied]  # making up the charge, as the device model says  # fmt: skip
    assert calibration.pulse_width_us[:, 0].tolist() == [float(p.pulse_width_us[0]) for p in model]
    progress = json.loads((run_dir / "session.json").read_text())
    assert progress["identification"] and progress["prepared"] and progress["evaluated"]
    assert not progress["imu_alignment"]  # no IMUs to calibrate


def test_fine_tuning_on_the_persons_episodes_alone_with_its_own_updates(tmp_path):
    """``scenario.finetune.pretraining_episodes_kept=0 updates_per_episode=7``: from the first episode on the person
    the replay holds the person's episodes only (30 steps and their hindsight copies each), and each fine-tuning
    episode adds 7 SAC updates where pre-training added 20."""
    run_dir = tmp_path / "run"
    args = [*FESRL, "run", "scenario=real", "stimulator=sim", "person=population", "person.seed=1003", *SHORT_SESSION,
            "controller.agent.batch_size=16", "scenario.finetune.updates_per_episode=7",
            "scenario.finetune.pretraining_episodes_kept=0", f"task.trajectory={trajectory_csv(tmp_path, 3.0)}",
            f"hydra.run.dir={run_dir}"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    history = json.loads((run_dir / "metrics.json").read_text())["train"]["history"]
    buffer = [row["charts/buffer_transitions"] for row in history]
    updates = np.diff([0.0] + [row["charts/sac_updates"] for row in history]).tolist()
    assert buffer == [80.0, 160.0, 60.0, 120.0]  # 40-step pre-training episodes, then 30-step ones on the person
    assert updates == [20.0, 20.0, 7.0, 7.0]


def test_the_rest_before_the_tests_lets_the_person_recover_after_fine_tuning(tmp_path):
    """``session.rest_before_tests_s``: the same session (no rest between stages) with and without 600 s before the
    tests. Without, the first test starts as tired as the last fine-tuning episode ended; with, fitter, and the
    session up to the tests is the same."""
    first_fitness, finetune_end = {}, {}
    for rest in ("null", "600"):
        run_dir = tmp_path / f"rest_{rest}"
        args = [*FESRL, "run", "scenario=real", "stimulator=sim", "person=population", "person.seed=1001",
                *SHORT_SESSION, f"session.rest_before_tests_s={rest}",
                f"task.trajectory={trajectory_csv(tmp_path, 3.0)}",
                f"hydra.run.dir={run_dir}"]  # fmt: skip
        proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        last_finetune = sorted((run_dir / "episodes").glob("finetune_*.mcap"))[-1]
        finetune_end[rest] = read_episode(last_finetune).fitness[-1]
        first_fitness[rest] = read_episode(run_dir / "episodes" / "eval_trajectory.mcap").fitness[0]
    np.testing.assert_array_equal(finetune_end["null"], finetune_end["600"])
    tired = finetune_end["null"] < 0.99  # the stimulated flexors; the triceps are not
    assert tired.any() and not tired.all()
    np.testing.assert_allclose(first_fitness["null"], finetune_end["null"], atol=0.01)  # no rest (rest_s=0)
    assert np.all(first_fitness["600"][tired] > first_fitness["null"][tired] + 0.02)


def test_the_oracle_pre_trains_on_the_simulated_person_and_is_refused_on_hardware(tmp_path):
    """``controller.train.person=self``: the simulated session's own person, not the fitted nominal model."""
    run_dir = tmp_path / "run"
    args = [*FESRL, "run", "scenario=real", "stimulator=sim", "person=population", "person.seed=1003", *SHORT_SESSION,
            "controller.train.person=self", f"task.trajectory={trajectory_csv(tmp_path, 3.0)}",
            f"hydra.run.dir={run_dir}"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "pre-training on the simulated person population-1003 itself" in proc.stdout
    assert json.loads((run_dir / "metrics.json").read_text())["train"]["phases"] == {"pretrain": 2, "finetune": 2}
    hardware = subprocess.run([*FESRL, "run", "scenario=real", "stimulator=rehastim1", "session.go_ahead=auto",
                               "controller.train.person=self", f"hydra.run.dir={tmp_path / 'hw'}"],
                              capture_output=True, text=True, stdin=subprocess.DEVNULL)  # fmt: skip
    assert hardware.returncode == 2 and len(hardware.stderr.splitlines()) == 1, hardware.stderr
    assert "controller.train.person=self" in hardware.stderr and "volunteer" in hardware.stderr


@pytest.mark.parametrize("protocol", ["rehastim2"])
def test_a_key_on_the_terminal_stops_stimulation(protocol, emulator, tmp_path):
    """The operator presses q on the controlling terminal (a real pty as the client's stdin)."""
    run_dir = tmp_path / "run"
    csv = trajectory_csv(tmp_path, 60.0)
    master, slave = os.openpty()
    started = time.monotonic()
    args = [*FESRL, "eval", "scenario=real", f"stimulator={protocol}", *emulator.overrides, f"hydra.run.dir={run_dir}",
            "controller=pid", f"task.trajectory={csv}", *TOLERANT]  # fmt: skip
    proc = subprocess.Popen(args, stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    os.close(slave)
    try:
        emulator.wait_for("on", started, timeout_s=60)
        time.sleep(0.3)
        pressed = stop_while_stimulating(emulator, lambda: os.write(master, b"q"))
        stopped = emulator.wait_for("off", pressed, timeout_s=5)
        _, err = proc.communicate(timeout=30)
    finally:
        os.close(master)
    assert stopped - pressed < 0.5
    assert proc.returncode == 130 and "stopped by the operator" in err, err[-2000:]
    assert read_episode(run_dir / "episodes" / "eval_trajectory.mcap").complete


def test_identification_through_the_devices_recovers_the_emulated_persons_arm(tmp_path):
    """The nominal person seen only through the RehaStim 2 and the two BNO055s, by a client whose range (14-40 mA)
    is not the person's 10-40 mA reference: the person answers the pulses it gets, and identification replays the
    staircase through the session's device model onto the model's reference, so it finds the person's own curve
    (threshold 0, at 10 mA; fraction 0.3) and not the client's intensities' (one person, one physics)."""
    from hydra import compose, initialize_config_module

    from fesrl.emulator.command import EmulatedPerson, PersonConfig
    from fesrl.envs.identification import replay_rmse
    from fesrl.plants.person import nominal_person
    from fesrl.real_session import real_env, record_staircase_and_identify
    from fesrl.session_devices import hardware_plant

    with EmulatedPerson("rehastim2", PersonConfig(person="nominal")) as emulated:
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose("config", [*emulated.client_overrides().split(), "scenario=real", "stimulator=rehastim2",
                                     "controller=pid", "command=train", *TOLERANT[:1], "session.go_ahead=auto",
                                     "stimulator.current_min_ma=[14.0]", "stimulator.current_max_ma=[40.0]",
                                     "scenario.staircase.levels=[0.3,0.35,0.4,0.45,0.35]",
                                     "scenario.staircase.hold_s=1.5",
                                     "scenario.identification.max_evaluations=120"])  # fmt: skip
        with hardware_plant(cfg, tmp_path) as plant:
            env = real_env(cfg, plant)
            fit = record_staircase_and_identify(cfg, env, tmp_path)
    arm = nominal_person().arm
    assert fit.recruitable_fraction == pytest.approx(arm.reachable_fraction, rel=0.1)
    # The client's lowest pulse, 14 mA, is 0.13 on the person's reference: the threshold at 10 mA (0) is extrapolated
    # from the staircase, and moves by a few hundredths with the real-time readings (0.041 on a loaded machine).
    assert fit.recruitment_threshold == pytest.approx(arm.recruitment.threshold, abs=0.05)
    assert fit.rmse_deg < 2.0
    # The client's intensities taken as the person's (the old inverted range): 0.3 of 14-40 mA is 21 mA, 0.37 on
    # the person's 10-40 mA; the true person misfits them.
    recorded = read_episode(tmp_path / "episodes" / "staircase.mcap")
    angle = recorded.measured["elbow_angle_deg"]
    as_sent = replay_rmse(recorded.applied, angle, env.dt, arm.reachable_fraction, arm.recruitment.threshold)
    assert as_sent > fit.rmse_deg + 2.0
