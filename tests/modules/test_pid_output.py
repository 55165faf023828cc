"""The PID output maps (``fesrl.control.pid_output``): per-channel stimulation of a scalar output, the registry of
each task's map, and fesrl-pid-v1 files written before the maps existed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fesrl.control.pid import PidConfig, PidController, PidGains
from fesrl.control.pid_output import CyclingPattern, SignedSplit, Unipolar, output_map_for, split_signed
from fesrl.physiology.cycling_pattern import crank_angle_ahead_deg, muscle_selection_pattern

OUTPUTS = (-1.0, -0.35, 0.0, 0.2, 0.35, 1.0)


def test_unipolar_is_the_output_on_one_channel() -> None:
    for u in OUTPUTS:
        assert np.array_equal(Unipolar().to_channels(u, np.zeros(3)), [u])
    assert (Unipolar.channels, Unipolar.output_range) == (1, (0.0, 1.0))


def test_signed_split_drives_the_biceps_when_positive_and_the_triceps_when_negative() -> None:
    expected = {-1.0: [0.0, 1.0], -0.35: [0.0, 0.35], 0.0: [0.0, 0.0], 0.2: [0.2, 0.0], 1.0: [1.0, 0.0]}
    for u, channels in expected.items():
        assert np.array_equal(SignedSplit().to_channels(u, np.zeros(3)), channels)
    assert (SignedSplit.channels, SignedSplit.output_range) == (2, (-1.0, 1.0))


@pytest.mark.parametrize(
    ("angle_deg", "cadence_rpm", "lookahead_s", "pattern"),
    [
        (10.0, 0.0, 0.025, [1, 0, 0, 0, 0, 0]),  # right quadriceps, 300 -> 40 deg
        (90.0, 40.0, 0.025, [0, 0, 1, 0, 0, 0]),  # read at 96 deg, windows 14.4 deg earlier: right hamstrings
        (200.0, 30.0, 0.025, [0, 0, 0, 1, 1, 0]),  # read at 204.5 deg: left quadriceps and gluteus
        (295.0, 0.0, 0.0, [0, 0, 0, 0, 0, 1]),  # at rest, before the right quadriceps' window
        (295.0, 40.0, 0.025, [1, 0, 0, 0, 0, 1]),  # read 6 deg ahead at 40 RPM: into it
    ],
)
def test_cycling_pattern_is_the_output_times_the_windows_ahead(angle_deg, cadence_rpm, lookahead_s, pattern) -> None:
    output_map = CyclingPattern(lookahead_s)
    obs = np.array([angle_deg, cadence_rpm, 50.0])
    for u in (0.0, 0.35, 1.0):
        assert np.array_equal(output_map.to_channels(u, obs), u * np.array(pattern, dtype=np.float64))
    assert (CyclingPattern.channels, CyclingPattern.output_range) == (6, (0.0, 1.0))


def former_to_channels(scenario: str, output: float, obs: np.ndarray, lookahead_s: float) -> np.ndarray:
    """The PID's channel mapping before the output maps, keyed by the scenario's name, as it was."""
    if scenario == "vertical":
        return np.array([output])
    if scenario == "horizontal":
        return np.array([max(output, 0.0), max(-output, 0.0)])
    crank_angle_deg, cadence_rpm = float(obs[0]), float(obs[1])
    ahead_deg = crank_angle_ahead_deg(crank_angle_deg, cadence_rpm, lookahead_s)
    return output * np.asarray(muscle_selection_pattern(ahead_deg, cadence_rpm), dtype=np.float64)


@pytest.mark.parametrize(("scenario", "dt_s"), [("vertical", 0.1), ("horizontal", 0.1), ("cycling", 0.05)])
def test_each_tasks_map_gives_what_the_pid_gave_before_bit_for_bit(scenario: str, dt_s: float) -> None:
    output_map = output_map_for(scenario, dt_s)
    rng = np.random.default_rng(0)
    for _ in range(200):
        u = float(rng.uniform(-1.0, 1.0))
        obs = np.array([rng.uniform(0.0, 360.0), rng.uniform(-10.0, 70.0), 40.0])
        assert np.array_equal(output_map.to_channels(u, obs), former_to_channels(scenario, u, obs, 0.5 * dt_s))
    controller = PidController(scenario, PidGains(0.02, 0.01, 0.0), dt_s=dt_s)
    obs = np.array([100.0, 30.0, 50.0])
    controller.reset(obs)
    action = controller.act(obs)
    assert np.array_equal(action, former_to_channels(scenario, controller.last_output, obs, 0.5 * dt_s).astype("f4"))


def test_the_registry_chooses_each_tasks_map_once() -> None:
    assert output_map_for("vertical", 0.1) == Unipolar()
    assert output_map_for("horizontal", 0.1) == SignedSplit()
    assert output_map_for("cycling", 0.05) == CyclingPattern(0.025)
    assert output_map_for("cycling", 0.05, lookahead_s=0.0) == CyclingPattern(0.0)
    with pytest.raises(ValueError, match="unknown scenario 'rowing'"):
        output_map_for("rowing", 0.1)
    for scenario in ("vertical", "horizontal", "cycling"):
        config = PidConfig.for_scenario(scenario)
        assert (config.output_min, config.output_max) == output_map_for(scenario, 0.1).output_range
        assert PidController(scenario).channels == output_map_for(scenario, 0.1).channels
    assert split_signed(-0.4) == pytest.approx([0.0, 0.4])


V1_CYCLING_FILE = {
    "format": "fesrl-pid-v1",
    "scenario": "cycling",
    "gains": {"kp": 0.1, "ki": 0.04, "kd": 0.0},
    "dt_s": 0.05,
    "config": {"output_min": 0.0, "output_max": 1.0, "derivative_filter_s": 0.1, "bias": 0.0},
    "pattern_lookahead_s": 0.01,
}
"""A cycling gains file as ``PidController.save`` wrote it before the output maps (``indent=2``)."""


def test_a_v1_file_written_before_loads_with_its_lookahead_and_saves_back_the_same(tmp_path) -> None:
    path = tmp_path / "pid_gains.yaml"
    path.write_text(json.dumps(V1_CYCLING_FILE, indent=2) + "\n")
    loaded = PidController.load(path, expected_scenario="cycling", expected_dt_s=0.05)
    assert loaded.output_map == CyclingPattern(0.01)
    assert (loaded.gains, loaded.dt_s) == (PidGains(0.1, 0.04, 0.0), 0.05)
    again = tmp_path / "again.yaml"
    loaded.save(again)
    assert again.read_text() == path.read_text()
    horizontal = {**V1_CYCLING_FILE, "scenario": "horizontal", "dt_s": 0.1, "pattern_lookahead_s": 0.05,
                  "config": {**V1_CYCLING_FILE["config"], "output_min": -1.0, "derivative_filter_s": 0.0}}  # fmt: skip
    path.write_text(json.dumps(horizontal, indent=2) + "\n")
    loaded = PidController.load(path, expected_scenario="horizontal")
    assert loaded.output_map == SignedSplit()
    loaded.save(again)
    assert again.read_text() == path.read_text()
