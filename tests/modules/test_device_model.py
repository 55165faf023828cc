"""The device model (``fesrl.stim.pulses``), the strength-duration mapping and the simulated stimulator: worked
examples, and the safety properties over any input for every device and modulation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fesrl.envs.scenarios import make_env
from fesrl.envs.stimulation import SimulatedStimulator
from fesrl.physiology.strength_duration import StimulusReference, equivalent_intensity
from fesrl.stim.current import DEVICES, IDEAL, REHASTIM1, REHASTIM2, CurrentRange
from fesrl.stim.pulses import MODULATIONS, delivered_intensity, stimulus_pulses

RANGE = CurrentRange(10.0, 40.0, 300)
FAST = settings(max_examples=300, deadline=None)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


def levels(device, modulation, current_range=RANGE, n=20001):
    """The distinct non-zero (mA, us) pulses over a fine grid of intensities."""
    grid = np.linspace(0.0, 1.0, n)
    pulses = [stimulus_pulses([u], [current_range], device, modulation, 0.0) for u in grid]
    return {(float(p.current_ma[0]), float(p.pulse_width_us[0])) for p in pulses} - {(0.0, 0.0)}


def test_worked_examples_per_modulation():
    def pulse(u, device, modulation):
        p = stimulus_pulses([u], [RANGE], device, modulation, 0.02)
        return float(p.current_ma[0]), float(p.pulse_width_us[0])

    assert pulse(0.5, REHASTIM1, "current") == (24.0, 300.0)  # 25 mA rounded down to the 2 mA grid
    assert pulse(0.5, REHASTIM2, "current") == (25.0, 300.0)
    assert pulse(0.5, IDEAL, "current") == (25.0, 300.0)
    assert pulse(0.5, REHASTIM1, "pulse_width") == (40.0, 187.0)  # 7.5 uC at 40 mA: 187.5 us, down to 187
    assert pulse(0.5, IDEAL, "pulse_width") == (40.0, 187.5)
    assert pulse(0.5, REHASTIM1, "charge") == (24.0, 312.0)  # 24 mA, and the width makes up the charge
    assert pulse(0.01, REHASTIM1, "charge") == (0.0, 0.0)  # under off_below: off
    assert pulse(1.0, REHASTIM1, "pulse_width") == (40.0, 300.0)


def test_resolution_of_each_modulation():
    # RehaStim 1 over 10-40 mA: 16 currents (15 steps); pulse width at 40 mA over 75-300 us: 226 widths.
    assert len(levels(REHASTIM1, "current")) == 16
    assert len(levels(REHASTIM2, "current")) == 31
    assert len(levels(REHASTIM1, "pulse_width")) == 226
    assert len(levels(REHASTIM1, "charge")) > 226  # both move: finer still


@pytest.mark.parametrize("modulation", MODULATIONS)
@pytest.mark.parametrize("name", list(DEVICES))
@FAST
@given(values=st.lists(any_float, min_size=2, max_size=2), off_below=st.floats(0.0, 0.5))
def test_limits_hold_for_any_input(name, modulation, values, off_below):
    device = DEVICES[name]
    ranges = [RANGE, CurrentRange(4.0, 21.0, 450)]
    pulses = stimulus_pulses(values, ranges, device, modulation, off_below)
    for value, current_range, current, width in zip(values, ranges, pulses.current_ma, pulses.pulse_width_us,
                                                     strict=True):  # fmt: skip
        off = not (math.isfinite(value) and value > 0 and value >= off_below)
        if off:
            assert (current, width) == (0.0, 0.0)
            continue
        assert 0.0 <= current <= current_range.current_max_ma
        assert current * width <= current_range.current_max_ma * current_range.pulse_width_us + 1e-6  # charge
        asked = current_range.current_min_ma + min(value, 1.0) * (current_range.current_max_ma
                                                                 - current_range.current_min_ma)  # fmt: skip
        assert current * width <= asked * current_range.pulse_width_us + 1e-6  # never more than asked
        if current > 0:
            assert device.min_pulse_width_us <= width <= device.max_pulse_width_us
        if device.current_step_ma:
            assert current % device.current_step_ma == 0
        if device.pulse_width_step_us:
            assert width % device.pulse_width_step_us == 0


@pytest.mark.parametrize("modulation", MODULATIONS)
@pytest.mark.parametrize("name", list(DEVICES))
def test_charge_never_falls_as_intensity_rises(name, modulation):
    grid = np.linspace(0.02, 1.0, 2000)
    charges = [float(stimulus_pulses([u], [RANGE], DEVICES[name], modulation, 0.02).charge_uc[0]) for u in grid]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(charges))
    assert charges[-1] == pytest.approx(RANGE.max_charge_uc)


def test_strength_duration_follows_lapicque_and_weiss():
    reference = StimulusReference(10.0, 40.0, 300.0, chronaxie_us=400.0)
    # At the reference width the map is the linear one.
    assert equivalent_intensity(25.0, 300.0, reference) == pytest.approx(0.5)
    assert equivalent_intensity(10.0, 300.0, reference) == pytest.approx(0.0)
    # Lapicque: at the chronaxie the threshold current is twice the rheobase (a very long pulse's threshold).
    rheobase = 7.0
    long_pulse = equivalent_intensity(rheobase, 1e9, reference)
    assert equivalent_intensity(2 * rheobase, 400.0, reference) == pytest.approx(long_pulse, rel=1e-5)
    # At equal charge a shorter, higher pulse is the stronger one (Weiss: the threshold charge grows with width).
    assert equivalent_intensity(40.0, 150.0, reference) > equivalent_intensity(20.0, 300.0, reference)
    assert equivalent_intensity(0.0, 300.0, reference) < 0.0  # off recruits nothing


@FAST
@given(currents=st.lists(st.floats(0.0, 130.0), min_size=1, max_size=6), data=st.data(),
       chronaxie=st.floats(100.0, 900.0))  # fmt: skip
def test_per_channel_strength_duration_equals_the_array_form(currents, data, chronaxie):
    from fesrl.physiology.strength_duration import channel_equivalent_intensities

    widths = data.draw(st.lists(st.floats(0.0, 500.0), min_size=len(currents), max_size=len(currents)))
    reference = StimulusReference(12.0, 36.0, 250.0, chronaxie)
    expected = equivalent_intensity(np.array(currents), np.array(widths), reference)
    assert channel_equivalent_intensities(currents, widths, reference).tolist() == expected.tolist()


def test_the_ideal_device_on_the_reference_is_the_identity():
    reference = StimulusReference()
    ideal = SimulatedStimulator("ideal", "current", [RANGE], reference, 0.02)
    assert ideal.is_identity
    applied = np.array([0.37])
    assert ideal.deliver(applied)[0] is applied
    other = SimulatedStimulator("ideal", "current", [CurrentRange(16.0, 36.0, 300)], reference, 0.02)
    drive, pulses = other.deliver(np.array([0.5]))
    assert pulses is not None and pulses.current_ma.tolist() == [26.0]
    assert drive == pytest.approx([(26.0 - 10.0) / 30.0])  # 26 mA on the person's 10-40 mA reference


def test_the_env_delivers_the_device_models_pulses():
    env = make_env("vertical", device="rehastim1", modulation="charge")
    env.reset(seed=0, options={"trajectory": "ramp"})
    for u in (0.0, 0.33, 0.5, 0.011):
        *_, info = env.step(np.array([u], dtype=np.float32))
        expected = stimulus_pulses([info["stimulation_applied"][0]], [RANGE], REHASTIM1, "charge", 0.02)
        assert info["current_ma"].tolist() == expected.current_ma.tolist()
        assert info["pulse_width_us"].tolist() == expected.pulse_width_us.tolist()
    ideal = make_env("vertical")
    ideal.reset(seed=0)
    assert ideal.step(np.array([0.5]))[4]["current_ma"] is None  # ideal: the plant gets the gate's intensity


def vectorised_pulses(values, ranges, device, modulation, off_below):
    """The device model written with array operations over channels: an independent statement of the module
    docstring's rules, for the per-channel implementation to match exactly."""
    from fesrl.stim.pulses import floor_to_step

    tol = 1e-9
    lo = np.array([c.current_min_ma for c in ranges], dtype=np.float64)
    hi = np.array([c.current_max_ma for c in ranges], dtype=np.float64)
    width = np.array([c.pulse_width_us for c in ranges], dtype=np.float64)
    ceiling = floor_to_step(np.minimum(hi, device.max_current_ma), device.current_step_ma, tolerance=0.0)
    values = np.asarray(values, dtype=np.float64)
    on = np.isfinite(values) & (values > 0.0) & (values >= off_below)
    u = np.where(on, np.minimum(values, 1.0), 0.0)
    asked_current = lo + u * (hi - lo)
    if modulation == "pulse_width":
        current = ceiling
    else:
        current = np.clip(floor_to_step(asked_current, device.current_step_ma), 0.0, ceiling)
    if modulation == "current":
        pulse_width = width
    else:
        asked_charge = asked_current * width
        exact = np.divide(asked_charge, current, out=np.zeros_like(current), where=current > 0)
        pulse_width = np.clip(floor_to_step(exact, device.pulse_width_step_us), device.min_pulse_width_us,
                              device.max_pulse_width_us)  # fmt: skip
        over = pulse_width * current > asked_charge + tol
        current = np.where(over, floor_to_step(asked_charge / pulse_width, device.current_step_ma), current)
    live = on & (current > 0) & (pulse_width > 0)
    return np.where(live, current, 0.0), np.where(live, pulse_width, 0.0)


@pytest.mark.parametrize("modulation", MODULATIONS)
@pytest.mark.parametrize("name", list(DEVICES))
@FAST
@given(values=st.lists(any_float, min_size=3, max_size=3), off_below=st.floats(0.0, 0.5),
       bottom=st.sampled_from([4.0, 10.0, 12.5, 16.0]), top=st.sampled_from([20.0, 36.0, 40.0, 63.3]),
       width=st.sampled_from([100, 250, 300, 500]))  # fmt: skip
def test_the_per_channel_device_model_matches_its_array_statement(name, modulation, values, off_below, bottom, top,
                                                                  width):  # fmt: skip
    device = DEVICES[name]
    ranges = [CurrentRange(bottom, top, width), RANGE, CurrentRange(6.0, 25.0, 400)]
    pulses = stimulus_pulses(values, ranges, device, modulation, off_below)
    current, pulse_width = vectorised_pulses(values, ranges, device, modulation, off_below)
    assert pulses.current_ma.tolist() == current.tolist()
    assert pulses.pulse_width_us.tolist() == pulse_width.tolist()


def test_delivered_intensity_is_what_the_pulses_carry():
    def delivered(u, device, modulation):
        return float(delivered_intensity(stimulus_pulses([u], [RANGE], device, modulation, 0.02), [RANGE])[0])

    for modulation in ("current", "charge"):  # the ideal device delivers what is asked
        assert delivered(0.37, IDEAL, modulation) == pytest.approx(0.37)
    assert delivered(0.37, IDEAL, "pulse_width") == pytest.approx(0.37)
    assert delivered(0.5, REHASTIM1, "current") == pytest.approx((24.0 - 10.0) / 30.0)  # 25 mA down to 24
    assert delivered(0.5, REHASTIM1, "charge") == pytest.approx((24.0 * 312.0 / 300.0 - 10.0) / 30.0)
    assert delivered(0.03, REHASTIM1, "current") == 0.0  # 10.9 mA: the floor, 10 mA
    assert delivered(0.01, REHASTIM1, "charge") == 0.0  # under off_below: off


@pytest.mark.parametrize("modulation", MODULATIONS)
@pytest.mark.parametrize("name", list(DEVICES))
@FAST
@given(value=any_float, off_below=st.floats(0.0, 0.5))
def test_delivered_intensity_never_exceeds_the_ask(name, modulation, value, off_below):
    ranges = [CurrentRange(12.0, 36.0, 300)]
    pulses = stimulus_pulses([value], ranges, DEVICES[name], modulation, off_below)
    got = float(delivered_intensity(pulses, ranges)[0])
    asked = min(value, 1.0) if math.isfinite(value) and value >= off_below and value > 0 else 0.0
    assert 0.0 <= got <= asked + 1e-9  # rounding is always down, off is 0


def test_the_env_reports_the_delivered_intensity():
    env = make_env("vertical", device="rehastim1", modulation="current")
    env.reset(seed=0, options={"trajectory": "ramp"})
    *_, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["stimulation_applied"] == pytest.approx([0.5])
    assert info["stimulation_delivered"] == pytest.approx([(24.0 - 10.0) / 30.0])
    ideal = make_env("vertical")
    ideal.reset(seed=0)
    *_, info = ideal.step(np.array([0.5]))
    assert info["stimulation_delivered"] is info["stimulation_applied"]  # the identity: delivered as applied


def test_a_learner_observes_the_delivered_intensity():
    from fesrl.control.rollout import run_episode

    class Recorder:
        def __init__(self):
            self.observed = []

        def reset(self, obs):
            pass

        def act(self, obs, explore=False):
            return np.array([0.5])

        def observe(self, transition):
            self.observed.append(float(transition.action[0]))

    env = make_env("vertical", device="rehastim1", modulation="current")
    recorder = Recorder()
    result = run_episode(env, recorder, seed=0, options={"trajectory": "ramp"})
    assert result.stimulation[-1] == pytest.approx([0.5])  # the gate's output, as logged
    assert recorder.observed[-1] == pytest.approx((24.0 - 10.0) / 30.0)  # 24 mA delivered


def test_quantisation_moves_the_arm():
    """2 mA steps are coarse: at an intensity between two steps the arm settles lower on RehaStim 1 than on the
    ideal device (the current is rounded down)."""
    angles = {}
    for device in ("ideal", "rehastim1"):
        env = make_env(device=device, scenario="vertical", fatigue=None)
        env.reset(seed=0, options={"trajectory": "ramp"})
        for _ in range(40):
            obs, *_ = env.step(np.array([0.43], dtype=np.float32))  # 22.9 mA: 22 mA on the 2 mA grid
        angles[device] = float(obs[0])
    assert angles["rehastim1"] < angles["ideal"] - 0.5


def test_unknown_device_and_modulation_are_refused():
    with pytest.raises(ValueError, match=r"stimulator\.device='rehastim3'"):
        SimulatedStimulator("rehastim3", "current", [RANGE], StimulusReference(), 0.02)
    with pytest.raises(ValueError, match="modulation='frequency'"):
        stimulus_pulses([0.5], [RANGE], REHASTIM1, "frequency")
