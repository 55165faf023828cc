"""One person, one physics: the real-time emulator over ptys and the simulated session's plant are the same person.

- The same delivered pulses (mA, us), sent by the RehaStim driver to the emulator in real time and applied to the
  simulated session's plant, give the same elbow angle (sensing noise off: the nominal person has none).
- A shortened session of one drawn person on the emulator and as a simulated session, with the same device model
  and range, identifies the same strength and threshold.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fesrl.emulator.command import EmulatedPerson, PersonConfig
from fesrl.physiology.strength_duration import equivalent_intensity
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import nominal_person
from fesrl.stim.current import CurrentRange
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim import make_stimulator

pytestmark = pytest.mark.slow  # real time: 12 s, and two shortened sessions

FESRL = [sys.executable, "-m", "fesrl.cli"]
PERIOD_S = 0.1
"""The sessions' control period (s)."""


def intensities(n: int) -> np.ndarray:
    """A staircase, a ramp and a slow sine: recruitment up and down, as a session's episodes."""
    t = np.arange(n) * PERIOD_S
    steps = np.where(t < 4, 0.3, np.where(t < 6, 0.6, 0.0))
    wave = 0.35 + 0.25 * np.sin(2 * np.pi * t / 3.0)
    return np.where(t < 8, steps, wave)


@pytest.mark.parametrize("modulation", ["current", "pulse_width"])
def test_the_emulator_and_the_simulated_plant_move_the_same_arm(modulation):
    n = 120  # 12 s
    emulated_deg, pulses = [], []
    limits = StimulationLimits(max_slew_per_s=None)
    with EmulatedPerson("rehastim1", PersonConfig(person="nominal")) as emulated:
        with make_stimulator("rehastim1", port=emulated.stimulator_path, channels=(1,),
                             current_ranges=[CurrentRange(10.0, 40.0, 300)], limits=limits,
                             modulation=modulation) as stim:  # fmt: skip
            stim.start()
            start = time.monotonic()
            for k, u in enumerate(intensities(n)):
                stim.set_intensity(np.array([u]))
                pulses.append((float(stim.currents_ma[0]), float(stim.pulse_widths_us[0])))
                time.sleep(max(0.0, start + (k + 1) * PERIOD_S - time.monotonic()))
                emulated_deg.append(emulated.arm.true_angle_deg)
    plant = ArmPlant("vertical", nominal_person(), random_initial_fitness=1.0)
    plant.reset(np.random.default_rng(0), randomize=False)
    reference = nominal_person().stimulus
    simulated_deg = [
        float(plant.apply(np.clip(equivalent_intensity([ma], [us], reference), 0.0, 1.0), PERIOD_S).values[0])
        for ma, us in pulses
    ]
    error = np.asarray(emulated_deg) - np.asarray(simulated_deg)
    assert max(simulated_deg) - min(simulated_deg) > 30.0  # the arm really moved
    assert float(np.sqrt(np.mean(error**2))) < 1.0


IDENTIFY = ["command=train", "controller=pid", "progress=false", "session.go_ahead=auto", "session.rest_s=0",
            "scenario.identification.max_evaluations=150", "controller.tune.evaluations=4",
            "controller.tune.episodes_per_evaluation=1", "controller.tune.episode_s=3", "controller.tune.workers=1",
            "scenario.sensor.max_sample_age_s=0.3", "scenario.sensor.alignment_samples=10"]  # fmt: skip
"""A PID session's training stages (thresholds as configured, the default 29 s staircase, identification, a token
PID tuning); the emulator's angle may lag under load, which this test is not about."""


def identified(run_dir: Path) -> dict[str, float]:
    return json.loads((run_dir / "identification.json").read_text())


def test_one_person_on_the_emulator_and_in_simulation_is_identified_alike(tmp_path):
    person = ["person=population", "person.seed=1003"]
    served = ["stimulator.emulator.person=population", "stimulator.emulator.person_seed=1003"]
    emulator = subprocess.Popen([*FESRL, "emulate", "stimulator=rehastim1", *served], stdout=subprocess.PIPE,
                                text=True)  # fmt: skip
    try:
        assert emulator.stdout is not None
        overrides = next(line.split(" ", 1)[1].split() for line in emulator.stdout if line.startswith("overrides: "))
        on_device = subprocess.run([*FESRL, "train", "scenario=real", "stimulator=rehastim1", *overrides, *IDENTIFY,
                                    f"hydra.run.dir={tmp_path / 'device'}"], capture_output=True, text=True,
                                   timeout=300)  # fmt: skip
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    assert on_device.returncode == 0, on_device.stderr[-2000:]
    simulated = subprocess.run([*FESRL, "train", "scenario=real", "stimulator=sim", *person, *IDENTIFY,
                                f"hydra.run.dir={tmp_path / 'sim'}"], capture_output=True, text=True,
                               timeout=300)  # fmt: skip
    assert simulated.returncode == 0, simulated.stderr[-2000:]
    device, sim = identified(tmp_path / "device"), identified(tmp_path / "sim")
    # Both saw RehaStim 1's 2 mA steps over 10-40 mA at 300 us; each its own noise, delay and drift draws.
    assert device["recruitable_fraction"] == pytest.approx(sim["recruitable_fraction"], rel=0.05)
    assert device["recruitment_threshold"] == pytest.approx(sim["recruitment_threshold"], abs=0.05 * 1.0)
