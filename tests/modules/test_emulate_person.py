"""``fesrl emulate`` serving a person preset (``stimulator.emulator.person``): the same person, the same arm and the
same strength-duration mapping of the delivered pulses as a simulated session's (one person, one physics), whatever
current range the client configured; bad values refused (fesrl/emulator/command.py, fesrl/emulator/person.py)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fesrl.emulator.command import EmulatedArm, EmulatedPerson, PersonConfig
from fesrl.emulator.person import ServedImperfections, delay_samples, pulse_intensity, served_person
from fesrl.emulator.stimulator import ChannelOutput
from fesrl.physiology.strength_duration import StimulusReference, equivalent_intensity
from fesrl.plants.arm import ArmPlant
from fesrl.plants.person import nominal_person, person_from_mapping
from fesrl.plants.sensing import SensingSettings, efficacy_gain
from fesrl.stim.current import REHASTIM1, REHASTIM2, CurrentRange
from fesrl.stim.pulses import intensity_to_current_ma

FESRL = shutil.which("fesrl") or str(Path(sys.executable).with_name("fesrl"))
CURRENT_RANGE = CurrentRange(10.0, 40.0, 300)
STEP_S = PersonConfig().step_s


def output_for(u: float, current_range: CurrentRange = CURRENT_RANGE, device=REHASTIM1) -> ChannelOutput:
    """What the device delivers after the client sent intensity ``u`` (the client's own mapping)."""
    current = int(intensity_to_current_ma([u], [current_range], device)[0])
    return ChannelOutput(1, current, current_range.pulse_width_us, 50.0, 1) if current else ChannelOutput(1)


def staircase(steps: int) -> list[ChannelOutput]:
    """Pulses a client might send (mA, us), each held ``steps // 6`` steps: off, then at the reference width and at
    others (the same charge at 200 and 450 us as at 300 us, and stronger), then off."""
    pulses = [(0, 0), (22, 300), (30, 200), (16, 450), (36, 300), (0, 0)]
    outputs = [ChannelOutput(1, ma, us, 50.0, 1) if ma else ChannelOutput(1) for ma, us in pulses]
    return [outputs[k * len(outputs) // steps] for k in range(steps)]


def equivalent(outputs: list[ChannelOutput], reference: StimulusReference) -> np.ndarray:
    """What the simulation's device path makes of these pulses: ``equivalent_intensity`` (off: 0 mA)."""
    current = np.array([o.current_ma if o.active else 0 for o in outputs], dtype=float)
    width = np.array([o.pulse_width_us for o in outputs], dtype=float)
    return equivalent_intensity(current, width, reference)


def plant_angles(person, drive: np.ndarray) -> np.ndarray:
    """Elbow angles of ``ArmPlant("vertical", person)`` (the simulated session's arm) fed ``drive`` every STEP_S."""
    plant = ArmPlant("vertical", person, random_initial_fitness=1.0)
    plant.reset(np.random.default_rng(0), randomize=False)
    return np.array([plant.apply(np.array([d]), STEP_S).values[0] for d in drive])


def test_nominal_arm_is_the_simulated_arm_fed_the_pulses_equivalent_intensity():
    outputs = staircase(750)
    arm = EmulatedArm(PersonConfig())
    assert arm.config.person == "nominal" and arm.person == nominal_person()
    served = np.array([arm.step(o) for o in outputs])
    drive = np.clip(equivalent(outputs, nominal_person().stimulus), 0, 1)
    np.testing.assert_allclose(served, plant_angles(nominal_person(), drive), rtol=0, atol=1e-9)
    assert served.max() > served[0] + 20  # the staircase moves the arm


def test_drive_is_the_equivalent_intensity_and_the_linear_map_at_the_reference():
    """(a) The drive of a pulse is ``equivalent_intensity`` on the person's reference; at the reference's width it is
    ``(mA - 10) / 30``; off, or below the reference's 10 mA, it is 0 (recruits nothing)."""
    reference = nominal_person().stimulus
    assert (reference.current_min_ma, reference.current_max_ma, reference.pulse_width_us) == (10.0, 40.0, 300.0)
    for ma, us in [(10, 300), (16, 300), (25, 300), (40, 300), (24, 200), (18, 500), (30, 150), (14, 400)]:
        output = ChannelOutput(1, ma, us, 50.0, 1)
        arm = EmulatedArm(PersonConfig())
        arm.step(output)
        expected = float(equivalent_intensity(ma, us, reference))
        assert pulse_intensity(output, reference) == pytest.approx(expected, abs=1e-12)
        assert arm.drive == pytest.approx(min(max(expected, 0.0), 1.0), abs=1e-12)
        if us == 300:
            assert arm.drive == pytest.approx((ma - 10) / 30, abs=1e-12)
    for output in (ChannelOutput(1), ChannelOutput(1, 30, 300, 0.0, 0), ChannelOutput(1, 8, 300, 50.0, 1)):
        arm = EmulatedArm(PersonConfig())
        arm.step(output)
        assert pulse_intensity(output, reference) < 0 and arm.drive == 0.0
    arm = EmulatedArm(PersonConfig())
    arm.step(ChannelOutput(1, 50, 300, 50.0, 1))  # stronger than the reference's intensity 1: saturated
    assert arm.drive == 1.0


def test_at_equal_charge_the_shorter_stronger_pulse_drives_more():
    """(b) Weiss's law: strength ``I * PW / (PW + c)``, so at equal charge the shorter pulse (higher current) is the
    stronger one; a longer pulse needs less current but more charge for the same drive."""
    reference = nominal_person().stimulus
    c = reference.chronaxie_us
    drives = {}
    for ma, us in [(36, 200), (24, 300), (16, 450), (12, 600)]:  # 7.2 uC each
        arm = EmulatedArm(PersonConfig())
        arm.step(ChannelOutput(1, ma, us, 50.0, 1))
        drives[us] = arm.drive
        strength_ma = ma * us / (us + c) * (300 + c) / 300  # mA at 300 us of the same strength
        assert arm.drive == pytest.approx(max((strength_ma - 10) / 30, 0.0), abs=1e-12)
    assert drives[200] > drives[300] > drives[450] > drives[600] > 0.0
    assert drives[300] == pytest.approx((24 - 10) / 30)
    # the same drive as 24 mA at 300 us takes less current at 450 us, but more charge
    ma_450 = 24 * 300 / (300 + c) * (450 + c) / 450
    assert ma_450 < 24 and ma_450 * 450 > 24 * 300
    assert pulse_intensity(ChannelOutput(1, ma_450, 450, 50.0, 1), reference) == pytest.approx(drives[300])


@pytest.mark.parametrize("device", [REHASTIM1, REHASTIM2])
def test_the_clients_current_range_does_not_matter(device):
    """(c) Two clients with different ranges: whatever intensity each meant, the same delivered (mA, us) gives the
    same drive, and a client whose range starts below the person's 10 mA drives nothing there."""
    ranges = [CURRENT_RANGE, CurrentRange(4.0, 30.0, 300), CurrentRange(12.0, 60.0, 300)]
    by_pulse: dict[tuple[int, int], set[float]] = {}
    meant: dict[tuple[int, int], set[float]] = {}
    for current_range in ranges:
        for u in np.linspace(0.05, 1.0, 40):
            output = output_for(u, current_range, device)
            arm = EmulatedArm(PersonConfig())
            arm.step(output)
            key = (output.current_ma, output.pulse_width_us)
            by_pulse.setdefault(key, set()).add(arm.drive)
            meant.setdefault(key, set()).add(round(float(u), 3))
            assert arm.drive == pytest.approx(min(max((output.current_ma - 10) / 30, 0.0), 1.0), abs=1e-12)
    assert all(len(drives) == 1 for drives in by_pulse.values())
    assert any(len(us) > 1 for us in meant.values())  # the same pulse meant different intensities to the clients
    assert by_pulse[(8, 300)] == {0.0}  # 8 mA: intensity 0.15 to the 4-30 mA client, nothing to the person


def test_one_physics_the_emulators_4ms_steps_move_the_arm_as_the_envs_01s_steps():
    """(d) The emulator stepping ``ArmPlant`` every 4 ms and the simulated session stepping it every 0.1 s (in 20 ms
    activation spans) give the same elbow angle under the same pulses."""
    person = nominal_person()
    for ma, us in [(30, 300), (20, 400), (34, 200)]:
        output = ChannelOutput(1, ma, us, 50.0, 1)
        arm = EmulatedArm(PersonConfig())
        per_step = round(0.1 / STEP_S)
        emulated = []
        for k in range(20 * per_step):  # 2 s
            arm.step(output)
            if (k + 1) % per_step == 0:
                emulated.append(arm.true_angle_deg)
        plant = ArmPlant("vertical", nominal_person(), random_initial_fitness=1.0)
        rest = plant.reset(np.random.default_rng(0), randomize=False).values[0]
        u = np.array([float(equivalent_intensity(ma, us, person.stimulus))])
        stepped = [plant.apply(u, 0.1).values[0] for _ in range(20)]
        assert arm.rest_angle_deg == pytest.approx(rest)
        np.testing.assert_allclose(emulated, stepped, rtol=0, atol=0.5)
        assert stepped[-1] > rest + 40  # it moved


def test_population_person_arm_is_its_plant_behind_its_delay_and_efficacy_drift():
    """Person 1000: its plant, fed the pulses' equivalent intensity on its own reference (its drawn chronaxie)
    delayed by its delay_s and scaled by the efficacy after the seconds stimulated so far, within [0, 1]; the angle
    served differs from the plant's by its IMU noise and bias."""
    config = PersonConfig(person="population", person_seed=1000)
    person = served_person("population", 1000)
    sensing = person.sensing
    assert person.name == "population-1000" and sensing.delay_s > 0.02 and sensing.angle_noise_deg > 0.5
    assert abs(sensing.gain_drift_per_min) > 0.005
    assert person.stimulus.chronaxie_us != nominal_person().stimulus.chronaxie_us  # drawn
    outputs = staircase(1500)
    u = equivalent(outputs, person.stimulus)
    arm = EmulatedArm(config)
    served, true = [], []
    for output in outputs:
        served.append(arm.step(output))
        true.append(arm.true_angle_deg)
    lag = round(sensing.delay_s / STEP_S)
    stimulated_before = np.concatenate([[0], np.cumsum([o.active for o in outputs])[:-1]]) * STEP_S
    expected = np.zeros(len(outputs))
    for k in range(lag, len(outputs)):
        expected[k] = u[k - lag] * efficacy_gain(stimulated_before[k], sensing.gain_drift_per_min)
    assert arm.stimulated_s == pytest.approx(sum(o.active for o in outputs) * STEP_S)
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


def test_bad_person_settings_are_refused():
    with pytest.raises(ValueError, match="unknown person preset 'nope'"):
        PersonConfig(person="nope")
    with pytest.raises(ValueError, match="must be a person preset name"):
        PersonConfig(person=None)
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="person_seed"):
            PersonConfig(person="population", person_seed=seed)
    with pytest.raises(TypeError):  # the legacy four-number person is gone
        PersonConfig(threshold_ma=18.0)
    assert PersonConfig(person="population", person_seed=1003).describe() == "population-1003"
    assert PersonConfig().describe() == "nominal"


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
    assert quiet.deliver(-1 / 3, None) == 0.0 and quiet.deliver(1.4, 2.0) == 1.0  # below intensity 0: nothing
    assert served.deliver(-0.5, 3.0) >= 0.0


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
        ("stimulator.emulator.strength=1.5", "'stimulator.emulator.strength': no such key"),  # no four-number person
        ("stimulator.emulator.person=null", "field 'stimulator.emulator.person' is not Optional"),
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
    chronaxie = served_person("population", 1003).stimulus.chronaxie_us
    assert lines[0].startswith("/dev/") and lines[2] == (
        "person population-1003 on channel 1: intensity 0-1 of its curves is 10-40 mA at 300 us, "
        f"chronaxie {chronaxie:.0f} us"
    )
    assert lines[-1] == "emulator closing"


def test_cli_serves_the_nominal_person_by_default_whatever_the_clients_range():
    result = run_emulate("stimulator.current_min_ma=[4.0]", "stimulator.current_max_ma=[30.0]",
                         "stimulator.emulator.duration_s=0.3")  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[2] == (
        "person nominal on channel 1: intensity 0-1 of its curves is 10-40 mA at 300 us, chronaxie 460 us"
    )


def test_population_person_through_the_pty_moves_when_stimulated():
    """End to end: the RehaStim 1 driver over a real pty to a population person; the arm rises and falls."""
    from fesrl.stim.rehastim import make_stimulator

    def wait_until(condition, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "condition not met in time"
            time.sleep(0.02)

    config = PersonConfig(person="population", person_seed=1003)
    client_range = CurrentRange(14.0, 40.0, 300)  # not the person's 10-40 mA: only the pulses count
    with EmulatedPerson("rehastim1", config) as emulated:
        rest = emulated.rest_angle_deg
        assert abs(emulated.angle_deg - rest) < 8  # noise of about 1 deg, no stimulation
        with make_stimulator("rehastim1", port=emulated.stimulator_path, channels=(1,), current_ranges=(client_range,),
                             timeout_s=0.1) as stim:  # fmt: skip
            stim.start()
            assert stim.set_intensity(np.array([0.7])).tolist() == [32]  # 14 + 0.7 * 26 = 32.2, 2 mA grid
            wait_until(lambda: emulated.drive > 0, 5.0)  # after its delay
            assert emulated.drive == pytest.approx((32 - 10) / 30, rel=1e-3)  # 32 mA at 300 us on its 10-40 mA
            wait_until(lambda: emulated.arm.true_angle_deg > rest + 30, 10.0)
            assert emulated.angle_deg > rest + 25
            stim.stop()
            wait_until(lambda: emulated.arm.true_angle_deg < rest + 10, 15.0)
