"""The safety gate never lets an unsafe stimulation through, whatever it is given."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fesrl.stim.limits import OFF_BELOW, SafetyGate, StimulationLimits, clamp_intensity

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
ANY_REQUEST = st.one_of(
    ANY_FLOAT,
    st.lists(ANY_FLOAT, min_size=0, max_size=5),
    st.text(max_size=3),
    st.none(),
)


@given(request=ANY_REQUEST, ceiling=st.floats(min_value=0.03, max_value=1.0))
def test_gate_output_is_finite_and_within_limits(request: object, ceiling: float) -> None:
    gate = SafetyGate(3, StimulationLimits(max_intensity=ceiling))
    out = gate.apply(request, 0.1)
    assert out.shape == (3,)
    assert np.all(np.isfinite(out))
    assert np.all(out >= 0.0)
    assert np.all(out <= ceiling)
    assert np.all((out == 0.0) | (out >= OFF_BELOW))  # off means off: nothing between 0 and off_below


def test_off_below_is_zero_and_at_off_below_is_on() -> None:
    gate = SafetyGate(3)
    assert gate.apply([1e-6, OFF_BELOW * 0.999, OFF_BELOW], 0.1).tolist() == [0.0, 0.0, OFF_BELOW]
    assert SafetyGate(1, StimulationLimits(off_below=0.0)).apply([1e-6], 0.1).tolist() == [1e-6]


def test_a_slow_slew_can_still_switch_a_channel_on() -> None:
    gate = SafetyGate(1, StimulationLimits(max_slew_per_s=0.05))  # 0.005 per 0.1 s step: under off_below
    assert gate.apply([0.5], 0.1).tolist() == [OFF_BELOW]  # switching on: to off_below, the motor threshold
    assert gate.apply([0.5], 0.1)[0] == pytest.approx(OFF_BELOW + 0.005)


def test_per_channel_slew_rates() -> None:
    gate = SafetyGate(2, StimulationLimits(max_slew_per_s=(1.0, 2.0)))
    assert gate.apply([1.0, 1.0], 0.1).tolist() == pytest.approx([0.1, 0.2])
    with pytest.raises(ValueError, match="max_slew_per_s"):
        StimulationLimits(max_slew_per_s=(1.0, -1.0))
    with pytest.raises(ValueError, match="off_below"):
        StimulationLimits(max_intensity=0.01)


@given(requests=st.lists(st.lists(ANY_FLOAT, min_size=2, max_size=2), min_size=1, max_size=20))
def test_slew_limit_bounds_every_change_except_stops(requests: list[list[float]]) -> None:
    gate = SafetyGate(2, StimulationLimits(max_intensity=(0.8, 0.5), max_slew_per_s=2.0))
    previous = np.zeros(2)
    for request in requests:
        out = gate.apply(request, 0.05)
        assert np.all(out <= np.array([0.8, 0.5]))
        if np.any(out > 0):  # a channel may always fall to off (a stop); every other change is bounded
            assert np.all((out == 0.0) | (np.abs(out - previous) <= 0.1 + 1e-12))
        previous = out


def test_nan_and_inf_become_zero_not_maximum() -> None:
    out = clamp_intensity([np.nan, np.inf, -np.inf, 2.0, -1.0], np.full(5, 0.9))
    assert out.tolist() == [0.0, 0.0, 0.0, 0.9, 0.0]


def test_one_channel_switched_off_goes_off_at_once_while_another_stays_on() -> None:
    gate = SafetyGate(2, StimulationLimits(max_slew_per_s=0.1))  # 0.01 per 0.1 s step
    for _ in range(100):
        gate.apply([1.0, 1.0], 0.1)
    assert gate.apply([0.0, 1.0], 0.1).tolist() == [0.0, 1.0]  # was [0.99, 1.0]: a stop delayed by the slew
    assert gate.apply([0.01, 1.0], 0.1).tolist() == [0.0, 1.0]  # under off_below: off too


def test_stop_is_never_delayed_by_the_slew_limit() -> None:
    gate = SafetyGate(1, StimulationLimits(max_slew_per_s=0.1))
    for _ in range(100):
        gate.apply([1.0], 0.1)
    assert gate.apply([0.0], 0.1).tolist() == [0.0]


@pytest.mark.parametrize("bad", [0.0, 1.5, float("nan"), -0.2])
def test_limits_reject_bad_ceilings(bad: float) -> None:
    with pytest.raises(ValueError, match="max_intensity"):
        StimulationLimits(max_intensity=bad)


# --- non-numeric input of any kind: zero on every channel, never an exception -----------------------------------
NON_NUMERIC_DTYPES = st.sampled_from(
    ["U5", "S5", "O", "M8[D]", "M8[ns]", "m8[s]", "m8[ns]", "c8", "c16", "?", "V8", [("a", "f8"), ("b", "i4")]]
)
NUMERIC_DTYPES = st.sampled_from(["i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f2", "f4", "f8", "g"])


def _nonzero_array(dtype: object, shape: tuple[int, ...]) -> np.ndarray:
    """An array of ``dtype`` that is 'non-zero' under any reading: raw bytes all 1, or the float 0.5 (object)."""
    flat = np.zeros(int(np.prod(shape)), dtype=dtype)
    if flat.dtype.kind == "O":
        flat[:] = 0.5
    else:
        flat.view(np.uint8)[:] = 1
    return flat.reshape(shape)


@given(dtype=NON_NUMERIC_DTYPES, shape=st.sampled_from([(), (1,), (3,), (1, 3), (3, 1), (2,), (5,)]))
def test_an_array_of_any_non_numeric_dtype_gives_zero(dtype: object, shape: tuple[int, ...]) -> None:
    array = _nonzero_array(dtype, shape)
    assert clamp_intensity(array, np.full(3, 0.9)).tolist() == [0.0, 0.0, 0.0]
    gate = SafetyGate(3)
    assert gate.apply(array, 0.1).tolist() == [0.0, 0.0, 0.0]


def test_the_issues_examples_give_zero() -> None:
    ceilings = np.full(2, 1.0)
    for bad in [np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"), np.array([1, 2], dtype="m8[s]"),
                "0.5", b"0.5", np.array([0.1, 0.2], dtype=object), [0.1, "0.2"], np.array(["0.5", "0.5"]),
                [True, 0.5], np.array([True, True]), True, 1 + 0j, np.array([0.5 + 0j, 0.5]), None, {"a": 0.5},
                memoryview(b"\x01\x01"), bytearray(b"\x01\x01"), 2**100, [[0.5], [0.5, 0.5]], object()]:  # fmt: skip
        assert clamp_intensity(bad, ceilings).tolist() == [0.0, 0.0], repr(bad)


class Hostile:
    """An object whose array conversion raises something no caller would expect."""

    def __array__(self, *args: object, **kwargs: object) -> np.ndarray:
        raise ZeroDivisionError("hostile")

    def __len__(self) -> int:
        raise RuntimeError("hostile")


PYTHON_OBJECTS = st.recursive(
    st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.binary(max_size=4), st.complex_numbers(),
              st.just(object()), st.just(Hostile()), st.dates(), st.integers(min_value=2**64), ANY_FLOAT),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.tuples(inner, inner), st.dictionaries(st.text(), inner),
                            st.sets(st.integers(0, 3))),
    max_leaves=8,
)  # fmt: skip


def _is_number(value: object) -> bool:
    return type(value) is float or (type(value) is int and abs(value) < 2**63)


@given(request=PYTHON_OBJECTS)
def test_any_python_object_gives_finite_output_and_zero_unless_made_of_numbers(request: object) -> None:
    out = SafetyGate(3, StimulationLimits(max_intensity=0.7)).apply(request, 0.1)
    assert out.shape == (3,) and np.all(np.isfinite(out)) and np.all((out >= 0) & (out <= 0.7))
    made_of_numbers = _is_number(request) or (
        isinstance(request, (list, tuple)) and len(request) in (1, 3) and all(_is_number(v) for v in request)
    )
    if not made_of_numbers:
        assert out.tolist() == [0.0, 0.0, 0.0], repr(request)


@given(dtype=NUMERIC_DTYPES, values=st.lists(st.floats(-2, 2), min_size=3, max_size=3))
def test_every_numeric_dtype_is_read_as_its_value(dtype: str, values: list[float]) -> None:
    array = np.asarray(values).astype(dtype)
    expected = np.clip(array.astype(np.float64), 0.0, 0.9)
    np.testing.assert_array_equal(clamp_intensity(array, np.full(3, 0.9)), expected)


@given(dtype=st.one_of(NON_NUMERIC_DTYPES, NUMERIC_DTYPES), shape=st.sampled_from([(0,), (2,), (4,), (2, 2), (3, 3)]))
def test_a_wrong_shape_gives_zero_whatever_the_dtype(dtype: object, shape: tuple[int, ...]) -> None:
    assert clamp_intensity(_nonzero_array(dtype, shape), np.full(3, 0.9)).tolist() == [0.0, 0.0, 0.0]


def test_a_single_value_and_a_column_are_broadcast_or_flattened() -> None:
    ceilings = np.full(3, 0.9)
    assert clamp_intensity(0.5, ceilings).tolist() == [0.5, 0.5, 0.5]
    assert clamp_intensity(np.float32(2.0), ceilings).tolist() == [0.9, 0.9, 0.9]
    assert clamp_intensity(np.array([[0.1], [0.2], [0.3]]), ceilings).tolist() == [0.1, 0.2, 0.3]
    assert clamp_intensity((1, 0, 2), ceilings).tolist() == [0.9, 0.0, 0.9]


ENV_ACTIONS = st.one_of(
    PYTHON_OBJECTS,
    st.builds(_nonzero_array, NON_NUMERIC_DTYPES, st.sampled_from([(), (2,), (3,)])),
)


@pytest.fixture(scope="module")
def vertical_env() -> object:
    from fesrl.envs.scenarios import make_env

    env = make_env("vertical")
    yield env
    env.close()


@given(action=ENV_ACTIONS)
def test_env_step_with_a_non_numeric_action_stimulates_nothing_and_does_not_raise(vertical_env, action) -> None:
    env = vertical_env
    env.reset(seed=0)
    assert len(env.channel_names) == 1  # the vertical arm: a single number is a valid action
    _, reward, _, _, info = env.step(action)
    made_of_numbers = _is_number(action) or (
        isinstance(action, (list, tuple)) and len(action) == 1 and all(_is_number(v) for v in action)
    )
    assert np.isfinite(reward)
    if not made_of_numbers:
        assert info["stimulation_applied"].tolist() == [0.0] * len(env.channel_names), repr(action)
        assert np.all(np.isnan(info["stimulation_requested"]))
