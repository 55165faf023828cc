"""Target trajectories: random ones for training, the paper's fixed test trajectories, and users' own.

A trajectory is an ``(N, 2)`` float array of ``(time_s, target)`` points, linearly interpolated, with strictly
increasing times starting at 0; its last time is the episode length. Targets are in deg (arm) or RPM (cycling).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MAX_TRAJECTORY_S = 3600.0
"""Longest trajectory (and training episode) accepted (s): an hour, ten times the paper's longest test; a longer one
would allocate its per-step targets and logs for nothing a session could run."""


class TrajectoryError(ValueError):
    """A trajectory that cannot be used (bad shape, non-finite values, non-increasing times)."""


def validate_trajectory(points: object, low: float = -np.inf, high: float = np.inf) -> np.ndarray:
    """Check a user trajectory and return it as float64 ``(N, 2)``; raises ``TrajectoryError`` naming the problem:
    shape, NaN or inf, a first time other than 0, times not strictly increasing, longer than ``MAX_TRAJECTORY_S``,
    a target outside ``[low, high]``."""
    try:
        array = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise TrajectoryError(f"trajectory is not numeric: {error}") from None
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 2:
        raise TrajectoryError(f"trajectory must be an (N>=2, 2) array of (time_s, target), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise TrajectoryError("trajectory has NaN or inf values")
    times, targets = array[:, 0], array[:, 1]
    if times[0] != 0.0:
        raise TrajectoryError(f"trajectory must start at time_s = 0, got {times[0]}")
    if np.any(np.diff(times) <= 0):
        bad = int(np.argmax(np.diff(times) <= 0)) + 1
        raise TrajectoryError(f"trajectory times must increase strictly; row {bad} has time_s = {times[bad]}")
    if times[-1] > MAX_TRAJECTORY_S:
        raise TrajectoryError(f"trajectory lasts {times[-1]} s, more than the {MAX_TRAJECTORY_S:g} s allowed")
    if np.any(targets < low) or np.any(targets > high):
        raise TrajectoryError(f"trajectory targets must lie in [{low}, {high}], got [{targets.min()}, {targets.max()}]")
    return array


def target_at(points: np.ndarray, time_s: float | np.ndarray) -> np.ndarray | float:
    """Target at ``time_s`` (linear interpolation, held constant past the ends)."""
    return np.interp(time_s, points[:, 0], points[:, 1])


def duration_s(points: np.ndarray) -> float:
    """Episode length of a trajectory in s."""
    return float(points[-1, 0])


@dataclass(frozen=True)
class RandomTrajectoryConfig:
    """Random training trajectories: alternating holds and ramps between uniformly drawn targets.

    Attributes:
        low: lowest target (deg or RPM).
        high: highest target.
        hold_s: range of hold durations in s.
        ramp_s: range of ramp durations in s (a step is a ramp of the shortest duration).
    """

    low: float
    high: float
    hold_s: tuple[float, float] = (3.0, 12.0)
    ramp_s: tuple[float, float] = (0.5, 8.0)


def random_trajectory(rng: np.random.Generator, config: RandomTrajectoryConfig, length_s: float) -> np.ndarray:
    """A random ramps-and-holds trajectory of ``length_s`` s drawn from ``rng``."""
    times, targets = [0.0], [rng.uniform(config.low, config.high)]
    while times[-1] < length_s:
        hold = rng.uniform(*config.hold_s)
        times.append(times[-1] + hold)
        targets.append(targets[-1])
        ramp = rng.uniform(*config.ramp_s)
        times.append(times[-1] + ramp)
        targets.append(rng.uniform(config.low, config.high))
    points = np.column_stack([times, targets])
    end = np.array([[length_s, float(target_at(points, length_s))]])
    return np.vstack([points[points[:, 0] < length_s], end])


def _piecewise(*segments: tuple[float, float]) -> np.ndarray:
    """Points from ``(duration_s, target)`` segments: each ramps linearly to its target over its duration."""
    time, points = 0.0, []
    for duration, target in segments:
        time += duration
        points.append((time, target))
    return np.array(points)


def ramp_vertical() -> np.ndarray:
    """Vertical test ``ramp``: 3 min of an arbitrary trajectory with ramps and holds (deg), like Fig. 4a."""
    return _piecewise(
        (0, 40), (10, 40), (15, 80), (10, 80), (10, 60), (15, 60), (20, 95), (10, 95),
        (15, 50), (10, 50), (20, 85), (10, 85), (15, 40), (20, 40),
    )  # fmt: skip


def square_70_20() -> np.ndarray:
    """Vertical test ``square_70_20``: 3 min alternating 70 deg and 20 deg every 15 s (steps of 0.5 s).

    20 deg lies below the unstimulated arm's rest angle in this model (about 31 deg): no controller reaches it, so
    this trajectory measures how well the 70 deg holds and the drops are controlled as the biceps fatigue.
    """
    segments: list[tuple[float, float]] = [(0, 70), (15, 70)]
    for period in range(1, 12):
        target = 20 if period % 2 else 70
        segments += [(0.5, target), (14.5, target)]
    return _piecewise(*segments)


def horizontal_6min() -> np.ndarray:
    """Horizontal test ``horizontal_6min``: 6 min of holds and ramps across the reachable range (deg), like Fig. 4e."""
    return _piecewise(
        (0, 60), (15, 60), (10, 90), (20, 90), (10, 40), (20, 40), (15, 110), (20, 110), (10, 70), (25, 70),
        (15, 30), (20, 30), (20, 100), (20, 100), (10, 50), (25, 50), (15, 80), (25, 80), (10, 60), (25, 60),
        (10, 95), (10, 95), (5, 60), (5, 60),
    )  # fmt: skip


def cadence_steps() -> np.ndarray:
    """Cycling test ``cadence_steps``: 4 min of cadence steps between 30 and 45 RPM with 2 s transitions (Fig. 4g).

    The range is what the loaded model sustains under fatigue (about 27-55 RPM rested, fatigue off).
    """
    return _piecewise(
        (0, 35), (30, 35), (2, 45), (28, 45), (2, 30), (28, 30), (2, 40), (28, 40),
        (2, 45), (28, 45), (2, 35), (28, 35), (2, 40), (28, 40), (2, 30), (28, 30),
    )  # fmt: skip


TEST_TRAJECTORIES: dict[str, dict[str, Callable[[], np.ndarray]]] = {
    "vertical": {"ramp": ramp_vertical, "square_70_20": square_70_20},
    "horizontal": {"horizontal_6min": horizontal_6min},
    "cycling": {"cadence_steps": cadence_steps},
}
"""The paper's fixed test trajectories per scenario."""


def test_trajectory(scenario: str, name: str) -> np.ndarray:
    """The fixed test trajectory ``name`` of ``scenario``; raises ``TrajectoryError`` naming the choices."""
    choices = TEST_TRAJECTORIES.get(scenario, {})
    if name not in choices:
        raise TrajectoryError(f"unknown trajectory {name!r} for {scenario}; choose one of {sorted(choices)}")
    return choices[name]()


test_trajectory.__test__ = False  # type: ignore[attr-defined]  # not a pytest test despite its name
