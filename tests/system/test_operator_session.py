"""The operator's session against the emulators over real ptys: the go-ahead's refusal before any device opens,
``fesrl threshold`` driven by a scripted operator over a pipe, a declined go-ahead, and the IMU calibration check."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hydra import compose, initialize_config_module

from fesrl.emulator.command import EmulatedPerson
from fesrl.plants.hardware import HardwareError
from fesrl.session.console import OperatorConsole
from fesrl.session_devices import hardware_plant

FESRL = [sys.executable, "-m", "fesrl.cli"]
SCRIPTED = [sys.executable, "-m", "fesrl.session.scripted_operator"]


def test_a_non_interactive_run_without_the_opt_out_is_refused_before_any_device_opens(tmp_path):
    port = "/nonexistent/ttyUSB9"
    args = [*FESRL, "run", "scenario=real", "stimulator=rehastim1", f"stimulator.port={port}",
            f"hydra.run.dir={tmp_path / 'run'}"]  # fmt: skip
    proc = subprocess.run(args, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1, proc.stderr
    assert "session.go_ahead=auto" in proc.stderr and "not a terminal" in proc.stderr
    assert port not in proc.stderr and not (tmp_path / "run").exists()  # the port was never even looked at


@pytest.mark.slow
def test_the_threshold_command_with_a_scripted_operator_sets_the_range(tmp_path):
    with EmulatedPerson("rehastim2") as emulated:
        run_dir = tmp_path / "thr"
        args = [*SCRIPTED, "--motor-ma", "15", "--tolerated-ma", "30", "--", *FESRL, "threshold", "scenario=real",
                "stimulator=rehastim2", *emulated.client_overrides().split(), "session.go_ahead=stdin",
                "session.threshold.rate_ma_s=5", f"hydra.run.dir={run_dir}", "session.subject.id=S02"]  # fmt: skip
        proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
        assert emulated.stimulator.output()[0].active is False  # stopped at the end
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "go-ahead given: threshold channel 1" in proc.stdout
    saved = json.loads((run_dir / "thresholds.json").read_text())
    assert saved["subject"] == "S02" and saved["device"]["name"] == "rehastim2"  # whose they are (review #10)
    (channel,) = saved["channels"]
    assert (channel["motor_threshold_ma"], channel["tolerated_ma"]) == (15.0, 30.0)  # RehaStim 2: 1 mA steps
    assert (channel["current_min_ma"], channel["current_max_ma"]) == (15.0, 27.0)  # 30 mA less 10 %
    assert json.loads((run_dir / "session.json").read_text())["record"]["subject"]["id"] == "S02"


@pytest.mark.slow
def test_a_declined_go_ahead_ends_the_session_without_stimulating(tmp_path):
    events: list[str] = []
    with EmulatedPerson("rehastim1", on_event=events.append) as emulated:
        args = [*SCRIPTED, "--decline", "threshold", "--", *FESRL, "run", "scenario=real", "stimulator=rehastim1",
                *emulated.client_overrides().split(), "session.go_ahead=stdin", "scenario.sensor.alignment_samples=5",
                f"hydra.run.dir={tmp_path / 'run'}"]  # fmt: skip
        proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130 and "no go-ahead for threshold channel 1" in proc.stderr, proc.stderr[-2000:]
    assert not [e for e in events if e.startswith("stimulation on")]


def session_config(emulated: EmulatedPerson, *extra: str):
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        return compose("config", [*emulated.client_overrides().split(), "scenario=real", "stimulator=rehastim1",
                                  "command=train", "session.go_ahead=auto", "scenario.sensor.alignment_samples=5",
                                  *extra])  # fmt: skip


@pytest.mark.parametrize("override", [False, True])
def test_an_uncalibrated_imu_is_refused_unless_overridden(tmp_path, override):
    events: list[str] = []
    with EmulatedPerson("rehastim1", on_event=events.append) as emulated:
        emulated.forearm.emulator.calib_stat = 0b11_00_11_11  # the gyroscope uncalibrated
        extra = ["session.imu_calibration=ignore"] if override else []
        cfg = session_config(emulated, *extra)
        if not override:
            with pytest.raises(HardwareError, match=r"IMU not calibrated: forearm gyr=0"):
                with hardware_plant(cfg, tmp_path, console=OperatorConsole("auto")):
                    pass
        else:
            with hardware_plant(cfg, tmp_path, console=OperatorConsole("auto")) as plant:
                assert plant.stimulator.is_stimulating is False
    record = json.loads((tmp_path / "session.json").read_text())["record"]["imu_calibration"]
    assert record["status"]["forearm"]["gyr"] == 0 and record["overridden"] is override
    assert not [e for e in events if e.startswith("stimulation on")]
