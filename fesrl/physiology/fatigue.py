"""Muscle fatigue under FES: fitness declines with stimulation history and recovers at rest.

``fitness`` in [0, 1] per muscle is the fraction of the recruited pool's active force still available ("% of max
force" in the paper's figures is ``100 * fitness``). It scales active force only, never passive force. Both models
take the pool's activation ``A`` in [0, 1] (``fesrl.physiology.activation``) held constant over each step.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import fields as dataclass_fields
from types import SimpleNamespace
from typing import Protocol

import numpy as np


class FatigueModel(Protocol):
    """Per-muscle fatigue state, advanced step by step."""

    @property
    def fitness(self) -> np.ndarray:
        """Fitness per muscle in [0, 1], shape ``(muscles,)``."""

    def reset(self, fitness: np.ndarray | None = None) -> None:
        """Back to rested muscles (fitness 1), or to the given per-muscle ``fitness`` in [0, 1]."""

    def step(self, activation: np.ndarray, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` s at constant ``activation`` (shape ``(muscles,)``); returns the new fitness."""


@dataclass(frozen=True)
class RienerParams:
    """Riener/Veltink fitness model ``dmu/dt = (mu_min - mu) A / T_fat + (1 - mu)(1 - A) / T_rec``.

    Defaults from Riener et al. (1996) as used in FES simulation (docs/reference/physiology.md). At a fixed 50 Hz pulse
    rate Riener's frequency factor lambda(f) is a constant and absorbed into ``t_fat_s``. The simulated person
    (``fesrl/configs/person/nominal.yaml``) sets 70 s / 117 s: its calibration against FES fatigue data is in
    docs/simulated_person.md.
    """

    mu_min: float = 0.2
    """Fitness that sustained full activation tends to."""
    t_fat_s: float = 30.0
    """Fatigue time constant in s."""
    t_rec_s: float = 50.0
    """Recovery time constant in s."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.mu_min < 1.0:
            raise ValueError(f"riener mu_min must be in [0, 1), got {self.mu_min}")
        for name in ("t_fat_s", "t_rec_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"riener {name} must be > 0 s, got {getattr(self, name)}")


def riener_step(fitness: np.ndarray, activation: np.ndarray, dt_s: float, params: RienerParams) -> np.ndarray:
    """Exact solution of the Riener fitness ODE over ``dt_s`` at constant activation.

    The ODE is linear in ``mu`` for constant ``A``: ``dmu/dt = -k (mu - mu_inf)`` with
    ``k = A/T_fat + (1-A)/T_rec`` and ``mu_inf = (mu_min A/T_fat + (1-A)/T_rec) / k``.
    """
    a = np.minimum(np.maximum(activation, 0.0), 1.0)
    inv_fat, inv_rec = 1.0 / params.t_fat_s, 1.0 / params.t_rec_s
    k = a * (inv_fat - inv_rec) + inv_rec  # A/T_fat + (1-A)/T_rec
    mu_inf = (a * (params.mu_min * inv_fat - inv_rec) + inv_rec) / k  # (mu_min A/T_fat + (1-A)/T_rec) / k
    return mu_inf + (fitness - mu_inf) * np.exp(k * -dt_s)


class RienerFatigue:
    """Riener fitness model for ``n_muscles`` muscles (the default model)."""

    def __init__(self, n_muscles: int, params: RienerParams | None = None) -> None:
        self.params = params or RienerParams()
        self._fitness = np.ones(n_muscles)

    @property
    def fitness(self) -> np.ndarray:
        return self._fitness.copy()

    def reset(self, fitness: np.ndarray | None = None) -> None:
        self._fitness[:] = 1.0 if fitness is None else np.clip(fitness, 0.0, 1.0)

    def step(self, activation: np.ndarray, dt_s: float) -> np.ndarray:
        # The exact step is a convex combination of the fitness and mu_inf in [mu_min, 1]: it stays in [0, 1].
        self._fitness = riener_step(self._fitness, activation, dt_s, self.params)
        return self.fitness


@dataclass(frozen=True)
class ThreeCompartmentParams:
    """3CC-r model rates (Xia & Frey-Law 2008, with the rest-recovery factor ``r`` of Looft et al. 2018).

    Defaults are the generic set of docs/reference/physiology.md; elbow flexors use ``F=0.01703, R=0.00494, r=4.68``,
    extensors ``F=0.01559, R=0.00125, r=25.52``, knee extensors ``F=0.00825, R=0.00076, r=14.85`` (all per s).
    The simulated person takes the set of each muscle's group and scales ``F`` and ``R`` (docs/simulated_person.md).
    """

    fatigue_rate: float = 0.00970
    """``F``, per s: active -> fatigued."""
    recovery_rate: float = 0.00091
    """``R``, per s: fatigued -> resting."""
    rest_recovery_factor: float = 15.0
    """``r``: recovery is ``r`` times faster while the muscle is not asked for more than it gives."""
    development_gain: float = 10.0
    """``L_D``, per s: how fast resting units are brought into the active pool (Xia & Frey-Law use 10)."""
    relaxation_gain: float = 10.0
    """``L_R``, per s: how fast active units relax when the target load falls (10, as above)."""

    def __post_init__(self) -> None:
        for name in (
            "fatigue_rate",
            "recovery_rate",
            "rest_recovery_factor",
            "development_gain",
            "relaxation_gain",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"3cc {name} must be > 0, got {getattr(self, name)}")


def three_compartment_derivatives(
    active: np.ndarray,
    resting: np.ndarray,
    fatigued: np.ndarray,
    target_load: np.ndarray,
    p: ThreeCompartmentParams | SimpleNamespace,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time derivatives ``(dMA, dMR, dMF)`` per s of the 3CC-r compartments (fractions of the pool)."""
    rising = active < target_load
    enough_rest = resting > target_load - active
    drive = np.where(
        rising,
        np.where(enough_rest, p.development_gain * (target_load - active), p.development_gain * resting),
        p.relaxation_gain * (target_load - active),
    )
    recovery = np.where(active >= target_load, p.rest_recovery_factor * p.recovery_rate, p.recovery_rate)
    d_active = drive - p.fatigue_rate * active
    d_resting = -drive + recovery * fatigued
    d_fatigued = p.fatigue_rate * active - recovery * fatigued
    return d_active, d_resting, d_fatigued


class ThreeCompartmentFatigue:
    """3CC-r three-compartment fatigue for ``n_muscles`` muscles; ``fitness = 1 - MF`` (active + resting pool).

    Integrated with explicit Euler substeps no longer than ``max_substep_s`` (the fastest rate is ``L_D = 10``/s, so
    5 ms substeps are stable); compartments are clipped to [0, 1] and kept summing to 1.
    """

    def __init__(
        self,
        n_muscles: int,
        params: ThreeCompartmentParams | list[ThreeCompartmentParams] | None = None,
        max_substep_s: float = 0.005,
    ) -> None:
        per_muscle = params if isinstance(params, list) else [params or ThreeCompartmentParams()] * n_muscles
        if len(per_muscle) != n_muscles:
            raise ValueError(f"3cc needs one parameter set per muscle ({n_muscles}), got {len(per_muscle)}")
        self.params = per_muscle
        # One parameter object whose fields are per-muscle arrays: the derivatives broadcast over muscles.
        self._rates = SimpleNamespace(
            **{
                name: np.array([getattr(p, name) for p in per_muscle])
                for name in (f.name for f in dataclass_fields(ThreeCompartmentParams))
            }
        )
        self.max_substep_s = max_substep_s
        self.active = np.zeros(n_muscles)
        self.resting = np.ones(n_muscles)
        self.fatigued = np.zeros(n_muscles)

    @property
    def fitness(self) -> np.ndarray:
        return 1.0 - self.fatigued

    def reset(self, fitness: np.ndarray | None = None) -> None:
        """Rested (``MR = 1``), or a partly fatigued pool at rest: ``MF = 1 - fitness``, ``MR = fitness``."""
        self.active[:] = 0.0
        self.fatigued[:] = 0.0 if fitness is None else 1.0 - np.clip(fitness, 0.0, 1.0)
        self.resting[:] = 1.0 - self.fatigued

    def step(self, activation: np.ndarray, dt_s: float) -> np.ndarray:
        target_load = np.clip(np.asarray(activation, dtype=np.float64), 0.0, 1.0)
        n_sub = max(1, int(np.ceil(dt_s / self.max_substep_s)))
        h = dt_s / n_sub
        for _ in range(n_sub):
            d_a, _, d_f = three_compartment_derivatives(
                self.active, self.resting, self.fatigued, target_load, self._rates
            )
            self.active = np.clip(self.active + h * d_a, 0.0, 1.0)
            self.fatigued = np.clip(self.fatigued + h * d_f, 0.0, 1.0 - self.active)
            self.resting = 1.0 - self.active - self.fatigued
        return self.fitness


class NoFatigue:
    """Fatigue switched off: fitness stays 1."""

    def __init__(self, n_muscles: int) -> None:
        self._fitness = np.ones(n_muscles)

    @property
    def fitness(self) -> np.ndarray:
        return self._fitness.copy()

    def reset(self, fitness: np.ndarray | None = None) -> None:
        return None

    def step(self, activation: np.ndarray, dt_s: float) -> np.ndarray:
        return self.fitness


FATIGUE_MODELS = ("riener", "3cc", None)
"""Names accepted by ``make_fatigue`` (``None`` switches fatigue off)."""


def make_fatigue(
    name: str | None,
    n_muscles: int,
    riener: RienerParams | None = None,
    three_compartment: ThreeCompartmentParams | list[ThreeCompartmentParams] | None = None,
) -> FatigueModel:
    """The fatigue model called ``name`` (``"riener"``, ``"3cc"`` or ``None``) for ``n_muscles`` muscles."""
    if name == "riener":
        return RienerFatigue(n_muscles, riener)
    if name == "3cc":
        return ThreeCompartmentFatigue(n_muscles, three_compartment)
    if name is None or name == "none":
        return NoFatigue(n_muscles)
    raise ValueError(f"unknown fatigue model {name!r}; choose one of 'riener', '3cc', None")
