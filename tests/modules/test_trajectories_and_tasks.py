"""Trajectories and rewards."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.envs.tasks import arm_task, cycling_task, reward_terms
from fesrl.envs.trajectories import (
    TEST_TRAJECTORIES,
    RandomTrajectoryConfig,
    TrajectoryError,
    duration_s,
    random_trajectory,
    target_at,
    test_trajectory,
    validate_trajectory,
)


def test_paper_test_trajectories_have_the_paper_lengths() -> None:
    assert duration_s(test_trajectory("vertical", "ramp")) == 180.0
    assert duration_s(test_trajectory("vertical", "square_70_20")) == 180.0
    assert duration_s(test_trajectory("horizontal", "horizontal_6min")) == 360.0
    assert duration_s(test_trajectory("cycling", "cadence_steps")) >= 180.0
    square = test_trajectory("vertical", "square_70_20")
    assert target_at(square, 10.0) == 70.0 and target_at(square, 25.0) == 20.0 and target_at(square, 40.0) == 70.0
    for scenario, names in TEST_TRAJECTORIES.items():
        for name in names:
            validate_trajectory(test_trajectory(scenario, name))


def test_random_trajectory_in_range_and_reproducible() -> None:
    config = RandomTrajectoryConfig(low=30.0, high=90.0)
    a = random_trajectory(np.random.default_rng(5), config, 90.0)
    b = random_trajectory(np.random.default_rng(5), config, 90.0)
    assert np.array_equal(a, b)
    assert duration_s(a) == 90.0
    assert a[:, 1].min() >= 30.0 and a[:, 1].max() <= 90.0
    validate_trajectory(a)


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([[0, 1]], "shape"),
        ([[0, 1], [0, 2]], "increase strictly"),
        ([[1, 1], [2, 2]], "start at time_s = 0"),
        ([[0, 1], [1, np.nan]], "NaN"),
        ([[0, 1], [1, 500]], r"targets must lie in \[0.0, 130.0\]"),
        ("abc", "not numeric"),
    ],
)
def test_bad_trajectories_are_named(points: object, message: str) -> None:
    with pytest.raises(TrajectoryError, match=message):
        validate_trajectory(points, 0.0, 130.0)


def test_unknown_test_trajectory_lists_the_choices() -> None:
    with pytest.raises(TrajectoryError, match=r"choose one of \['ramp', 'square_70_20'\]"):
        test_trajectory("vertical", "zigzag")


def test_rewards_by_hand() -> None:
    vertical = arm_task("vertical", error_scale_deg=2.0)
    terms = reward_terms(50.0, 46.0, np.array([0.5]), vertical)
    assert terms["tracking"] == pytest.approx(-2.0) and terms["stimulation"] == pytest.approx(-0.25)
    assert terms["total"] == pytest.approx(-2.25)
    horizontal = arm_task("horizontal")
    assert reward_terms(40.0, 40.0, np.array([0.2, 0.6]), horizontal)["total"] == pytest.approx(-0.4)
    cycling = cycling_task(error_scale_rpm=2.0)
    batch = reward_terms(np.array([40.0, 50.0]), np.array([50.0, 50.0]), np.full((2, 6), 0.3), cycling)
    assert batch["total"] == pytest.approx([-5.3, -0.3])


def test_stimulation_change_cost_by_hand() -> None:
    task = arm_task("horizontal", change_weight=2.0)
    terms = reward_terms(40.0, 40.0, np.array([0.4, 0.2]), task, np.array([0.1, 0.3]))
    assert terms["change"] == pytest.approx(-2.0 * (0.3 + 0.1) / 2)
    assert terms["total"] == pytest.approx(-0.3 - 0.4)
    assert "change" not in reward_terms(40.0, 40.0, np.array([0.4, 0.2]), arm_task("horizontal"))


def test_a_csv_without_header_or_with_a_byte_order_mark_reads_like_one_with_a_header(tmp_path) -> None:
    from fesrl.config import trajectory_from_csv

    points = np.array([[0.0, 40.0], [2.5, 60.0], [10.0, 60.0]])
    np.savetxt(tmp_path / "bare.csv", points, delimiter=",")  # no header, exponent notation
    (tmp_path / "bom.csv").write_text("time_s,target\n0,40\n2.5,60\n10,60\n", encoding="utf-8-sig")
    for name in ("bare.csv", "bom.csv"):
        assert trajectory_from_csv(tmp_path / name) == pytest.approx(points)


def test_a_trajectory_longer_than_an_hour_is_refused() -> None:
    from fesrl.envs.trajectories import MAX_TRAJECTORY_S, TrajectoryError, validate_trajectory

    validate_trajectory([[0.0, 40.0], [MAX_TRAJECTORY_S, 40.0]])
    with pytest.raises(TrajectoryError, match="more than the 3600 s"):
        validate_trajectory([[0.0, 40.0], [MAX_TRAJECTORY_S + 1, 40.0]])
