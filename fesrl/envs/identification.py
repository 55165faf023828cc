"""Identify a person's arm: fit the vertical arm model to a recorded staircase by CMA-ES.

The staircase is open loop: a staircase of stimulation intensities (``StaircaseSchedule``), each held
long enough for the elbow to settle, recorded to MCAP like any episode. Identification replays the *applied*
intensities on the simulated vertical arm and searches the two parameters that set how much a person's arm moves
for a given intensity:

- ``recruitable_fraction``: the muscle strength that full stimulation reaches (``person=nominal``'s by default);
- ``recruitment_threshold``: the normalised intensity where recruitment starts (the calibrated ``current_min_ma``
  should sit at the motor threshold, so a good calibration gives a threshold near 0).

The fitness is the RMSE (deg) between the simulated and the measured elbow angle. Everything else (anatomy,
activation dynamics, fatigue) keeps the model's values: a staircase of half a minute cannot identify fatigue.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from fesrl.plants.person import nominal_person

FRACTION_BOUNDS = (0.02, 1.0)
"""Search range of ``recruitable_fraction``."""

THRESHOLD_BOUNDS = (0.0, 0.6)
"""Search range of the recruitment threshold, in normalised intensity."""


@dataclass(frozen=True)
class StaircaseSchedule:
    """An open-loop staircase: each level (normalised intensity) held ``hold_s`` s, after ``rest_s`` s at zero.

    The default climbs to 0.6 and back: enough range to see threshold and gain, and short (29 s) so it fatigues
    the person little. Levels above the session's ``max_intensity`` are clamped by the safety gate like any command.
    """

    levels: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.4, 0.2, 0.0)
    hold_s: float = 3.0
    rest_s: float = 2.0

    def __post_init__(self) -> None:
        if not self.levels:
            raise ValueError("staircase levels must not be empty")
        for level in self.levels:
            if not (math.isfinite(level) and 0.0 <= level <= 1.0):
                raise ValueError(f"staircase level {level} is not in [0, 1]")
        if not self.hold_s > 0 or not self.rest_s >= 0:
            raise ValueError(f"hold_s must be > 0 and rest_s >= 0, got {self.hold_s}, {self.rest_s}")

    def duration_s(self) -> float:
        return self.rest_s + self.hold_s * len(self.levels)

    def intensities(self, dt_s: float) -> np.ndarray:
        """The intensity of each control step of ``dt_s`` s, shape ``(steps,)``."""
        steps = round(self.duration_s() / dt_s)
        t = np.arange(steps) * dt_s
        index = np.floor((t - self.rest_s) / self.hold_s).astype(int)
        levels = np.asarray(self.levels)
        return np.where(index < 0, 0.0, levels[np.clip(index, 0, len(levels) - 1)])


@dataclass(frozen=True)
class ArmFit:
    """The identified arm.

    Attributes:
        recruitable_fraction: fitted strength.
        recruitment_threshold: fitted threshold (normalised intensity).
        rmse_deg: RMSE between the fitted model's replay and the recording.
        initial_rmse_deg: the same for the default model (how much identification helped).
        evaluations: CMA-ES evaluations spent.
    """

    recruitable_fraction: float
    recruitment_threshold: float
    rmse_deg: float
    initial_rmse_deg: float
    evaluations: int

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    def env_overrides(self) -> dict[str, float]:
        """Keyword arguments of ``make_env`` that build the fitted model."""
        return {"recruitable_fraction": self.recruitable_fraction, "recruitment_threshold": self.recruitment_threshold}


def simulate_arm(
    intensity: np.ndarray, dt_s: float, recruitable_fraction: float, threshold: float, stimulator: Any = None
) -> np.ndarray:
    """Elbow angle (deg) after each step of the vertical arm model driven by ``intensity`` ``(T, 1)`` or ``(T,)``.

    The arm is the nominal person's (``fesrl.plants.person``) with these two values; it starts rested, at its
    unstimulated rest angle. ``stimulator``: the session's device model (``fesrl.envs.stimulation``) the
    intensities went through (``None``: the plant gets them as they are).
    """
    from fesrl.envs.scenarios import with_overrides
    from fesrl.plants.arm import ArmPlant

    person = with_overrides(
        nominal_person(), recruitable_fraction=recruitable_fraction, recruitment_threshold=threshold
    )
    plant = ArmPlant("vertical", person)
    plant.reset(np.random.default_rng(0), randomize=False)
    u = np.asarray(intensity, dtype=np.float64).reshape(len(intensity), -1)
    if stimulator is not None:
        u = np.array([stimulator.deliver(row)[0] for row in u])
    return np.array([plant.apply(row, dt_s).values[0] for row in u])


def replay_rmse(
    intensity: np.ndarray,
    angle_deg: np.ndarray,
    dt_s: float,
    recruitable_fraction: float,
    threshold: float,
    stimulator: Any = None,
) -> float:
    """RMSE (deg) of the model's replay of ``intensity`` against the recorded ``angle_deg`` ``(T,)``."""
    simulated = simulate_arm(intensity, dt_s, recruitable_fraction, threshold, stimulator)
    error = simulated - np.asarray(angle_deg, dtype=np.float64)
    value = float(np.sqrt(np.mean(error**2)))
    return value if math.isfinite(value) else 1e3


def _to_params(x: np.ndarray) -> tuple[float, float]:
    """CMA-ES works on [0, 1]^2; map to (fraction, threshold), the fraction on a log scale."""
    lo, hi = FRACTION_BOUNDS
    fraction = float(lo * (hi / lo) ** np.clip(x[0], 0.0, 1.0))
    threshold = float(THRESHOLD_BOUNDS[0] + (THRESHOLD_BOUNDS[1] - THRESHOLD_BOUNDS[0]) * np.clip(x[1], 0.0, 1.0))
    return fraction, threshold


def identify_arm(
    intensity: np.ndarray,
    angle_deg: np.ndarray,
    dt_s: float,
    *,
    seed: int = 0,
    max_evaluations: int = 120,
    start: tuple[float, float] | None = None,
    stimulator: Any = None,
) -> ArmFit:
    """Fit ``(recruitable_fraction, recruitment_threshold)`` to a staircase recording by CMA-ES.

    Args:
        intensity: applied normalised intensity per step, ``(T,)`` or ``(T, 1)``.
        angle_deg: measured elbow angle after each step, ``(T,)``.
        dt_s: control period of the recording in s.
        seed: CMA-ES seed (the same seed gives the same fit).
        max_evaluations: evaluation budget.
        start: starting ``(fraction, threshold)``; ``None``: the nominal person's.
        stimulator: the session's device model in front of the model (``fesrl.envs.stimulation``): the replay
            stimulates the model with the pulses the person got; ``None``: the intensities as they are.
    """
    import cma

    if start is None:
        arm = nominal_person().arm
        start = (arm.reachable_fraction, arm.recruitment.threshold)

    angle_deg = np.asarray(angle_deg, dtype=np.float64)
    if len(angle_deg) != len(intensity) or len(angle_deg) < 2:
        raise ValueError(f"the staircase needs matching series of 2+ steps, got {len(intensity)} and {len(angle_deg)}")
    lo, hi = FRACTION_BOUNDS
    x0 = [math.log(start[0] / lo) / math.log(hi / lo), (start[1] - THRESHOLD_BOUNDS[0]) / np.ptp(THRESHOLD_BOUNDS)]
    options = {"bounds": [0.0, 1.0], "seed": seed + 1, "maxfevals": max_evaluations, "verbose": -9, "verb_log": 0}
    strategy = cma.CMAEvolutionStrategy(x0, 0.2, options)
    initial = replay_rmse(intensity, angle_deg, dt_s, *start, stimulator)
    best = (initial, start)
    evaluations = 1
    while not strategy.stop():
        candidates = strategy.ask()
        values = []
        for x in candidates:
            params = _to_params(np.asarray(x))
            value = replay_rmse(intensity, angle_deg, dt_s, *params, stimulator)
            values.append(value)
            if value < best[0]:
                best = (value, params)
        evaluations += len(candidates)
        strategy.tell(candidates, values)
    rmse_deg, (fraction, threshold) = best
    return ArmFit(fraction, threshold, rmse_deg, initial, evaluations)
