"""PID maths by hand, the scenario channel mappings, and the saved-file round trip (``fesrl.control.pid``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fesrl.control.base import Controller
from fesrl.control.pid import (
    PidConfig,
    PidController,
    PidFileError,
    PidGains,
    PidState,
    pid_step,
)
from fesrl.control.pid_output import CyclingPattern, split_signed

WIDE = PidConfig(output_min=-100.0, output_max=100.0, derivative_filter_s=0.0)
DT_S = 0.1


def run(errors, measurements, gains, config=WIDE, dt_s=DT_S):
    state, outputs = PidState(), []
    for e, y in zip(errors, measurements, strict=True):
        u, state = pid_step(state, e, y, dt_s, gains, config)
        outputs.append(u)
    return outputs, state


def test_proportional_term():
    (u,), _ = run([3.0], [10.0], PidGains(kp=2.0, ki=0.0, kd=0.0))
    assert u == pytest.approx(6.0)


def test_integral_term_accumulates_error_times_dt():
    outputs, state = run([2.0] * 3, [0.0] * 3, PidGains(kp=0.0, ki=0.5, kd=0.0))
    assert state.integral == pytest.approx(0.6)  # 3 steps x 2 deg x 0.1 s
    assert outputs == pytest.approx([0.1, 0.2, 0.3])


def test_derivative_acts_on_raw_measurement_without_filter():
    outputs, _ = run([0.0, 0.0], [0.0, 1.0], PidGains(kp=0.0, ki=0.0, kd=1.0))
    assert outputs[0] == 0.0  # the filter starts at the first measurement: no derivative yet
    assert outputs[1] == pytest.approx(-10.0)  # measurement rises 1 deg in 0.1 s: dy/dt = 10, u = -kd * dy/dt


def test_derivative_filter_is_first_order_lowpass():
    config = PidConfig(output_min=-100.0, output_max=100.0, derivative_filter_s=0.1)  # alpha = 0.1 / 0.2 = 0.5
    outputs, state = run([0.0, 0.0, 0.0], [0.0, 1.0, 1.0], PidGains(kp=0.0, ki=0.0, kd=1.0), config)
    assert state.filtered_measurement == pytest.approx(0.75)  # 0 -> 0.5 -> 0.75
    assert outputs[1] == pytest.approx(-5.0)  # (0.5 - 0) / 0.1
    assert outputs[2] == pytest.approx(-2.5)  # (0.75 - 0.5) / 0.1


def test_target_step_gives_no_derivative_kick():
    # The target jumps by 50 while the measurement stays put: the error jumps, the derivative term must not.
    outputs, _ = run([0.0, 50.0, 50.0], [20.0, 20.0, 20.0], PidGains(kp=0.0, ki=0.0, kd=10.0))
    assert outputs == [0.0, 0.0, 0.0]


def test_output_is_clamped():
    config = PidConfig(output_min=0.0, output_max=1.0, derivative_filter_s=0.0)
    (high,), _ = run([100.0], [0.0], PidGains(kp=1.0, ki=0.0, kd=0.0), config)
    (low,), _ = run([-100.0], [0.0], PidGains(kp=1.0, ki=0.0, kd=0.0), config)
    assert (high, low) == (1.0, 0.0)


def test_anti_windup_freezes_integrator_while_saturated_and_unwinds_at_once():
    config = PidConfig(output_min=0.0, output_max=1.0, derivative_filter_s=0.0)
    gains = PidGains(kp=0.0, ki=1.0, kd=0.0)
    outputs, state = run([10.0] * 100, [0.0] * 100, gains, config)  # 10 s of 10 deg error, saturated
    assert outputs[-1] == 1.0
    assert state.integral == pytest.approx(1.0)  # reached ki * integral = 1 after one step, then frozen (not 100)
    u, state = pid_step(state, -1.0, 0.0, DT_S, gains, config)  # the error reverses
    assert u == pytest.approx(0.9)  # leaves saturation on the very first step
    assert state.integral == pytest.approx(0.9)


def test_anti_windup_at_lower_limit_and_integration_allowed_when_it_helps():
    config = PidConfig(output_min=0.0, output_max=1.0, derivative_filter_s=0.0)
    # Target below what zero stimulation gives (the vertical arm's 20 deg): the integral must not go negative.
    _, state = run([-10.0] * 50, [30.0] * 50, PidGains(kp=0.0, ki=1.0, kd=0.0), config)
    assert state.integral == 0.0
    # Saturated high by the P term but with a negative error: integrating pulls the output back, so it integrates.
    state = PidState(integral=0.5, filtered_measurement=0.0)
    _, new = pid_step(state, -1.0, 0.0, DT_S, PidGains(kp=0.0, ki=1.0, kd=0.0), PidConfig(bias=2.0))
    assert new.integral == pytest.approx(0.4)


def test_bias_is_added_before_the_clamp():
    (u,), _ = run([0.0], [0.0], PidGains(0.0, 0.0, 0.0), PidConfig(bias=0.3))
    assert u == pytest.approx(0.3)


def test_invalid_gains_and_config_raise():
    with pytest.raises(ValueError, match="kp"):
        PidGains(kp=-1.0, ki=0.0, kd=0.0)
    with pytest.raises(ValueError, match="output_min"):
        PidConfig(output_min=1.0, output_max=0.0)
    with pytest.raises(ValueError, match="dt_s"):
        pid_step(PidState(), 0.0, 0.0, 0.0, PidGains(0.0, 0.0, 0.0), PidConfig())
    with pytest.raises(ValueError, match="unknown scenario"):
        PidController("rowing")


# --- scenario controllers ----------------------------------------------------------------------------------------
def test_controllers_implement_the_protocol():
    for scenario in ("vertical", "horizontal"):
        assert isinstance(PidController(scenario), Controller)
    assert isinstance(PidController("cycling", output_map=CyclingPattern(0.025, lambda a, c: np.ones(6))), Controller)


def test_vertical_maps_error_to_one_unipolar_channel():
    controller = PidController("vertical", PidGains(kp=0.01, ki=0.0, kd=0.0))
    controller.reset(np.array([40.0, 0.0, 40.0]))
    action = controller.act(np.array([40.0, 0.0, 60.0]))  # 20 deg below target
    assert action.dtype == np.float32 and action.shape == (1,)
    assert action[0] == pytest.approx(0.2)
    assert controller.act(np.array([80.0, 0.0, 60.0]))[0] == 0.0  # above target: no stimulation, never negative


def test_horizontal_splits_the_signed_output_between_biceps_and_triceps():
    assert split_signed(0.3) == pytest.approx([0.3, 0.0])
    assert split_signed(-0.4) == pytest.approx([0.0, 0.4])
    controller = PidController("horizontal", PidGains(kp=0.01, ki=0.0, kd=0.0))
    assert controller.config.output_min == -1.0
    controller.reset(np.array([50.0, 0.0, 50.0]))
    assert controller.act(np.array([50.0, 0.0, 80.0])) == pytest.approx([0.3, 0.0])  # flex: biceps
    assert controller.act(np.array([50.0, 0.0, 20.0])) == pytest.approx([0.0, 0.3])  # extend: triceps
    assert controller.act(np.array([50.0, 0.0, 500.0])) == pytest.approx([1.0, 0.0])  # clamped to [-1, 1]


def test_cycling_multiplies_the_cadence_pid_by_the_pattern_at_the_lookahead_angle():
    calls = []

    def pattern(crank_angle_deg: float, cadence_rpm: float) -> np.ndarray:
        calls.append((crank_angle_deg, cadence_rpm))
        return np.array([1.0, 0.0, 0.5, 0.0, 1.0, 0.0])

    assert PidController("cycling", dt_s=0.05).output_map == CyclingPattern(0.025)  # half a control period ahead
    output_map = CyclingPattern(0.025, pattern)
    controller = PidController("cycling", PidGains(kp=0.02, ki=0.0, kd=0.0), dt_s=0.05, output_map=output_map)
    obs = np.array([100.0, 40.0, 50.0])  # [crank angle deg, cadence RPM, target RPM]: 10 RPM too slow
    controller.reset(obs)
    action = controller.act(obs)
    assert action.shape == (6,)
    assert action == pytest.approx(0.2 * np.array([1.0, 0.0, 0.5, 0.0, 1.0, 0.0]))
    assert calls[-1] == pytest.approx((100.0 + 40.0 * 6.0 * 0.025, 40.0))  # 40 RPM = 240 deg/s, 6 deg ahead


def test_cycling_default_pattern_is_de_sousas():
    pytest.importorskip("mujoco")
    from fesrl.physiology.cycling_pattern import CHANNEL_NAMES, muscle_selection_pattern

    controller = PidController("cycling", PidGains(kp=1.0, ki=0.0, kd=0.0), output_map=CyclingPattern(0.0))
    obs = np.array([10.0, 0.0, 40.0])
    controller.reset(obs)
    action = controller.act(obs)  # saturated PID (output 1): the action is the pattern itself
    assert action == pytest.approx(muscle_selection_pattern(10.0, 0.0))
    assert action[CHANNEL_NAMES.index("rect_fem_r")] == 1.0  # right quadriceps window 300 -> 40 deg


def test_save_load_round_trip(tmp_path):
    gains = PidGains(kp=0.0123, ki=0.0456, kd=0.00789)
    config = PidConfig.for_scenario("horizontal", derivative_filter_s=0.2)
    controller = PidController("horizontal", gains, dt_s=0.1, config=config)
    path = tmp_path / "sub" / "pid.json"
    controller.save(path)
    assert json.loads(path.read_text())["gains"] == {"kp": 0.0123, "ki": 0.0456, "kd": 0.00789}
    loaded = PidController.load(path, expected_scenario="horizontal")
    assert (loaded.scenario, loaded.gains, loaded.config, loaded.dt_s) == ("horizontal", gains, config, 0.1)
    rng = np.random.default_rng(0)
    observations = np.column_stack([rng.uniform(20, 100, 20), np.zeros(20), rng.uniform(20, 100, 20)])
    for c in (controller, loaded):
        c.reset(observations[0])
    for obs in observations:
        assert np.array_equal(controller.act(obs), loaded.act(obs))
    assert list(tmp_path.joinpath("sub").iterdir()) == [path]  # no temporary file left behind


def test_load_rejects_other_scenarios_and_broken_files(tmp_path):
    path = tmp_path / "pid.json"
    PidController("vertical").save(path)
    with pytest.raises(PidFileError, match="expected 'horizontal'"):
        PidController.load(path, expected_scenario="horizontal")
    path.write_text("{not json")
    with pytest.raises(PidFileError, match="cannot read"):
        PidController.from_file(path)
    path.write_text(json.dumps({"format": "fesrl-pid-v1", "scenario": "vertical"}))
    with pytest.raises(PidFileError, match="broken"):
        PidController.load(path)
    with pytest.raises(PidFileError, match="cannot read"):
        PidController.load(tmp_path / "missing.json")


def test_load_rejects_another_control_period_and_out_of_range_values(tmp_path):
    path = tmp_path / "pid.json"
    PidController("vertical", dt_s=0.1).save(path)
    assert PidController.load(path, expected_dt_s=0.1 + 1e-12).dt_s == 0.1
    with pytest.raises(PidFileError, match=r"tuned at dt_s=0\.1 s, this run.s control period is 0\.05 s"):
        PidController.load(path, expected_dt_s=0.05)
    for key, value, message in [("dt_s", -1, "dt_s must be > 0"), ("scenario", "moon", "unknown scenario")]:
        path.write_text(json.dumps({**json.loads(path.read_text()), key: value}))
        with pytest.raises(PidFileError, match=f"broken contents: {message}"):
            PidController.load(path)
        PidController("vertical", dt_s=0.1).save(path)


def test_reset_forgets_the_integral():
    controller = PidController("vertical", PidGains(kp=0.0, ki=0.1, kd=0.0))
    obs = np.array([40.0, 0.0, 50.0])
    controller.reset(obs)
    for _ in range(5):
        controller.act(obs)
    assert controller.state.integral == pytest.approx(5.0)
    controller.reset(obs)
    assert controller.state.integral == 0.0
    assert controller.learn() == {}
