"""The hardware plant's loop logic and its stop-on-every-failure rule (devices as small in-process doubles; the
same plant runs against real ptys in tests/system/test_real_session.py)."""

from __future__ import annotations

import gc
import threading
import weakref

import numpy as np
import pytest

from fesrl.plants.hardware import (
    AngleSample,
    HardwareError,
    HardwarePlant,
    OperatorStop,
    StaleSensorError,
    UnconfirmedStop,
    grace_s,
)
from fesrl.plants.realtime import FixedRateClock


class Clock:
    def __init__(self) -> None:
        self.t = 0.0
        self.stall_s = 0.0
        """Added to the next sleep once: the whole host paused."""

    def now(self) -> float:
        self.t += 1e-6
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s + self.stall_s
        self.stall_s = 0.0


class Stimulator:
    def __init__(self, fail: bool = False) -> None:
        self.sent: list[np.ndarray] = []
        self.stops = 0
        self.starts = 0
        self.fail = fail
        self.is_stimulating = False

    def start(self) -> None:
        self.starts += 1
        self.is_stimulating = True

    @property
    def intensity(self) -> np.ndarray:
        return self.sent[-1] if self.sent and self.is_stimulating else np.zeros(1)

    @property
    def pulse_widths_us(self) -> np.ndarray:
        return np.where(self.intensity > 0, 300, 0)

    @property
    def delivered_intensity(self) -> np.ndarray:
        return self.intensity

    def set_intensity(self, intensity: np.ndarray, dt_s: float | None = None) -> np.ndarray:
        if self.fail:
            raise OSError("port vanished\nsecond line")
        self.sent.append(np.asarray(intensity))
        return 10.0 + 40.0 * np.asarray(intensity)

    def stop(self) -> None:
        self.stops += 1
        self.is_stimulating = False

    def close(self) -> None:
        self.stop()


class Angles:
    """Angle rising 10 deg/s, stamped with the plant clock's time (or frozen)."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.failing = False
        """``latest`` raises as a reader that stopped on an error does."""
        self.frozen: AngleSample | None = None
        self.frozen_reads = -1
        """How many more reads return ``frozen`` (-1: all of them)."""
        self.timeouts = 0

    def latest(self) -> AngleSample | None:
        if self.failing:
            raise OSError("background reader stopped: port lost\nsecond line")
        if self.frozen is not None and self.frozen_reads != 0:
            self.frozen_reads -= 1 if self.frozen_reads > 0 else 0
            return self.frozen
        t = self.clock.t
        return AngleSample(30.0 + 10.0 * t, t, {"q_w": 1.0})

    def reader_stats(self) -> dict[str, float]:
        return {"angle_gap_max_ms": 12.0}

    def reset_stats(self) -> None:
        pass

    def close(self) -> None:
        pass


_OPEN: list[HardwarePlant] = []


@pytest.fixture(autouse=True)
def close_plants():
    """Every plant a test made is closed after it, as ``session_plant`` does: the collector is not left held."""
    yield
    while _OPEN:
        _OPEN.pop().close()


def make_plant(stimulator: Stimulator | None = None):
    clock = Clock()
    angles = Angles(clock)
    stim = stimulator or Stimulator()
    plant = HardwarePlant(
        stim, angles, 0.02, max_sample_age_s=0.1, clock=FixedRateClock(0.02, now=clock.now, sleep=clock.sleep)
    )
    _OPEN.append(plant)
    return plant, stim, angles, clock


class Cycle:
    """An object in a reference cycle: only the cyclic collector frees it."""

    def __init__(self) -> None:
        self.me = self


def test_automatic_collection_is_off_from_reset_to_stop_and_the_garbage_is_collected_at_reset():
    assert gc.isenabled()
    plant, _, _, _ = make_plant()
    garbage = Cycle()
    alive = weakref.ref(garbage)
    del garbage
    plant.reset(np.random.default_rng(0), randomize=False)
    assert alive() is None  # collected before the episode, with stimulation off
    assert not gc.isenabled() and gc.get_freeze_count() > 0
    plant.apply(np.array([0.3]), 0.1)
    assert not gc.isenabled()
    plant.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0


@pytest.mark.parametrize("ending", ["close", "stale", "operator"])
def test_every_way_an_episode_ends_turns_collection_back_on(ending: str):
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    assert not gc.isenabled()
    if ending == "close":
        plant.close()
    elif ending == "stale":
        angles.frozen = AngleSample(50.0, clock.t, {})
        with pytest.raises(StaleSensorError):
            plant.apply(np.array([0.3]), 0.2)
    else:
        plant.stop_event.set()
        with pytest.raises(OperatorStop):
            plant.apply(np.array([0.3]), 0.02)
    assert gc.isenabled() and gc.get_freeze_count() == 0 and not stim.is_stimulating


def test_a_collection_during_an_episode_is_counted_and_a_caller_s_disabled_collector_stays_off():
    plant, _, _, _ = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    assert plant.sensing_stats()["gc_collections"] == 0
    gc.collect()  # library code may still collect explicitly
    stats = plant.sensing_stats()
    assert stats["gc_collections"] == 1 and stats["gc_pause_max_ms"] > 0
    plant.stop()
    gc.disable()
    try:
        plant.reset(np.random.default_rng(0), randomize=False)
        plant.stop()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_apply_sends_then_measures_at_the_next_tick():
    plant, stim, _, _ = make_plant()
    first = plant.reset(np.random.default_rng(0), randomize=True)
    assert stim.stops == 1  # reset starts from no stimulation
    assert first.values[0] == pytest.approx(30.0, abs=0.01)
    for _ in range(50):
        m = plant.apply(np.array([0.5]), 0.02)
    assert plant.current_ma == pytest.approx([30.0])
    assert stim.starts == 1  # started once, on the first step after reset
    assert m.time_s == pytest.approx(1.0)
    assert m.values[0] == pytest.approx(40.0, abs=0.01)
    assert m.values[1] == pytest.approx(10.0, rel=0.02)  # filtered derivative of a 10 deg/s ramp
    assert np.isnan(m.fitness).all()


def test_stale_angle_stops_stimulation_and_raises():
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    angles.frozen = AngleSample(50.0, clock.t, {})
    for _ in range(4):
        plant.apply(np.array([0.3]), 0.02)  # 80 ms old: still fresh
    stops = stim.stops
    with pytest.raises(StaleSensorError, match="old"):
        for _ in range(3):
            plant.apply(np.array([0.3]), 0.02)
    assert stim.stops > stops
    assert plant.current_ma == pytest.approx([0.0])


def test_a_failing_stimulator_is_stopped_and_reported_in_one_line():
    plant, stim, _, _ = make_plant(Stimulator(fail=True))
    plant.reset(np.random.default_rng(0), randomize=False)
    with pytest.raises(HardwareError) as info:
        plant.apply(np.array([0.3]), 0.02)
    assert "\n" not in str(info.value) and "port vanished" in str(info.value)
    assert stim.stops >= 2


def test_operator_stop_is_honoured_at_the_next_tick():
    event = threading.Event()
    plant, stim, _, _ = make_plant()
    plant.stop_event = event
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    event.set()
    with pytest.raises(OperatorStop):
        plant.apply(np.array([0.3]), 0.02)
    assert len(stim.sent) == 1


def test_a_control_period_that_is_not_whole_ticks_is_refused():
    plant, stim, _, _ = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    for period in (0.03, 0.01, 0.0):
        with pytest.raises(HardwareError, match="whole number"):
            plant.apply(np.array([0.3]), period)
    assert not stim.sent


def test_a_10_hz_action_is_held_over_five_50_hz_ticks_each_sent_and_measured():
    plant, stim, _, _ = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    for _ in range(10):
        m = plant.apply(np.array([0.4]), 0.1)
    assert len(stim.sent) == 50 and all(sent == pytest.approx([0.4]) for sent in stim.sent)
    assert m.time_s == pytest.approx(1.0) and m.values[0] == pytest.approx(40.0, abs=0.01)
    assert plant.timing().ticks == 50


def test_a_stale_angle_stops_stimulation_mid_hold():
    """The safety checks run at every 50 Hz tick, not once per 10 Hz action."""
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.1)
    angles.frozen = AngleSample(50.0, clock.t, {})
    sent = len(stim.sent)
    with pytest.raises(StaleSensorError, match=r"old .*woke 0 ms late, 0 sensor read\(s\) timed out"):
        plant.apply(np.array([0.3]), 0.2)  # ten ticks; the reading is stale after five
    assert len(stim.sent) - sent == 6 and plant.current_ma == pytest.approx([0.0])
    assert plant.sensing_stats()["angle_age_max_ms"] == pytest.approx(100.0, abs=0.1)  # the last accepted one


def test_after_a_host_stall_the_reader_gets_a_grace_to_deliver_a_new_angle():
    """The whole host paused 95 ms (the loop and the reader with it): the newest angle is stale when the late tick
    looks, but the reader's next reading arrives within the grace, so stimulation goes on."""
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    angles.frozen, angles.frozen_reads = AngleSample(50.0, clock.t, {}), 1  # from before the stall
    clock.stall_s = 0.095
    m = plant.apply(np.array([0.3]), 0.02)
    assert stim.is_stimulating and m.values[0] < 40.0  # the fresh reading (30 deg + 10 deg/s), not the frozen 50
    assert plant.timing().max_ms >= 90.0  # the tick did wake that late


def test_the_grace_grows_with_the_host_pause_up_to_a_bound():
    assert grace_s(0.0) == pytest.approx(0.02) and grace_s(0.15) == pytest.approx(0.17)
    assert grace_s(5.0) == pytest.approx(0.22)  # a dead sensor still stops within 0.22 s of a paused tick


def test_after_a_long_host_pause_the_reader_gets_as_long_to_catch_up():
    """The far end of the sensor link (here: the emulator's process) was paused too and answers late; 30 ms of
    polling the stale angle is more than the fixed 20 ms, less than 20 ms + the 150 ms pause."""
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    angles.frozen, angles.frozen_reads = AngleSample(50.0, clock.t, {}), 16  # each poll of the wait is 2 ms
    clock.stall_s = 0.15
    plant.apply(np.array([0.3]), 0.02)
    assert stim.is_stimulating and plant.sensing_stats()["angle_grace_uses"] == 1


def test_after_a_host_stall_a_dead_sensor_still_stops_stimulation():
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    angles.frozen = AngleSample(50.0, clock.t, {})
    clock.stall_s = 0.095
    with pytest.raises(StaleSensorError, match=r"woke 95 ms late"):
        plant.apply(np.array([0.3]), 0.02)
    assert not stim.is_stimulating and plant.current_ma == pytest.approx([0.0])


def test_a_reader_that_fails_during_the_grace_stops_stimulation_first():
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    plant.apply(np.array([0.3]), 0.02)
    angles.frozen, angles.frozen_reads = AngleSample(50.0, clock.t, {}), 1
    calls = 0
    stale_then_failing = angles.latest

    def latest() -> AngleSample | None:
        nonlocal calls
        calls += 1
        angles.failing = calls > 1  # the stale sample first, then the reader has died
        return stale_then_failing()

    angles.latest = latest  # type: ignore[method-assign]
    clock.stall_s = 0.095
    with pytest.raises(HardwareError, match="port lost") as info:
        plant.apply(np.array([0.3]), 0.02)
    assert "\n" not in str(info.value) and not stim.is_stimulating and plant.current_ma == pytest.approx([0.0])


def test_a_dead_reader_at_reset_is_a_one_line_hardware_error():
    plant, stim, angles, _ = make_plant()
    angles.failing = True
    with pytest.raises(HardwareError, match=r"angle sensor: background reader stopped: port lost$"):
        plant.reset(np.random.default_rng(0), randomize=False)
    assert not stim.is_stimulating


def test_without_a_late_tick_a_stale_angle_stops_at_once():
    plant, stim, angles, clock = make_plant()
    plant.reset(np.random.default_rng(0), randomize=False)
    angles.frozen, angles.frozen_reads = AngleSample(50.0, clock.t - 0.2, {}), 1  # the next read would be fresh
    with pytest.raises(StaleSensorError, match=r"woke 0 ms late"):
        plant.apply(np.array([0.3]), 0.02)
    assert not stim.is_stimulating


def test_an_operator_stop_mid_hold_ends_it_at_the_next_tick():
    event = threading.Event()
    plant, stim, _, _ = make_plant()
    plant.stop_event = event
    plant.reset(np.random.default_rng(0), randomize=False)
    send = stim.set_intensity

    def send_then_stop(intensity: np.ndarray, dt_s: float | None = None) -> np.ndarray:
        if len(stim.sent) == 2:
            event.set()
        return send(intensity, dt_s)

    stim.set_intensity = send_then_stop  # type: ignore[method-assign]
    with pytest.raises(OperatorStop):
        plant.apply(np.array([0.3]), 0.1)
    assert len(stim.sent) == 3 and not stim.is_stimulating


class FailingStop(Stimulator):
    """A driver whose stop raises a plain error (not flagged ``stop_unconfirmed``); ``confirmed``: what it reports."""

    def __init__(self, confirmed: bool) -> None:
        super().__init__()
        self.stop_confirmed = confirmed

    def stop(self) -> None:
        super().stop()
        raise OSError("write failed")

    def close(self) -> None:
        Stimulator.stop(self)


def test_a_failed_stop_is_swallowed_only_when_the_driver_reports_the_device_stopped():
    plant, _, _, _ = make_plant(FailingStop(confirmed=False))
    with pytest.raises(UnconfirmedStop, match=r"write failed.*EMERGENCY SWITCH"):  # was swallowed: "off"
        plant.stop()
    plant, _, _, _ = make_plant(FailingStop(confirmed=True))  # e.g. a port lost after an acknowledged stop
    plant.stop()
    assert plant.current_ma.tolist() == [0.0]
