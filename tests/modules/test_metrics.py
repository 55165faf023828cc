"""Evaluation metrics on hand-made signals."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.eval.metrics import (
    episode_metrics,
    error_split,
    final_force_percent,
    group_force_percent,
    hold_segments,
    mae,
    max_overshoot,
    overshoots,
    rmse,
    settling_times,
    stimulation_energy,
    stimulation_rms,
    target_steps,
    total_variation,
)


def test_rmse_and_mae_by_hand() -> None:
    assert rmse(np.array([1.0, 3.0]), np.array([0.0, 0.0])) == pytest.approx(np.sqrt(5.0))
    assert mae(np.array([1.0, -3.0]), np.array([0.0, 0.0])) == pytest.approx(2.0)
    for metric in (rmse, mae):
        with pytest.raises(ValueError, match="empty"):
            metric(np.array([]), np.array([]))


def test_hold_segments() -> None:
    target = np.array([0, 0, 0, 5, 10, 10, 10, 10])
    assert hold_segments(target) == [(0, 3), (4, 8)]


def test_target_steps_after_steps_ramps_and_not_after_small_changes() -> None:
    target = np.array([20.0] * 3 + [70.0] * 3 + [71.0] * 3 + [40, 30] + [20.0] * 3)
    steps = target_steps(target)
    assert [(s.start, s.stop, s.previous, s.level) for s in steps] == [(3, 6, 20.0, 70.0), (11, 14, 71.0, 20.0)]
    assert [s.size for s in steps] == [50.0, -51.0]  # 70 -> 71 is below the 2-unit threshold: not a step
    ramp_first = np.concatenate([np.linspace(30, 60, 4), np.full(3, 60.0)])  # no hold before: from the first sample
    assert [(s.start, s.previous, s.level) for s in target_steps(ramp_first)] == [(3, 30.0, 60.0)]
    assert target_steps(np.full(5, 3.0)) == []


def test_overshoot_after_a_rise_and_after_a_fall() -> None:
    target = np.array([20.0] * 5 + [70.0] * 5 + [20.0] * 5)
    measured = np.array([20.0] * 5 + [60, 76, 72, 70, 70] + [30, 17, 19, 20, 20])
    assert overshoots(measured, target) == pytest.approx([6.0, 3.0])
    assert max_overshoot(measured, target) == pytest.approx(6.0)  # 76 - 70 beats 20 - 17
    measured[6] = 71.0
    assert max_overshoot(measured, target) == pytest.approx(3.0)
    assert max_overshoot(np.full(15, 20.0), np.full(15, 20.0)) == 0.0  # no target change: nothing to overshoot
    undershoot = np.array([20.0] * 5 + [60, 65, 68, 69, 69] + [30, 25, 22, 21, 21])
    assert overshoots(undershoot, target) == [0.0, 0.0]  # falling short is not an overshoot


def test_overshoot_after_a_ramp() -> None:
    target = np.concatenate([np.linspace(30, 60, 7), np.full(5, 60.0)])
    measured = target.copy()
    measured[8] = 64.0
    assert max_overshoot(measured, target) == pytest.approx(4.0)


def test_settling_time_per_step() -> None:
    time_s = np.arange(16) * 0.5
    target = np.array([0.0] * 4 + [10.0] * 6 + [100.0] * 6)
    error = np.array([0.0] * 4 + [8, 3, 1.9, 2.5, 1, 0.5] + [40, 10, 4, 3, 2, 1])
    # Step 1 (10 units): band 2; the last sample outside is index 7 (2.5), settled from index 8, 4 samples after the
    # hold starts at index 4: 2.0 s. Step 2 (90 units): band 5% = 4.5, wider than 4; last outside is index 11 (10),
    # settled from index 12: 1.0 s.
    assert settling_times(time_s, target + error, target, min_settled_s=0.5) == [(2.0, True), (1.0, True)]
    # By default a step must then stay in the band for 1 s: step 1 has only 0.5 s of its hold left.
    assert settling_times(time_s, target + error, target) == [(2.5, False), (1.0, True)]
    error[15] = 5.0  # the last sample leaves the band: never settled, counted as the hold's duration (2.5 s)
    assert settling_times(time_s, target + error, target, min_settled_s=0.0) == [(2.0, True), (2.5, False)]
    assert settling_times(time_s, target, target) == [(0.0, True), (0.0, True)]


def test_stimulation_variation_rms_and_energy_by_hand() -> None:
    stimulation = np.array([[0.0, 0.5], [0.2, 0.5], [0.1, 0.0]])
    assert total_variation(stimulation) == pytest.approx(0.2 + 0.1 + 0.5)
    squares = 0.0 + 0.25 + 0.04 + 0.25 + 0.01 + 0.0
    assert stimulation_rms(stimulation) == pytest.approx(np.sqrt(squares / 6))
    assert stimulation_energy(stimulation, dt_s=0.1) == pytest.approx(squares * 0.1)
    assert stimulation_energy(np.array([0.5, 0.5]), dt_s=0.05) == pytest.approx(0.025)  # (T,) is one channel


def test_force_percent_per_muscle_group() -> None:
    fitness = np.array([[1.0, 1.0, 1.0], [0.9, 0.5, 0.7]])
    force = group_force_percent(fitness, ("tri", "bic_long", "bic_short"), (("bic_long", "bic_short"), ("tri",)))
    np.testing.assert_allclose(force, [[100.0, 100.0], [60.0, 90.0]])
    assert final_force_percent(force, ("biceps", "triceps")) == pytest.approx({"biceps": 60.0, "triceps": 90.0})
    with pytest.raises(ValueError, match="nosuch"):
        group_force_percent(fitness, ("tri", "bic_long", "bic_short"), (("nosuch",),))


def test_episode_metrics_summary() -> None:
    stimulation = np.array([[0.0, 0.5], [0.2, 0.5], [0.1, 0.0]])
    summary = episode_metrics(np.array([1.0, 1.0, 1.0]), np.array([1.0, 1.0, 1.0]), stimulation)
    assert summary == {
        "rmse": 0.0, "mae": 0.0, "max_overshoot": 0.0, "overshoot_count": 0, "target_step_count": 0,
        "stimulation_total_variation": pytest.approx(0.8), "stimulation_rms": pytest.approx(np.sqrt(0.55 / 6)),
    }  # fmt: skip
    time_s = np.arange(3) * 0.1
    full = episode_metrics(
        np.ones(3), np.ones(3), stimulation, time_s=time_s, dt_s=0.1,
        force_percent=np.array([[100.0, 100.0], [99.0, 98.0], [97.0, 96.0]]), channel_names=("a", "b"),
    )  # fmt: skip
    assert full["settling_time_mean_s"] is None and full["settling_time_max_s"] is None  # no step: undefined
    assert full["unsettled_steps"] == 0
    assert full["slow_error_rms"] == 0.0 and full["ripple_rms"] == 0.0 and full["mean_error"] == 0.0
    assert full["stimulation_energy"] == pytest.approx(0.055)
    assert full["final_force_percent"] == {"a": 97.0, "b": 96.0}


def test_episode_metrics_count_overshoots_above_the_threshold() -> None:
    time_s = np.arange(15) * 1.0
    target = np.array([20.0] * 5 + [70.0] * 5 + [20.0] * 5)
    measured = np.array([20.0] * 5 + [60, 76, 72, 70, 70] + [30, 18.5, 19, 20, 20])  # overshoots 6 and 1.5
    m = episode_metrics(measured, target, np.zeros((15, 1)), time_s=time_s)
    assert m["target_step_count"] == 2 and m["overshoot_count"] == 1 and m["max_overshoot"] == pytest.approx(6.0)
    # settling (band 2.5 for 50-unit steps): rise settles at index 7 (2 s), fall at index 11 (1 s)
    assert m["settling_time_mean_s"] == pytest.approx(1.5) and m["settling_time_max_s"] == pytest.approx(2.0)


def test_error_split_separates_an_offset_from_a_ripple_of_one_window() -> None:
    # 20 samples per period, window of one period: the moving average removes the sine, keeps the offset.
    t = np.arange(2000)
    target = np.full(2000, 40.0)
    measured = target - 3.0 + 4.0 * np.sin(2 * np.pi * t / 20)
    slow, ripple = error_split(measured, target, 20)
    assert slow == pytest.approx(3.0, abs=0.02)  # ends: a partial window sees part of a period
    assert ripple == pytest.approx(4.0 / np.sqrt(2), rel=0.02)
    assert error_split(measured, target, 1) == (pytest.approx(float(np.sqrt(np.mean((measured - 40) ** 2)))), 0.0)
    with pytest.raises(ValueError, match="window_samples"):
        error_split(measured, target, 0)
    summary = episode_metrics(measured, target, np.zeros((2000, 1)), time_s=t * 0.075)  # 1.5 s = 20 samples
    assert (summary["slow_error_rms"], summary["ripple_rms"]) == (slow, ripple)
    assert summary["mean_error"] == pytest.approx(-3.0, abs=0.01)


def test_first_and_last_minute_rmse_and_their_ratio() -> None:
    from fesrl.eval.metrics import first_last_rmse

    time_s = np.arange(1, 1801) * 0.1  # a 3-minute test at 10 Hz, samples after each step
    target = np.full_like(time_s, 50.0)
    measured = target + np.where(time_s <= 60.0, 1.0, 0.0) + np.where(time_s > 120.0, 3.0, 0.0)
    assert first_last_rmse(time_s, measured, target) == pytest.approx((1.0, 3.0))
    metrics = episode_metrics(measured, target, np.zeros((1800, 1)), time_s=time_s)
    assert (metrics["rmse_first_minute"], metrics["rmse_last_minute"]) == pytest.approx((1.0, 3.0))
    assert metrics["last_first_rmse_ratio"] == pytest.approx(3.0)
    assert first_last_rmse(time_s[:1000], measured[:1000], target[:1000]) is None  # 100 s: the minutes would overlap
    assert "rmse_first_minute" not in episode_metrics(measured[:1000], target[:1000], np.zeros((1000, 1)),
                                                      time_s=time_s[:1000])  # fmt: skip
    with pytest.raises(ValueError, match="window_s"):
        first_last_rmse(time_s, measured, target, window_s=0.0)
