"""The safety gate never lets an unsafe stimulation through, whatever it is given."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fesrl.stim.limits import SafetyGate, StimulationLimits, clamp_intensity

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
ANY_REQUEST = st.one_of(
    ANY_FLOAT,
    st.lists(ANY_FLOAT, min_size=0, max_size=5),
    st.text(max_size=3),
    st.none(),
)


@given(request=ANY_REQUEST, ceiling=st.floats(min_value=0.01, max_value=1.0))
def test_gate_output_is_finite_and_within_limits(request: object, ceiling: float) -> None:
    gate = SafetyGate(3, StimulationLimits(max_intensity=ceiling))
    out = gate.apply(request, 0.1)
    assert out.shape == (3,)
    assert np.all(np.isfinite(out))
    assert np.all(out >= 0.0)
    assert np.all(out <= ceiling)


@given(requests=st.lists(st.lists(ANY_FLOAT, min_size=2, max_size=2), min_size=1, max_size=20))
def test_slew_limit_bounds_every_change_except_stops(requests: list[list[float]]) -> None:
    gate = SafetyGate(2, StimulationLimits(max_intensity=(0.8, 0.5), max_slew_per_s=2.0))
    previous = np.zeros(2)
    for request in requests:
        out = gate.apply(request, 0.05)
        assert np.all(out <= np.array([0.8, 0.5]))
        if np.any(out > 0):
            assert np.all(np.abs(out - previous) <= 0.1 + 1e-12)
        previous = out


def test_nan_and_inf_become_zero_not_maximum() -> None:
    out = clamp_intensity([np.nan, np.inf, -np.inf, 2.0, -1.0], np.full(5, 0.9))
    assert out.tolist() == [0.0, 0.0, 0.0, 0.9, 0.0]


def test_stop_is_never_delayed_by_the_slew_limit() -> None:
    gate = SafetyGate(1, StimulationLimits(max_slew_per_s=0.1))
    for _ in range(100):
        gate.apply([1.0], 0.1)
    assert gate.apply([0.0], 0.1).tolist() == [0.0]


@pytest.mark.parametrize("bad", [0.0, 1.5, float("nan"), -0.2])
def test_limits_reject_bad_ceilings(bad: float) -> None:
    with pytest.raises(ValueError, match="max_intensity"):
        StimulationLimits(max_intensity=bad)
