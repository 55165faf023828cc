"""Identifying a person's arm from a calibration staircase recovers the parameters that produced it."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.envs.identification import StaircaseSchedule, identify_arm, simulate_arm


def test_schedule_is_a_staircase_after_a_rest():
    schedule = StaircaseSchedule(levels=(0.2, 0.5), hold_s=1.0, rest_s=0.5)
    u = schedule.intensities(0.1)
    assert len(u) == 25
    assert np.all(u[:5] == 0.0) and np.all(u[5:15] == 0.2) and np.all(u[15:] == 0.5)
    with pytest.raises(ValueError, match=r"1\.5"):
        StaircaseSchedule(levels=(1.5,))


@pytest.mark.slow
def test_identification_recovers_strength_and_threshold():
    dt = 0.1
    u = StaircaseSchedule(hold_s=2.0, rest_s=1.0).intensities(dt)
    true_fraction, true_threshold = 0.32, 0.18
    recorded = simulate_arm(u, dt, true_fraction, true_threshold)
    recorded = recorded + np.random.default_rng(0).normal(0.0, 0.3, size=recorded.shape)  # IMU noise, deg
    fit = identify_arm(u, recorded, dt, seed=0, max_evaluations=120)
    assert fit.rmse_deg < 1.0 < fit.initial_rmse_deg
    assert fit.recruitable_fraction == pytest.approx(true_fraction, rel=0.15)
    assert fit.recruitment_threshold == pytest.approx(true_threshold, abs=0.04)
    again = identify_arm(u, recorded, dt, seed=0, max_evaluations=120)
    assert again == fit  # same seed, same fit
