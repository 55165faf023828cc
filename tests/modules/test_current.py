"""Intensity to current: hand-worked examples, current_range checks, and properties over any float input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fesrl.stim.current import REHASTIM1, REHASTIM2, CurrentRange, DeviceCurrentLimits
from fesrl.stim.limits import SafetyGate, StimulationLimits
from fesrl.stim.pulses import intensity_to_current_ma

FAST = settings(max_examples=200, deadline=None)
DEVICES = [REHASTIM1, REHASTIM2]


def test_device_limits_are_the_references():
    assert (REHASTIM1.max_current_ma, REHASTIM1.current_step_ma) == (126, 2)
    assert (REHASTIM2.max_current_ma, REHASTIM2.current_step_ma) == (130, 1)
    for device in DEVICES:
        assert (device.min_pulse_width_us, device.max_pulse_width_us) == (20, 500)


@pytest.mark.parametrize(
    ("device", "intensity", "expected_ma"),
    [
        (REHASTIM1, 0.0, 0),
        (REHASTIM1, 1e-12, 10),  # just above off: the motor threshold
        (REHASTIM1, 0.5, 24),  # 25 mA rounded down to the 2 mA grid
        (REHASTIM1, 0.7, 30),  # 31 mA -> 30
        (REHASTIM1, 1.0, 40),
        (REHASTIM1, 7.0, 40),
        (REHASTIM2, 0.5, 25),
        (REHASTIM2, 0.7, 31),
        (REHASTIM2, 1.0, 40),
    ],
)
def test_worked_examples(device, intensity, expected_ma):
    current_range = CurrentRange(current_min_ma=10, current_max_ma=40, pulse_width_us=200)
    assert intensity_to_current_ma([intensity], [current_range], device).tolist() == [expected_ma]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1e-9, -5.0])
@pytest.mark.parametrize("device", DEVICES)
def test_non_finite_and_negative_mean_off(device, bad):
    current_range = CurrentRange(10, 40, 200)
    assert intensity_to_current_ma(np.array([bad, 1.0]), [current_range] * 2, device).tolist() == [0, 40]


def test_float_error_does_not_cost_a_step():
    current_range = CurrentRange(current_min_ma=0, current_max_ma=100, pulse_width_us=200)
    assert 0.57 * 100 < 57  # 56.99999999999999 in floats
    assert intensity_to_current_ma([0.57], [current_range], REHASTIM2).tolist() == [57]


def test_fractional_current_range_rounds_down_to_the_grid():
    current_range = CurrentRange(current_min_ma=11.5, current_max_ma=21.9, pulse_width_us=300)
    assert intensity_to_current_ma([1.0, 1e-9], [current_range] * 2, REHASTIM1).tolist() == [20, 10]
    assert intensity_to_current_ma([1.0, 1e-9], [current_range] * 2, REHASTIM2).tolist() == [21, 11]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"current_min_ma": 20, "current_max_ma": 10}, "current_min_ma <= current_max_ma"),
        ({"current_min_ma": -1, "current_max_ma": 10}, "0 <= current_min_ma"),
        ({"current_min_ma": math.nan, "current_max_ma": 10}, "finite"),
        ({"current_max_ma": math.inf}, "finite"),
        ({"pulse_width_us": 200.0}, "integer"),
        ({"pulse_width_us": True}, "integer"),
    ],
)
def test_current_range_rejects_nonsense(kwargs, message):
    fields = {"current_min_ma": 5, "current_max_ma": 30, "pulse_width_us": 200, **kwargs}
    with pytest.raises(ValueError, match=message):
        CurrentRange(**fields)


def test_current_range_checked_against_the_device():
    for_rehastim2_only = CurrentRange(10, 130, 200)
    for_rehastim2_only.check(REHASTIM2)
    with pytest.raises(ValueError, match="above the RehaStim 1 maximum 126"):
        for_rehastim2_only.check(REHASTIM1)
    with pytest.raises(ValueError, match="above the RehaStim 1 maximum"):
        intensity_to_current_ma([0.5], [for_rehastim2_only], REHASTIM1)
    for width in (0, 19, 501):
        assert CurrentRange(10, 20, width).violations(REHASTIM2) == [
            f"pulse_width_us={width} outside the RehaStim 2 range 20..500"
        ]


def test_wrong_number_of_intensities_raises():
    with pytest.raises(ValueError, match="3 intensities for 2 channels"):
        intensity_to_current_ma([0.1, 0.2, 0.3], [CurrentRange(1, 2, 100)] * 2, REHASTIM2)


any_float = st.floats(allow_nan=True, allow_infinity=True)
"""Every float: NaN, +-inf, negative, subnormal, huge."""


@st.composite
def channel_ranges(draw: st.DrawFn) -> tuple[DeviceCurrentLimits, list[CurrentRange]]:
    device = draw(st.sampled_from(DEVICES))
    n = draw(st.integers(1, 8))
    current_ranges = []
    for _ in range(n):
        top = draw(st.floats(0.0, device.max_current_ma))
        bottom = draw(st.floats(0.0, top))
        width = draw(st.integers(device.min_pulse_width_us, device.max_pulse_width_us))
        current_ranges.append(CurrentRange(bottom, top, width))
    return device, current_ranges


@FAST
@given(channel_ranges(), st.data())
def test_never_above_current_range_or_device_whatever_the_input(setup, data):
    device, current_ranges = setup
    values = data.draw(st.lists(any_float, min_size=len(current_ranges), max_size=len(current_ranges)))
    currents = intensity_to_current_ma(np.array(values), current_ranges, device)
    assert currents.dtype == np.int64 and currents.shape == (len(current_ranges),)
    for value, current, cal in zip(values, currents.tolist(), current_ranges, strict=True):
        assert 0 <= current <= cal.current_max_ma
        assert current <= device.max_current_ma
        assert current % device.current_step_ma == 0
        if not (math.isfinite(value) and value > 0):
            assert current == 0
        else:  # on: at least the threshold on the device's grid, at most the exact linear value
            x = min(value, 1.0)
            exact = cal.current_min_ma + x * (cal.current_max_ma - cal.current_min_ma)
            assert current <= exact + 1e-6
            assert current >= math.floor(cal.current_min_ma / device.current_step_ma) * device.current_step_ma


@FAST
@given(channel_ranges(), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_monotone_in_intensity(setup, a, b):
    device, current_ranges = setup
    low, high = sorted((a, b))
    n = len(current_ranges)
    first = intensity_to_current_ma(np.full(n, low), current_ranges, device)
    second = intensity_to_current_ma(np.full(n, high), current_ranges, device)
    assert np.all(first <= second)


@FAST
@given(st.lists(any_float, min_size=2, max_size=2), st.floats(0.05, 1.0))
def test_gate_then_mapping_stays_under_the_configured_ceiling(values, ceiling):
    current_ranges = [CurrentRange(20, 80, 250), CurrentRange(0, 126, 500)]
    gate = SafetyGate(2, StimulationLimits(max_intensity=ceiling))
    currents = intensity_to_current_ma(gate.apply(np.array(values), 0.02), current_ranges, REHASTIM1)
    at_ceiling = intensity_to_current_ma([ceiling, ceiling], current_ranges, REHASTIM1)
    assert np.all(currents <= at_ceiling)
