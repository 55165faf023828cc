"""Every way a hardware episode's loop stops updating, on both RehaStims over real ptys: the emulator's output is
0 mA within ``deadman_s`` plus a tick (a hung ``act``, a stalled log, a blocked main thread), or at once and before
the episode's log is closed (``act`` or a step callback raising). Also: one gate (the first tick after ``start``
delivers what the env's gate computed; the logged ``applied`` is what was delivered) and an unconfirmed stop through
the CLI (exit code 3)."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fesrl.control.rollout import run_episode
from fesrl.emulator.stimulator import PtyDeviceServer, ScienceMode1Device, ScienceMode2Device
from fesrl.envs.fes_env import FesEnv
from fesrl.envs.scenarios import scenario_defaults
from fesrl.envs.tasks import arm_task
from fesrl.logging.mcap_read import read_episode
from fesrl.plants.hardware import AngleSample, HardwareError, HardwarePlant
from fesrl.runner import episodes
from fesrl.stim.current import CurrentRange
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim import Stimulator, make_stimulator
from fesrl.stim.stimulator import STOP_ATTEMPTS, SUPERVISOR_PERIOD_S
from fesrl.termination import EXIT_STOP_UNCONFIRMED

DEVICES = {"rehastim1": ScienceMode1Device, "rehastim2": ScienceMode2Device}
DEADMAN_S = 0.3
LOOP_S = 0.02
MARGIN_S = 0.25
"""On top of deadman_s + one supervisor tick + the stop's round trip: this shared 2-core machine's scheduling."""
LIMITS = StimulationLimits(max_intensity=0.8, max_slew_per_s=2.0)
RANGE = CurrentRange(10, 40, 300)


class FreshAngle:
    """An angle source whose newest sample is always fresh (the stimulator is under test here, not the IMU)."""

    timeouts = 0

    def latest(self) -> AngleSample:
        return AngleSample(20.0, time.monotonic())

    def reader_stats(self) -> dict[str, float]:
        return {}

    def reset_stats(self) -> None:
        pass

    def close(self) -> None:
        pass


class Scripted:
    """A controller: ``level`` every step; at step ``at`` it does ``what`` (hang for ``hang_s``, or raise)."""

    def __init__(self, level: float = 0.5, at: int | None = None, what: str = "hang", hang_s: float = 1.0) -> None:
        self.level, self.at, self.what, self.hang_s = level, at, what, hang_s
        self.steps = 0
        self.hung_at: float | None = None

    def reset(self, obs: np.ndarray) -> None:
        self.steps = 0

    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        self.steps += 1
        if self.steps == self.at:
            self.hung_at = time.monotonic()
            if self.what == "raise":
                raise RuntimeError("the policy failed")
            time.sleep(self.hang_s)
        return np.array([self.level])

    def observe(self, transition: object) -> None:
        pass


@pytest.fixture(params=sorted(DEVICES))
def kind(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def server(kind: str) -> Iterator[PtyDeviceServer]:
    with PtyDeviceServer(DEVICES[kind]()) as server:
        yield server


@pytest.fixture
def stim(kind: str, server: PtyDeviceServer) -> Iterator[Stimulator]:
    driver = make_stimulator(kind, port=server.device_path, channels=(1,), current_ranges=[RANGE],
                             timeout_s=DEADMAN_S / (1 + STOP_ATTEMPTS), limits=LIMITS, deadman_s=DEADMAN_S)  # fmt: skip
    yield driver
    driver.close()


def hardware_env(stim: Stimulator, episode_s: float = 1.0) -> FesEnv:
    plant = HardwarePlant(stim, FreshAngle(), LOOP_S, max_sample_age_s=0.5)
    defaults = scenario_defaults("vertical")
    return FesEnv(plant, arm_task("vertical"), defaults.training_targets, control_period_s=0.1, episode_s=episode_s,
                  limits=LIMITS, observation_bounds=defaults.observation_bounds)  # fmt: skip


def output_ma(server: PtyDeviceServer) -> int:
    return server.output()[0].current_ma


UPDATES = ("ChannelListUpdate", "StartChannelListMode")


def stop_latency_s(server: PtyDeviceServer) -> float:
    """From the device's last update to the first stop after it (s, on the emulator's own receive times)."""
    history = list(server.device.history)
    last = max(i for i, (_, m) in enumerate(history) if type(m).__name__ in UPDATES)
    stop_at = next(t for t, m in history[last + 1:] if type(m).__name__ in ("Stop", "StopChannelListMode"))
    return stop_at - history[last][0]


@pytest.mark.parametrize("where", ["act", "log"])
def test_a_hung_act_or_a_stalled_log_is_stopped_by_the_dead_man(stim, server, where):
    env = hardware_env(stim)
    controller = Scripted(at=4 if where == "act" else None)
    seen: list[int] = []

    def on_step(reward: float, info: dict) -> None:
        if where == "log" and len(seen) == 3:
            time.sleep(1.0)  # an MCAP flush that stalls
        seen.append(output_ma(server))

    with pytest.raises(HardwareError, match=r"dead-man stopped stimulation \(acknowledged\)"):
        run_episode(env, controller, on_step=on_step)
    assert max(seen) > 0  # it did stimulate before the stall
    assert output_ma(server) == 0
    assert stop_latency_s(server) < DEADMAN_S + SUPERVISOR_PERIOD_S + MARGIN_S
    assert stop_latency_s(server) > DEADMAN_S - 0.01  # the dead-man's stop, not an earlier one


@pytest.mark.parametrize("where", ["act", "step callback"])
def test_an_exception_between_ticks_stops_at_once_before_the_log_is_closed(stim, server, where, tmp_path, monkeypatch):
    env = hardware_env(stim)
    controller = Scripted(at=4 if where == "act" else None, what="raise")
    output_at_close: list[int] = []
    original_exit = episodes.EpisodeWriter.__exit__

    def exit_recording(self, *exc: object) -> None:
        output_at_close.append(output_ma(server))
        original_exit(self, *exc)

    monkeypatch.setattr(episodes.EpisodeWriter, "__exit__", exit_recording)
    steps = 0
    original_logger = episodes.StepLogger.__call__

    def failing_logger(self, reward: float, info: dict) -> None:
        nonlocal steps
        steps += 1
        if where == "step callback" and steps == 4:
            raise OSError("disk full")
        original_logger(self, reward, info)

    monkeypatch.setattr(episodes.StepLogger, "__call__", failing_logger)
    path = tmp_path / "episode.mcap"
    with pytest.raises((RuntimeError, OSError)):
        episodes.logged_episode(env, controller, path, {"scenario": "real"})
    assert output_at_close == [0]  # the stop came before the log was closed
    assert stop_latency_s(server) < DEADMAN_S - 0.1  # at once, not the dead-man
    assert read_episode(path).complete


def test_the_first_tick_after_start_delivers_what_the_gate_computed_and_the_log_says_so(stim, server, tmp_path):
    env = hardware_env(stim, episode_s=0.5)
    path = tmp_path / "one_gate.mcap"
    result = episodes.logged_episode(env, Scripted(level=0.7), path, {"scenario": "real"})
    gate_steps = np.minimum(0.2 * np.arange(1, 6), 0.7)  # 2/s x 0.1 s per step, ceiling 0.8, request 0.7
    np.testing.assert_allclose(result.stimulation[:, 0], gate_steps)  # what the agent learns from = the gate's
    episode = read_episode(path)
    np.testing.assert_allclose(episode.applied[:, 0], gate_steps)
    expected_ma = np.floor(10 + 30 * gate_steps + 1e-9) // stim.device.current_step_ma * stim.device.current_step_ma
    np.testing.assert_array_equal(episode.current_ma[:, 0], expected_ma)  # the first tick after start() included
    sent = [m for _, m in server.device.history if type(m).__name__ in UPDATES]
    first_nonzero = next(m.pulses[0].current_ma for m in sent if m.pulses[0].current_ma > 0)
    assert first_nonzero == expected_ma[0]


@pytest.mark.slow
def test_an_unacknowledged_stop_through_the_cli_exits_3_and_names_the_emergency_switch(tmp_path):
    from tests.system.test_real_session import TOLERANT, Emulator, client, trajectory_csv

    for protocol in ("rehastim1", "rehastim2"):
        run_dir = tmp_path / protocol
        run_dir.mkdir()
        emulator = Emulator(protocol)
        try:
            started = time.monotonic()
            proc = client(protocol, emulator, "eval", run_dir / "run", "controller=pid", "session.go_ahead=auto",
                          f"task.trajectory={trajectory_csv(run_dir, 60.0)}", *TOLERANT)  # fmt: skip
            emulator.wait_for("on", started, timeout_s=60)
            emulator.process.send_signal(signal.SIGUSR1)  # replies lost from now on: no stop can be acknowledged
            _, err = proc.communicate(timeout=60)
        finally:
            emulator.close()
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == EXIT_STOP_UNCONFIRMED, err[-2000:]
        assert "EMERGENCY SWITCH" in lines[-1] and "Traceback" not in err, err[-2000:]
        assert not any("stimulation stopped" in line for line in lines), err[-2000:]


ANY = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 0.01, 0.02, 0.5, 1.0, 1e300]))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(requests=st.lists(st.tuples(ANY, st.one_of(st.none(), st.floats(-1.0, 2.0))), min_size=1, max_size=15))
def test_the_driver_never_sends_above_its_limits_whatever_it_is_given(stim, server, requests) -> None:
    """Property: for any intensities and any declared ``dt_s``, what the device receives stays under the ceiling's
    current, the charge ceiling, off under ``off_below``, and within the slew limit of what was delivered before."""
    ceiling_ma = 10 + 0.8 * 30
    stim.start()
    previous = 0.0
    for value, dt_s in requests:
        sent = stim.set_intensity(np.array([value]), dt_s)
        delivered = float(stim.intensity[0])
        assert 0 <= sent[0] <= ceiling_ma and output_ma(server) == sent[0]
        assert sent[0] * 300 / 1000 <= 30.0
        assert delivered == 0.0 or delivered >= LIMITS.off_below
        window = 0.0 if dt_s is None or not dt_s > 0 else dt_s  # None: the wall clock since the last update
        if dt_s is not None and delivered > 0:
            rise = max(2.0 * window, LIMITS.off_below) if previous == 0.0 else 2.0 * window
            assert delivered - previous <= rise + 1e-9 and previous - delivered <= 2.0 * window + 1e-9
        previous = delivered
    stim.stop()
