"""The nominal simulated person meets the calibration targets of docs/simulated_person.md (real MuJoCo, open loop)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from omegaconf import OmegaConf

import fesrl
from fesrl.control.pid import PidController, shipped_gains
from fesrl.envs.scenarios import make_env
from fesrl.envs.trajectories import test_trajectory
from fesrl.eval.physiology_card import (
    channel_action,
    end_of_test_fitness,
    fatigue_course,
    intensity_to_hold,
    reachable_after_fatigue,
    rest_angle_deg,
    steady_curve,
)
from fesrl.plants.person import nominal_person, person_from_mapping, person_preset

CONFIGS = Path(fesrl.__file__).parent / "configs"


@pytest.mark.parametrize("start_deg", [0.0, 20.0, 60.0, 110.0])
def test_the_relaxed_vertical_arm_hangs_near_full_extension(start_deg: float) -> None:
    assert rest_angle_deg("vertical", start_deg, seconds=5.0) <= 10.0


def test_a_little_stimulation_holds_20_deg_and_100_deg_is_reachable() -> None:
    assert intensity_to_hold("vertical", 20.0) <= 0.3
    assert intensity_to_hold("vertical", 100.0) <= 0.7


def test_steady_angle_rises_monotonically_and_gradually_with_intensity() -> None:
    angles = steady_curve("vertical", np.linspace(0.0, 1.0, 11))
    assert np.all(np.diff(angles) > 0.0), angles
    assert np.max(np.diff(angles)) <= 25.0, angles


@pytest.mark.parametrize("model", ["riener", "3cc"])
@pytest.mark.parametrize("scenario", ["vertical", "horizontal", "cycling"])
@pytest.mark.slow
def test_constant_stimulation_halves_the_force_in_one_to_three_minutes_and_rest_recovers_it(
    scenario: str, model: str
) -> None:
    course = fatigue_course(scenario, intensity=0.8, stimulated_s=200.0, rest_s=180.0, fatigue=model)
    assert 60.0 <= course.halving_time_s() <= 180.0, course.halving_time_s()
    assert course.recovered_fraction(180.0) >= 0.5


def shipped_pid(scenario: str, env: gym.Env) -> PidController:
    return PidController(scenario, shipped_gains(scenario), dt_s=env.dt)


@pytest.mark.parametrize(
    ("scenario", "trajectory"),
    [
        ("vertical", "ramp"),
        ("vertical", "square_70_20"),
        ("horizontal", "horizontal_6min"),
        ("cycling", "cadence_steps"),
    ],
)
@pytest.mark.slow
def test_every_test_stays_feasible_at_the_fatigue_the_shipped_pid_ends_it_with(scenario: str, trajectory: str) -> None:
    env = make_env(scenario)
    tired = end_of_test_fitness(env, shipped_pid(scenario, env), trajectory)
    assert tired.min() < 0.95  # the test does fatigue the muscles
    highest = float(test_trajectory(scenario, trajectory)[:, 1].max())
    assert reachable_after_fatigue(scenario, tired) >= highest


def test_cycling_pattern_at_full_intensity_holds_30_rpm_for_a_minute() -> None:
    env = make_env("cycling", episode_s=70.0)
    observation, _ = env.reset(seed=0, options={"trajectory": [[0.0, 35.0], [70.0, 35.0]]})
    cadence = []
    for _ in range(round(60.0 / env.dt)):
        observation, *_ = env.step(channel_action(env, 1.0, observation))
        cadence.append(float(observation[1]))
    assert min(cadence[round(5.0 / env.dt) :]) >= 30.0


def test_the_crank_load_is_a_config_value() -> None:
    assert make_env("cycling", crank_load_nm_s_rad=0.0).plant.model.dof_damping.max() == 0.0
    loaded = make_env("cycling", crank_load_nm_s_rad=0.7).plant.model
    assert loaded.dof_damping[loaded.joint("crank").dofadr[0]] == pytest.approx(0.7)


def test_gym_make_takes_the_person_as_a_preset_a_mapping_or_single_values() -> None:
    nominal = gym.make("fesrl/ArmVertical-v0").unwrapped.plant.person
    assert nominal == nominal_person() == person_preset("nominal")
    values = OmegaConf.to_container(OmegaConf.load(CONFIGS / "person" / "nominal.yaml"))
    values["arm"]["reachable_fraction"] = 0.25
    stronger = gym.make("fesrl/ArmVertical-v0", person=values).unwrapped.plant
    assert stronger.person.arm.reachable_fraction == 0.25 and stronger.physiology.recruitable_fraction == 0.25
    single = gym.make("fesrl/ArmVertical-v0", recruitable_fraction=0.25).unwrapped.plant
    assert single.physiology.recruitable_fraction == 0.25
    assert gym.make("fesrl/Cycling-v0", fatigue="3cc").unwrapped.plant.physiology.fatigue == "3cc"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("fatigue", "model", "slow"), "fatigue.model='slow' is not one of"),
        (("arm", "reachable_fraction", 1.5), "reachable_fraction must be in (0, 1]"),
        (("arm", "flexor_passive_scale", 0.0), "flexor_passive_scale must be in (0, 10]"),
        (("arm", "colour", "blue"), "person.arm: unknown key 'colour'"),
        (("fatigue", "riener", {"t_fat_s": -1.0}), "person.fatigue.riener: riener t_fat_s must be > 0 s"),
    ],
)
def test_a_bad_person_value_is_one_clear_error(change: tuple, message: str) -> None:
    values = OmegaConf.to_container(OmegaConf.load(CONFIGS / "person" / "nominal.yaml"))
    section, key, value = change
    values[section][key] = value
    with pytest.raises(ValueError) as error:
        person_from_mapping(values)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_the_cards_verdict_fails_only_a_calibrated_preset() -> None:
    """A drawn person outside a target, or a test it cannot reach, is a fact about it; a calibrated one is a failure."""
    from tests.scripts import load_script

    card = load_script("physiology_card")
    Row = card.Row
    facts = [Row("population", "vertical", "slope", "<= 25", 35.8, False),
             Row("population", "cycling", "cadence_steps: reachable", ">= 45", 41.7, False, feasibility=True),
             Row("nominal", "cycling", "cadence_steps: reachable", ">= 45", 40.0, False, feasibility=True),
             Row("nominal", "vertical", "slope", "<= 25", 23.9, True)]  # fmt: skip
    text, code = card.verdict(facts)
    assert code == 0 and "population: slope" in text and "nominal: cadence_steps" in text
    text, code = card.verdict([*facts, Row("nominal", "vertical", "rest angle", "<= 10", 12.0, False)])
    assert code == 1 and "(1 missed by a calibrated preset)" in text


@pytest.mark.slow
def test_the_documented_card_command_succeeds_for_the_calibrated_person(tmp_path: Path) -> None:
    """``python scripts/physiology_card.py`` as documented (here for ``nominal`` only): exit 0, its table and JSON."""
    import json
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[2] / "scripts" / "physiology_card.py"
    result = subprocess.run([sys.executable, str(script), "--preset", "nominal", "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=900)  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "targets met (0 missed by a calibrated preset)" in result.stdout
    rows = json.loads((tmp_path / "physiology_card.json").read_text())
    assert len(rows) == 24 and all(row["passed"] for row in rows if not row["feasibility"])
