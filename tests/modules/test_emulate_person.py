"""``fesrl emulate`` serving a preset person (``stimulator.emulator.person``): the same person and arm as a simulated
session's, the client's current mapping inverted, the legacy person unchanged, bad values refused
(fesrl/emulator/command.py, fesrl/emulator/person.py)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fesrl.emulator.command import EmulatedArm, EmulatedPerson, PersonConfig
from fesrl.emulator.person import (
    ServedImperfections,
    delay_samples,
    intensity_from_output,
    served_person,
)
from fesrl.emulator.stimulator import ChannelOutput
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import nominal_person, person_from_mapping
from fesrl.plants.sensing import SensingSettings, efficacy_gain
from fesrl.stim.current import REHASTIM1, REHASTIM2, CurrentRange, intensity_to_current_ma

FESRL = shutil.which("fesrl") or str(Path(sys.executable).with_name("fesrl"))
CURRENT_RANGE = CurrentRange(10.0, 40.0, 300)
STEP_S = PersonConfig().step_s


def output_for(u: float, current_range: CurrentRange = CURRENT_RANGE, device=REHASTIM1) -> ChannelOutput:
    """What the device delivers after the client sent intensity ``u`` (the client's own mapping)."""
    current = int(intensity_to_current_ma([u], [current_range], device)[0])
    return ChannelOutput(1, current, current_range.pulse_width_us, 50.0, 1) if current else ChannelOutput(1)


def intensities(steps: int) -> np.ndarray:
    """A staircase of intensities on RehaStim 1's 2 mA grid over 10..40 mA (so they survive the mapping exactly)."""
    levels = np.array([0.0, 12, 20, 8, 26, 0]) / 30  # (current - 10 mA) / 30 mA, even currents
    return levels[np.arange(steps) * len(levels) // steps]


def plant_angles(person, drive: np.ndarray) -> np.ndarray:
    """Elbow angles of ``ArmPlant("vertical", person)`` (the simulated session's arm) fed ``drive`` every STEP_S."""
    plant = ArmPlant("vertical", person, random_initial_fitness=1.0)
    plant.reset(np.random.default_rng(0), randomize=False)
    return np.array([plant.apply(np.array([d]), STEP_S).values[0] for d in drive])


def test_nominal_preset_arm_is_the_simulated_arm_fed_the_clients_intensity():
    u = intensities(750)
    arm = EmulatedArm(PersonConfig(person="nominal"), CURRENT_RANGE)
    served = np.array([arm.step(output_for(x)) for x in u])
    np.testing.assert_allclose(served, plant_angles(nominal_person(), u), rtol=0, atol=1e-9)
    assert served.max() > served[0] + 20  # the staircase moves the arm


def test_population_person_arm_is_its_plant_behind_its_delay_and_efficacy_drift():
    """Person 1000: its plant, fed u delayed by its delay_s and scaled by the efficacy since the
    first stimulation-on; the angle served differs from the plant's by its IMU noise and bias."""
    config = PersonConfig(person="population", person_seed=1000)
    person = served_person("population", 1000)
    sensing = person.sensing
    assert person.name == "population-1000" and sensing.delay_s > 0.02 and sensing.angle_noise_deg > 0.5
    assert abs(sensing.gain_drift_per_min) > 0.005
    u = intensities(1500)
    arm = EmulatedArm(config, CURRENT_RANGE)
    served, true = [], []
    for x in u:
        served.append(arm.step(output_for(x)))
        true.append(arm.true_angle_deg)
    lag = round(sensing.delay_s / STEP_S)
    first_on = int(np.argmax(u > 0))
    expected = np.zeros_like(u)
    for k in range(lag, len(u)):
        expected[k] = u[k - lag] * efficacy_gain((k - first_on) * STEP_S, sensing.gain_drift_per_min)
    np.testing.assert_allclose(true, plant_angles(person, np.clip(expected, 0, 1)), rtol=0, atol=1e-9)
    noise = np.array(served) - np.array(true)
    assert 0.7 * sensing.angle_noise_deg < noise.std() < 1.3 * sensing.angle_noise_deg


def test_emulated_person_is_the_simulated_sessions_person():
    """``person=population person.seed=K`` composed as ``scenario=real stimulator=sim`` builds its volunteer."""
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    for preset, seed in (("population", 1003), ("population", 1007), ("nominal", 1000)):
        overrides = ["scenario=real", "stimulator=sim", f"person={preset}"]
        overrides += [f"person.seed={seed}"] if preset == "population" else []
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose("config", overrides)
        session_person = person_from_mapping(OmegaConf.to_container(cfg.person, resolve=True))
        assert PersonConfig(person=preset, person_seed=seed).served() == session_person
    assert served_person("population", 1003) != served_person("population", 1004)


@pytest.mark.parametrize("device", [REHASTIM1, REHASTIM2])
@pytest.mark.parametrize("current_range", [CURRENT_RANGE, CurrentRange(8.0, 31.0, 200)])
def test_intensity_from_output_inverts_the_clients_current_mapping(device, current_range):
    span = current_range.current_max_ma - current_range.current_min_ma
    resolution = device.current_step_ma / span
    for u in np.linspace(0.0, 1.0, 301):
        back = intensity_from_output(output_for(u, current_range, device), current_range)
        assert 0.0 <= back <= 1.0 and 0.0 <= u - back < resolution + 1e-12
    for k in range(0, int(span) + 1, device.current_step_ma):  # every current on the grid comes back exactly
        back = intensity_from_output(output_for(k / span, current_range, device), current_range)
        assert back == pytest.approx(k / span, abs=1e-12)
    # The same charge at another pulse width is the same intensity; inactive output is 0.
    double = ChannelOutput(1, 12, 2 * CURRENT_RANGE.pulse_width_us, 50.0, 1)
    assert intensity_from_output(double, CURRENT_RANGE) == pytest.approx((24 - 10) / 30)
    assert intensity_from_output(ChannelOutput(1, 30, 300, 0.0, 0), CURRENT_RANGE) == 0.0
    assert intensity_from_output(ChannelOutput(1, 6, 20, 50.0, 1), CurrentRange(6, 6, 20)) == 1.0  # one current


LEGACY_GOLDEN = {  # angles every 0.5 s of the schedule below, from person_plant + recruitment_drive before presets
    PersonConfig(): [5.494263, 76.242326, 96.752067, 97.870393, 103.284127, 104.011084, 41.204744, 4.325593],
    PersonConfig(strength=1.5, threshold_ma=18.0, fatigue_rate=3.0): [
        5.494263, 100.306926, 104.975807, 104.559291, 110.021494, 110.561314, 57.823448, 3.848658],
}  # fmt: skip


def legacy_schedule(k: int) -> ChannelOutput:
    t = k * STEP_S
    if 0.5 <= t < 2.0:
        return ChannelOutput(1, 30, 300, 50.0, 1)
    if 2.0 <= t < 3.0:
        return ChannelOutput(1, 26, 400, 40.0, 1)  # charge-scaled to the 300 us reference
    return ChannelOutput(1)


@pytest.mark.parametrize("config", list(LEGACY_GOLDEN))
def test_person_null_keeps_the_legacy_emulated_arm(config):
    arm = EmulatedArm(config)
    assert arm.person is None and arm.imperfections is None
    assert arm.rest_angle_deg == pytest.approx(5.49446274936676, abs=1e-6)
    angles = [arm.step(legacy_schedule(k)) for k in range(1000)]
    np.testing.assert_allclose(angles[124::125], LEGACY_GOLDEN[config], atol=2e-6)


def test_bad_person_settings_are_refused():
    with pytest.raises(ValueError, match="conflicts with strength, fatigue_rate"):
        PersonConfig(person="population", strength=1.5, fatigue_rate=2.0)
    with pytest.raises(ValueError, match="conflicts with threshold_ma"):
        PersonConfig(person="nominal", threshold_ma=18.0)
    with pytest.raises(ValueError, match="unknown person preset 'nope'"):
        PersonConfig(person="nope")
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="person_seed"):
            PersonConfig(person="population", person_seed=seed)
    assert PersonConfig(person="population", person_seed=1003).describe() == "population-1003"


def test_imperfections_delay_gain_and_reproducible_noise():
    settings = SensingSettings(angle_noise_deg=1.0, bias_drift_deg_per_sqrt_s=0.05, delay_s=0.1,
                               gain_drift_per_min=0.2)  # fmt: skip
    assert delay_samples(0.1, STEP_S) == 25 and delay_samples(0.2, 0.02) == 10
    served = ServedImperfections(settings, STEP_S, seed=3)
    out = [served.deliver(0.5 if k >= 10 else 0.0, None if k < 10 else (k - 10) * STEP_S) for k in range(200)]
    assert out[:35] == [0.0] * 35 and out[35] == pytest.approx(0.5 * efficacy_gain(25 * STEP_S, 0.2))
    assert out[199] == pytest.approx(0.5 * (1 + 0.2 * 189 * STEP_S / 60))
    a = [ServedImperfections(settings, STEP_S, seed=3).sense(40.0) for _ in range(2)]
    b = ServedImperfections(settings, STEP_S, seed=4).sense(40.0)
    assert a[0] == a[1] != b and a[0] != 40.0
    quiet = ServedImperfections(SensingSettings(), STEP_S, seed=3)
    assert quiet.sense(40.0) == 40.0 and quiet.deliver(0.3, 5.0) == 0.3


def run_emulate(*overrides: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([FESRL, "emulate", "stimulator=rehastim1", *overrides], capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


@pytest.mark.parametrize(
    ("override", "says"),
    [
        ("stimulator.emulator.person=nope", "unknown person preset 'nope'"),
        ("stimulator.emulator.person_seed=-3", "person_seed=-3 must be an integer >= 0"),
        ("stimulator.emulator.person_seed=1.5", "person_seed=1.5: Value '1.5' of type 'float' could not be converted"),
        ("stimulator.emulator.person_seed=abc", "person_seed=abc: Value 'abc' of type 'str' could not be converted"),
        ("stimulator.emulator.strength=1.5", "conflicts with strength"),
    ],
)
@pytest.mark.slow
def test_cli_refuses_bad_person_values_in_one_line(override, says):
    extra = [] if "person=" in override else ["stimulator.emulator.person=population"]
    result = run_emulate(override, *extra)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and says in result.stderr and "Traceback" not in result.stderr
    assert result.stdout == ""


def test_cli_serves_and_names_a_population_person():
    result = run_emulate("stimulator.emulator.person=population", "stimulator.emulator.person_seed=1003",
                         "stimulator.emulator.duration_s=0.3")  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("/dev/") and lines[2].startswith("person population-1003 on channel 1: ")
    assert "10-40 mA at 300 us" in lines[2] and lines[-1] == "emulator closing"


def test_population_person_through_the_pty_moves_when_stimulated():
    """End to end: the RehaStim 1 driver over a real pty to a population person; the arm rises and falls."""
    from fesrl.stim.rehastim import make_stimulator

    def wait_until(condition, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "condition not met in time"
            time.sleep(0.02)

    config = PersonConfig(person="population", person_seed=1003)
    with EmulatedPerson("rehastim1", config, current_range=CURRENT_RANGE) as emulated:
        rest = emulated.rest_angle_deg
        assert abs(emulated.angle_deg - rest) < 8  # noise of about 1 deg, no stimulation
        with make_stimulator("rehastim1", port=emulated.stimulator_path, channels=(1,), current_ranges=(CURRENT_RANGE,),
                             timeout_s=0.1) as stim:  # fmt: skip
            stim.start()
            assert stim.set_intensity(np.array([0.7])).tolist() == [30]  # 10 + 0.7 * 30 = 31, 2 mA grid
            wait_until(lambda: emulated.drive > 0, 5.0)  # after its 0.2 s delay
            assert emulated.drive == pytest.approx(20 / 30, rel=1e-3)  # the intensity 30 mA stands for
            wait_until(lambda: emulated.arm.true_angle_deg > rest + 30, 10.0)
            assert emulated.angle_deg > rest + 25
            stim.stop()
            wait_until(lambda: emulated.arm.true_angle_deg < rest + 10, 15.0)
