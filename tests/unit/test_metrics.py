"""Evaluation metrics on hand-made signals."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.eval.metrics import episode_metrics, hold_segments, max_overshoot, rmse, total_variation


def test_rmse_by_hand() -> None:
    assert rmse(np.array([1.0, 3.0]), np.array([0.0, 0.0])) == pytest.approx(np.sqrt(5.0))
    with pytest.raises(ValueError, match="empty"):
        rmse(np.array([]), np.array([]))


def test_hold_segments() -> None:
    target = np.array([0, 0, 0, 5, 10, 10, 10, 10])
    assert hold_segments(target) == [(0, 3), (4, 8)]


def test_overshoot_after_a_rise_and_after_a_fall() -> None:
    target = np.array([20.0] * 5 + [70.0] * 5 + [20.0] * 5)
    measured = np.array([20.0] * 5 + [60, 76, 72, 70, 70] + [30, 17, 19, 20, 20])
    assert max_overshoot(measured, target) == pytest.approx(6.0)  # 76 - 70 beats 20 - 17
    measured[6] = 71.0
    assert max_overshoot(measured, target) == pytest.approx(3.0)
    assert max_overshoot(np.full(15, 20.0), np.full(15, 20.0)) == 0.0  # no target change: nothing to overshoot


def test_overshoot_after_a_ramp() -> None:
    target = np.concatenate([np.linspace(30, 60, 7), np.full(5, 60.0)])
    measured = target.copy()
    measured[8] = 64.0
    assert max_overshoot(measured, target) == pytest.approx(4.0)


def test_total_variation_and_summary() -> None:
    stimulation = np.array([[0.0, 0.5], [0.2, 0.5], [0.1, 0.0]])
    assert total_variation(stimulation) == pytest.approx(0.2 + 0.1 + 0.5)
    summary = episode_metrics(np.array([1.0, 1.0, 1.0]), np.array([1.0, 1.0, 1.0]), stimulation)
    assert summary == {"rmse": 0.0, "max_overshoot": 0.0, "stimulation_total_variation": pytest.approx(0.8)}
