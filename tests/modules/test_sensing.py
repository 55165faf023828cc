"""A person's sensing and actuation imperfections in the arm env: IMU noise and drift, delay, efficacy drift."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.envs.scenarios import make_env
from fesrl.plants.person import nominal_person
from fesrl.plants.sensing import GAIN_LIMITS, Sensing, SensingSettings, efficacy_gain

HOLD = {"trajectory": [[0.0, 40.0], [6.0, 40.0]]}


def run(sensing: SensingSettings, seed: int = 3, intensity: float = 0.3) -> tuple[np.ndarray, np.ndarray, list]:
    """Observed angles, true angles and the infos of a 6 s constant-intensity vertical episode."""
    person = nominal_person()
    env = make_env("vertical", person=type(person)(**{**person.__dict__, "sensing": sensing}))
    obs, _ = env.reset(seed=seed, options=HOLD)
    observed, true, infos = [], [], []
    for _ in range(60):
        obs, _, _, _, info = env.step(np.array([intensity]))
        observed.append(float(obs[0]))
        true.append(float(np.degrees(env.unwrapped.plant.data.qpos[0])))
        infos.append(info)
    return np.array(observed), np.array(true), infos


def test_the_nominal_person_has_none_and_the_env_is_the_plant() -> None:
    assert not nominal_person().sensing.active
    observed, true, _ = run(SensingSettings())
    assert observed == pytest.approx(true, abs=1e-4)  # float32 observation of the plant's own angle


def test_imu_noise_has_its_rms_and_the_same_seed_gives_the_same_noise() -> None:
    observed, true, _ = run(SensingSettings(angle_noise_deg=1.5))
    assert np.sqrt(np.mean((observed - true) ** 2)) == pytest.approx(1.5, rel=0.3)
    again, _, _ = run(SensingSettings(angle_noise_deg=1.5))
    assert again == pytest.approx(observed)
    other, _, _ = run(SensingSettings(angle_noise_deg=1.5), seed=4)
    assert not np.allclose(other - true, observed - true)


def test_a_delay_shifts_the_muscles_response_by_whole_control_periods() -> None:
    _, _, now = run(SensingSettings())
    _, _, late = run(SensingSettings(delay_s=0.2))
    activation_now = np.array([i["activation"].max() for i in now])
    activation_late = np.array([i["activation"].max() for i in late])
    assert activation_late[:2] == pytest.approx([0.0, 0.0])  # nothing reaches the muscles for 2 periods
    assert activation_late[2:] == pytest.approx(activation_now[:-2])
    assert np.array([i["stimulation_applied"][0] for i in late]) == pytest.approx(0.3)  # the device sent it at once


def test_a_delay_shorter_than_a_period_splits_it_between_the_old_and_the_new_command() -> None:
    sensing = Sensing(SensingSettings(delay_s=0.04), channels=1, dt_s=0.1, resolution_s=0.002)
    sensing.reset()
    first = sensing.deliver(np.array([0.5]))
    assert [x for u, s in first for x in (float(u[0]), s)] == pytest.approx([0.0, 0.04, 0.5, 0.06])
    second = sensing.deliver(np.array([0.2]))
    assert [x for u, s in second for x in (float(u[0]), s)] == pytest.approx([0.5, 0.04, 0.2, 0.06])
    late = Sensing(SensingSettings(delay_s=0.13), channels=1, dt_s=0.1)  # a period and 30 ms
    late.reset()
    assert [s for _, s in late.deliver(np.array([0.5]))] == pytest.approx([0.03, 0.07])
    assert [float(u[0]) for u, _ in late.deliver(np.array([0.7]))] == pytest.approx([0.0, 0.5])


def test_a_fractional_delay_lags_the_response_in_the_env() -> None:
    _, _, now = run(SensingSettings())
    _, _, late = run(SensingSettings(delay_s=0.04))
    activation_now = np.array([i["activation"].max() for i in now])
    activation_late = np.array([i["activation"].max() for i in late])
    assert 0.0 < activation_late[0] < activation_now[0]  # 60 of the first 100 ms stimulated
    assert np.all(activation_late[:5] < activation_now[:5])


def test_the_efficacy_drifts_linearly_within_its_limits() -> None:
    assert efficacy_gain(0.0, 0.02) == 1.0 and efficacy_gain(60.0, 0.02) == pytest.approx(1.02)
    assert efficacy_gain(1e6, 0.02) == GAIN_LIMITS[1] and efficacy_gain(1e6, -0.02) == GAIN_LIMITS[0]
    from fesrl.plants.sensing import DriftClock

    session = DriftClock(stimulated_s=300.0)
    sensing = Sensing(SensingSettings(gain_drift_per_min=-0.1), channels=1, dt_s=0.1, clock=session)
    sensing.reset()  # a session's clock is not the episode's: it carries on
    [(delivered, seconds)] = sensing.deliver(np.array([0.5]))
    assert delivered == pytest.approx([0.25]) and seconds == 0.1  # 5 min stimulated at -10 %/min: half
    assert session.stimulated_s == pytest.approx(300.1)
    sensing.deliver(np.array([0.0]))  # off: the clock stands
    assert session.stimulated_s == pytest.approx(300.1)
    own = Sensing(SensingSettings(gain_drift_per_min=-0.1), channels=1, dt_s=0.1)
    own.reset()
    for _ in range(10):
        own.deliver(np.array([0.5]))
    assert own.clock.stimulated_s == pytest.approx(1.0)
    own.reset()  # an episode's own clock restarts
    assert own.clock.stimulated_s == 0.0


@pytest.mark.parametrize(
    ("values", "message"),
    [({"angle_noise_deg": -1.0}, "angle_noise_deg"), ({"delay_s": -0.01}, "delay_s"),
     ({"delay_s": 0.9}, "delay_s"), ({"gain_drift_per_min": 1.0}, "gain_drift_per_min"),
     ({"bias_drift_deg_per_sqrt_s": 2.0}, "bias_drift")],
)  # fmt: skip
def test_bad_settings_are_refused(values: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SensingSettings(**values)


def velocities(sensing: SensingSettings, seed: int = 3, intensity: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Observed and true elbow velocities (deg/s) of the 6 s constant-intensity episode of ``run``."""
    person = nominal_person()
    env = make_env("vertical", person=type(person)(**{**person.__dict__, "sensing": sensing}))
    env.reset(seed=seed, options=HOLD)
    observed, true = [], []
    for _ in range(60):
        obs, *_ = env.step(np.array([intensity]))
        observed.append(float(obs[1]))
        true.append(float(np.degrees(env.unwrapped.plant.data.qvel[0])))
    return np.array(observed), np.array(true)


def test_the_velocity_is_estimated_from_the_angle_readings_as_on_a_person() -> None:
    from fesrl.plants.sensing import VELOCITY_FILTER_S, filtered_velocity

    # A steady 50 deg/s ramp read every 20 ms: the estimate converges on it; no time passed: unchanged.
    v = 0.0
    for k in range(40):
        v = filtered_velocity(v, 50.0 * 0.02 * k, 50.0 * 0.02 * (k + 1), 0.02)
    assert v == pytest.approx(50.0, rel=1e-6)
    assert filtered_velocity(3.0, 1.0, 2.0, 0.0) == 3.0
    assert VELOCITY_FILTER_S == 0.05
    # Noise-free readings (a delay only): the estimate follows the true velocity, a little late.
    observed, true = velocities(SensingSettings(delay_s=0.01))
    assert np.abs(observed[-20:] - true[-20:]).max() < 2.0  # settled: both near 0
    assert np.corrcoef(observed[:15], true[:15])[0, 1] > 0.9
    # 1 deg of IMU noise read at 50 Hz: the estimate is noisy, as a person's plant's is (its filter, its rate).
    noisy, _ = velocities(SensingSettings(angle_noise_deg=1.0))
    assert 15.0 < float(np.std(noisy[-30:])) < 60.0


def test_read_arm_reads_every_tick_of_the_period() -> None:
    sensing = Sensing(SensingSettings(angle_noise_deg=0.5), channels=1, dt_s=0.1)
    assert sensing.ticks == 5
    sensing.reset()
    rng = np.random.default_rng(0)
    first = sensing.read_arm(np.array([10.0, 0.0]), [], 0.0, rng)
    assert first[1] == 0.0 and abs(first[0] - 10.0) < 3.0
    draws = np.random.default_rng(0)
    draws.standard_normal()  # the first reading's
    readings = [(0.02 * k, 10.0 + 2.0 * k) for k in range(1, 5)]
    after = sensing.read_arm(np.array([20.0, 100.0]), readings, 0.1, rng)
    expected_last = 20.0 + 0.5 * [draws.standard_normal() for _ in range(5)][-1]
    assert after[0] == pytest.approx(expected_last)  # the last tick's reading: the true 20 deg plus its noise
    assert after[1] != 100.0  # the plant's own velocity is not what is observed
