"""Recruitment: normalised stimulation intensity -> activation target of each muscle.

Surface FES recruits motor units progressively between a threshold and a saturation intensity (Riener/Veltink
style, e.g. pyomeca/cocofest's ``veltink1992``): ``u = clip((a - threshold) / (saturation - threshold), 0, 1)``.
Below threshold no force, above saturation no more. The normalised ramp is shaped by a smoothstep curve
(zero slope at both ends, as measured recruitment curves are sigmoidal) and scaled by the fraction of the muscle's
fibres a surface electrode reaches (the plant's ``recruitable_fraction``): deep or distant fibres are never
recruited, and fatigue acts on the recruited pool (``fesrl.physiology.fatigue``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

THRESHOLD_DEFAULT = 0.1
"""Default threshold in normalised intensity: the bottom 10% of the channel's range recruits nothing. On hardware
intensity 0 already maps to the calibrated motor threshold current, so the simulated threshold stays small."""


@dataclass(frozen=True)
class Recruitment:
    """Recruitment curve of one channel, in normalised intensity units.

    Attributes:
        threshold: intensity below which nothing is recruited, in [0, 1).
        saturation: intensity above which recruitment is complete, in (threshold, 1].
        shape: ``"smoothstep"`` (sigmoidal, default) or ``"linear"``.
    """

    threshold: float = THRESHOLD_DEFAULT
    saturation: float = 1.0
    shape: str = "smoothstep"

    def __post_init__(self) -> None:
        if not 0.0 <= self.threshold < 1.0:
            raise ValueError(f"recruitment threshold must be in [0, 1), got {self.threshold}")
        if not self.threshold < self.saturation <= 1.0:
            raise ValueError(
                f"recruitment saturation must be in (threshold={self.threshold}, 1], got {self.saturation}"
            )
        if self.shape not in ("smoothstep", "linear"):
            raise ValueError(f"recruitment shape must be 'smoothstep' or 'linear', got {self.shape!r}")


def recruit(intensity: np.ndarray | float, curve: Recruitment) -> np.ndarray:
    """Recruitment (activation target of the reachable pool) for a normalised intensity.

    Args:
        intensity: normalised stimulation intensity, any shape; assumed finite (the safety gate runs first).
        curve: the channel's recruitment curve.

    Returns:
        recruitment of the channel's reachable pool in [0, 1], same shape as ``intensity``.
    """
    return recruit_channels(intensity, curve.threshold, curve.saturation, True if curve.shape == "smoothstep" else None)


def recruit_channels(
    intensity: np.ndarray | float,
    threshold: np.ndarray | float,
    saturation: np.ndarray | float,
    smooth: np.ndarray | bool | None,
) -> np.ndarray:
    """``recruit`` for several channels at once: each argument broadcasts per channel (the plants' hot path).

    ``smooth`` marks the channels with a smoothstep curve; ``None`` when none has one (skips that branch).
    """
    x = (np.asarray(intensity, dtype=np.float64) - threshold) / (np.subtract(saturation, threshold))
    x = np.minimum(np.maximum(x, 0.0), 1.0)
    if smooth is None:
        return x
    return np.where(smooth, x * x * (3.0 - 2.0 * x), x)
