"""A MuJoCo musculoskeletal model driven through FES physiology: the simulated plants' shared engine.

Per control period: the intensity of each channel (the device model's output, ``fesrl.envs.stimulation``) goes
through its recruitment curve to the activation target of the muscles that channel reaches; activation follows
first-order dynamics (solved exactly), and MuJoCo gets ``ctrl = recruitable_fraction * fitness * activation``
averaged over each ``ACTIVATION_STEP_S`` of the period (see ``fesrl.plants.mujoco_muscles``: this scales active
force only), so the force follows the activation within a control period at the hardware loop's rate, as on a
person; fatigue advances once per period at the period's mean activation (its time constants are tens of seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from fesrl.physiology.activation import advance_activation
from fesrl.physiology.fatigue import FatigueModel, RienerParams, ThreeCompartmentParams, make_fatigue
from fesrl.physiology.recruitment import Recruitment, recruit_channels
from fesrl.plants.base import Measurement
from fesrl.plants.mujoco_muscles import actuator_ids

ACTIVATION_STEP_S = 0.02
"""Longest span (s) over which MuJoCo gets one mean activation: the 50 Hz hardware loop's tick
(``scenario.loop_period_s``), at which a device re-sends the held command; the real-time emulator steps the same
plant every 4 ms (``fesrl.emulator.command``), within one such span."""


@dataclass(frozen=True)
class PhysiologyConfig:
    """Physiology settings of a simulated plant, as ``fesrl.plants.person.Person.physiology`` builds them (the
    person is the one source of their values).

    Attributes:
        fatigue: ``"riener"``, ``"3cc"`` or ``None`` (no fatigue).
        activation_time_constant_s: ``T_a`` of the activation dynamics in s.
        riener: Riener model parameters.
        three_compartment: 3CC-r parameters, one set for all muscles or one per stimulated muscle.
        recruitment: recruitment curve per channel (one for all, or a tuple with one per channel).
        recruitable_fraction: fraction of each stimulated muscle's maximal force that full recruitment reaches
            (one value for all, or one per muscle of ``stimulated_muscles``).
        random_initial_fitness: lowest fitness drawn for a randomised initial state (1 = always rested).
        fatigue_drive: what activation drives fatigue. ``"pool"``: the recruited pool's activation ``A`` (the
            fibres FES recruits are the ones that tire). ``"muscle"``: the whole muscle's, ``recruitable_fraction *
            A``, which slows fatigue by that fraction.
    """

    fatigue: str | None
    activation_time_constant_s: float
    riener: RienerParams
    three_compartment: ThreeCompartmentParams | tuple[ThreeCompartmentParams, ...] | None
    recruitment: Recruitment | tuple[Recruitment, ...]
    recruitable_fraction: float | tuple[float, ...]
    random_initial_fitness: float
    fatigue_drive: str

    def __post_init__(self) -> None:
        if self.fatigue_drive not in ("muscle", "pool"):
            raise ValueError(f"fatigue_drive must be 'muscle' or 'pool', got {self.fatigue_drive!r}")
        if self.activation_time_constant_s <= 0:
            raise ValueError(f"activation_time_constant_s must be > 0, got {self.activation_time_constant_s}")
        if not 0.0 <= self.random_initial_fitness <= 1.0:
            raise ValueError(f"random_initial_fitness must be in [0, 1], got {self.random_initial_fitness}")


class FesMujocoPlant:
    """Shared engine; subclasses say how to measure and how to draw initial states.

    Args:
        model: compiled model with direct-drive muscles (``drive_muscles_directly``); owned by this plant.
        channel_muscles: for each channel, the names of the muscles it stimulates.
        physiology: the physiology settings.
    """

    channel_names: tuple[str, ...]
    measurement_names: tuple[str, ...]

    def __init__(
        self,
        model: mujoco.MjModel,
        channel_names: tuple[str, ...],
        channel_muscles: tuple[tuple[str, ...], ...],
        physiology: PhysiologyConfig,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.channel_names = channel_names
        self.channel_muscles = channel_muscles
        self.physiology = physiology
        self.stimulated_muscles = tuple(name for group in channel_muscles for name in group)
        self.muscle_names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu))
        self._stimulated_ids = actuator_ids(model, self.stimulated_muscles)
        ids = np.asarray(self._stimulated_ids)
        contiguous = ids.size > 0 and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size))
        self._ctrl_index: slice | np.ndarray = slice(int(ids[0]), int(ids[0]) + ids.size) if contiguous else ids
        """Where the stimulated muscles' controls are in ``data.ctrl``: a slice when they are contiguous (a view
        write, the hot path's cheapest)."""
        self._channel_of_muscle = np.array([c for c, group in enumerate(channel_muscles) for _ in group])
        n_ch, n_stim = len(channel_names), len(self.stimulated_muscles)
        curves = physiology.recruitment
        curves = curves if isinstance(curves, tuple) else (curves,) * n_ch
        if len(curves) != n_ch:
            raise ValueError(f"recruitment has {len(curves)} curves for {n_ch} channels")
        self._threshold = np.array([c.threshold for c in curves])
        self._saturation = np.array([c.saturation for c in curves])
        smooth = np.array([c.shape == "smoothstep" for c in curves])
        self._smooth = smooth if smooth.any() else None
        fraction = physiology.recruitable_fraction
        self._fraction = np.broadcast_to(np.asarray(fraction, dtype=np.float64), (n_stim,)).copy()
        if np.any(self._fraction <= 0) or np.any(self._fraction > 1):
            raise ValueError(f"recruitable_fraction must be in (0, 1], got {fraction}")
        three_cc = physiology.three_compartment
        self.fatigue: FatigueModel = make_fatigue(
            physiology.fatigue,
            n_stim,
            riener=physiology.riener,
            three_compartment=list(three_cc) if isinstance(three_cc, tuple) else three_cc,
        )
        self._activation = np.zeros(n_stim)
        self._mean_activation = np.zeros(n_stim)
        self._zeros, self._ones = np.zeros(model.nu), np.ones(model.nu)
        self._timestep_s = float(model.opt.timestep)
        self._span_cache: dict[tuple[int, float], tuple[tuple[int, ...], np.ndarray]] = {}
        self._fatigue_scale = self._fraction if physiology.fatigue_drive == "muscle" else np.ones(n_stim)
        self.time_s = 0.0
        self.span_readings: list[tuple[float, float]] | None = None
        """``None``, or a list the plant appends ``(time s, first measured value)`` to at each span's end: what a
        sensor sampling within a control period would see (``fesrl.plants.sensing.Sensing.read_arm``)."""

    @property
    def timestep_s(self) -> float:
        """The MuJoCo physics step in s (``model.opt.timestep``): ``apply`` advances whole steps of it."""
        return self._timestep_s

    # --- subclass hooks -------------------------------------------------------------------------------------
    def _measure_values(self) -> np.ndarray:
        raise NotImplementedError

    def _set_initial_state(self, rng: np.random.Generator | None, target: float | None) -> None:
        """Set ``self.data`` to the initial state: the default if ``rng`` is None, else a random one."""
        raise NotImplementedError

    # --- Plant protocol -------------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, randomize: bool, target: float | None = None) -> Measurement:
        mujoco.mj_resetData(self.model, self.data)
        self._set_initial_state(rng if randomize else None, target)
        mujoco.mj_forward(self.model, self.data)
        self._activation[:] = 0.0
        self._mean_activation[:] = 0.0
        fitness = None
        if randomize and self.physiology.fatigue is not None and self.physiology.random_initial_fitness < 1.0:
            fitness = rng.uniform(self.physiology.random_initial_fitness, 1.0, size=len(self.stimulated_muscles))
        self.fatigue.reset(fitness)
        self.time_s = 0.0
        return self._measurement()

    def apply(self, stimulation: np.ndarray, dt_s: float) -> Measurement:
        recruited = recruit_channels(stimulation, self._threshold, self._saturation, self._smooth)
        target = recruited[self._channel_of_muscle]
        tau = self.physiology.activation_time_constant_s
        n_steps = max(1, round(dt_s / self._timestep_s))
        start = self._activation
        self._mean_activation, self._activation = advance_activation(start, target, n_steps * self._timestep_s, tau)
        fitness = self.fatigue.fitness
        new_fitness = self.fatigue.step(self._fatigue_scale * self._mean_activation, dt_s)
        # Unstimulated muscles keep ctrl = 0 (zeroed at reset): only the stimulated ones are written.
        force_scale = self._fraction * fitness
        spans, mean_weights = self._spans(n_steps, tau)
        readings = self.span_readings
        if len(spans) == 1:
            self.data.ctrl[self._ctrl_index] = force_scale * self._mean_activation
            mujoco.mj_step(self.model, self.data, nstep=n_steps)
        else:  # the exact mean activation of each span, all at once: target + (start - target) * weight
            controls = force_scale * (target + np.multiply.outer(mean_weights, start - target))
            done = 0
            for steps, control in zip(spans, controls, strict=True):
                self.data.ctrl[self._ctrl_index] = control
                mujoco.mj_step(self.model, self.data, nstep=steps)
                done += steps
                if readings is not None and done < n_steps:  # the period's end is the measurement itself
                    readings.append((self.time_s + done * self._timestep_s, float(self._measure_values()[0])))
        self.time_s += n_steps * self._timestep_s
        return self._measurement(new_fitness)

    def _spans(self, n_steps: int, tau_s: float) -> tuple[tuple[int, ...], np.ndarray]:
        """``n_steps`` physics steps as spans of at most ``ACTIVATION_STEP_S`` each (as equal as whole steps allow),
        and each span's weight ``w`` of the mean activation ``target + (start - target) * w`` under a target held
        from the period's start (``fesrl.physiology.activation``); cached per period length and ``T_a``."""
        cached = self._span_cache.get((n_steps, tau_s))
        if cached is None:
            count = max(1, math.ceil(n_steps * self._timestep_s / ACTIVATION_STEP_S - 1e-9))
            base, extra = divmod(n_steps, count)
            spans = tuple(base + (1 if k < extra else 0) for k in range(count))
            weights, remaining = [], 1.0  # remaining: the start's offset left at the span's start
            for steps in spans:
                span_s = steps * self._timestep_s
                weights.append(remaining * tau_s / span_s * (1.0 - math.exp(-span_s / tau_s)))
                remaining *= math.exp(-span_s / tau_s)
            cached = self._span_cache[(n_steps, tau_s)] = (spans, np.array(weights))
        return cached

    def close(self) -> None:
        return None

    def _measurement(self, stimulated_fitness: np.ndarray | None = None) -> Measurement:
        activation, fitness = self._zeros.copy(), self._ones.copy()
        activation[self._stimulated_ids] = self._fraction * self._mean_activation
        fitness[self._stimulated_ids] = self.fatigue.fitness if stimulated_fitness is None else stimulated_fitness
        return Measurement(self.time_s, self._measure_values(), activation, fitness, -self.data.actuator_force)
