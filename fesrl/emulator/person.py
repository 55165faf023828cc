"""A preset person behind ``fesrl emulate`` (``stimulator.emulator.person=...``): which ``Person`` it is, how the
device's pulses become that person's stimulation, and its sensing imperfections on the protocol path.

Pure (no threads, no ptys, time passed in); ``fesrl.emulator.command.EmulatedArm`` steps it at the emulator's rate.

- The person: ``person=<name> person.seed=K`` composes ``fesrl/configs/person/<name>.yaml``; ``served_person`` reads
  the same file (``preset_values``, its ``defaults`` merged) and draws through the same code
  (``person_from_mapping``, ``fesrl.plants.population.draw_person_values``), so person K of the population is the
  same ``Person`` here as in ``scenario=real stimulator=sim person=population person.seed=K``.
- Pulses to stimulation: what the channel delivers (mA, us) is the intensity of the person's recruitment curves
  with the same strength on the person's own reference channel (``pulse_intensity``:
  ``fesrl.physiology.strength_duration.equivalent_intensity`` with ``person.stimulus``), the mapping the simulated
  session's device path uses (``fesrl.envs.stimulation.SimulatedStimulator``). The client's configured current
  range plays no part: a person answers the current and pulse width it receives, whatever the client meant by them.
- Imperfections (``person.sensing``), all on the emulator's simulation clock (steps of ``step_s``, not wall time):
  the stimulation is held ``delay_s`` (rounded to simulation steps) before it acts, then scaled by
  ``fesrl.plants.sensing.efficacy_gain`` of the seconds stimulated so far in the session (a simulated session's
  person counts them the same way, across its episodes: ``fesrl.plants.sensing.DriftClock``), within [0, 1]
  (below the reference's intensity 0 recruits nothing, so it is 0); white noise and a random-walk bias
  (``fesrl.plants.sensing.Sensing.sense``) go on the served elbow angle at every simulation step, so every IMU read
  (100 Hz, ``scenario.sensor.rate_hz``, slower than the 250 Hz simulation) sees fresh noise of the person's RMS.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from fesrl.emulator.stimulator import ChannelOutput
from fesrl.physiology.strength_duration import StimulusReference, equivalent_intensity
from fesrl.plants.person import Person, person_from_mapping, preset_values
from fesrl.plants.sensing import Sensing, SensingSettings, efficacy_gain


def check_person_seed(seed: object) -> int:
    """``seed`` if it is an integer >= 0 (``stimulator.emulator.person_seed``), else ``ValueError``."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"person_seed={seed!r} must be an integer >= 0")
    return int(seed)


def served_person(name: str, seed: int) -> Person:
    """The ``Person`` of preset ``name`` (``fesrl/configs/person/<name>.yaml``); a preset with a ``population``
    block is its person ``seed``, as ``person=<name> person.seed=<seed>`` gives. Raises ``ValueError``."""
    if not isinstance(name, str):
        raise ValueError(f"person={name!r} must be a person preset name (nominal, population)")
    values = preset_values(name)
    if "population" in values or "seed" in values:
        values = {**values, "seed": check_person_seed(seed)}
    return person_from_mapping(values)


def pulse_intensity(output: ChannelOutput, reference: StimulusReference) -> float:
    """The intensity of the person's recruitment curves that a channel's output stands for (pure).

    ``equivalent_intensity(current_ma, pulse_width_us, reference)``: at the reference's pulse width the linear map
    ``(current_ma - current_min_ma) / (current_max_ma - current_min_ma)``; at another width the current with the
    same strength there (``I * PW / (PW + chronaxie)``). Inactive output is 0 mA: negative, below the reference's
    intensity 0, which recruits nothing. Not clipped (``ServedImperfections.deliver`` clips). Frequency is ignored
    (fused tetanus, 30-50 Hz).

    Args:
        output: the channel's output (current in mA, pulse width in us).
        reference: the person's reference channel and chronaxie (``person.stimulus``).
    """
    current_ma = output.current_ma if output.active else 0.0
    return float(equivalent_intensity(current_ma, output.pulse_width_us, reference))


def delay_samples(delay_s: float, step_s: float) -> int:
    """Simulation steps of ``step_s`` s in a delay of ``delay_s`` s, rounded."""
    return round(delay_s / step_s)


class ServedImperfections:
    """One person's ``SensingSettings`` on the protocol path, stepped every ``step_s`` s (see the module doc).

    Args:
        settings: the person's sensing settings.
        step_s: the emulator's simulation step, in s.
        seed: seeds the angle's noise and bias (``numpy.random.default_rng(seed)``).
    """

    def __init__(self, settings: SensingSettings, step_s: float, seed: int) -> None:
        self.settings = settings
        self.delay_s = delay_samples(settings.delay_s, step_s) * step_s
        self._queue: deque[float] = deque([0.0] * delay_samples(settings.delay_s, step_s))
        self._angle = Sensing(settings, channels=1, dt_s=step_s)
        self._rng = np.random.default_rng(seed)

    def deliver(self, intensity: float, stimulated_s: float | None) -> float:
        """What reaches the muscles this step: ``intensity`` of ``delay_s`` ago, times the efficacy after
        ``stimulated_s`` s of stimulation so far (``None`` or 0: none yet, gain 1), within [0, 1] (a negative
        intensity, below the reference's 0, is 0: it recruits nothing, as the recruitment curve makes of it)."""
        self._queue.append(float(intensity))
        delayed = self._queue.popleft()
        if self.settings.gain_drift_per_min and stimulated_s is not None:
            delayed *= efficacy_gain(stimulated_s, self.settings.gain_drift_per_min)
        return float(min(max(delayed, 0.0), 1.0))

    def sense(self, angle_deg: float) -> float:
        """The elbow angle the IMUs serve, in deg: ``angle_deg`` plus this step's noise and bias."""
        return float(self._angle.sense(np.array([angle_deg]), 0, self._rng)[0])
