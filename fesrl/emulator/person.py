"""A preset person behind ``fesrl emulate`` (``stimulator.emulator.person=...``): which ``Person`` it is, how the
device's current becomes that person's normalised intensity, and its sensing imperfections on the protocol path.

Pure (no threads, no ptys, time passed in); ``fesrl.emulator.command.EmulatedArm`` steps it at the emulator's rate.

- The person: ``person=<name> person.seed=K`` composes ``fesrl/configs/person/<name>.yaml``; ``served_person`` reads
  the same file (``preset_values``, its ``defaults`` merged) and draws through the same code
  (``person_from_mapping``, ``fesrl.plants.population.draw_person_values``), so person K of the population is the
  same ``Person`` here as in ``scenario=real stimulator=sim person=population person.seed=K``.
- Current to intensity: the client maps intensity ``u`` in (0, 1] linearly onto ``current_min_ma..current_max_ma``
  at a fixed pulse width (``fesrl.stim.current.intensity_to_current_ma``); ``intensity_from_output`` inverts it,
  so the arm is ``ArmPlant("vertical", person)`` fed ``u``, with the person's own recruitment curve over ``u``.
- Imperfections (``person.sensing``), all on the emulator's simulation clock (steps of ``step_s``, not wall time):
  the stimulation ``u`` is held ``delay_s`` (rounded to simulation steps) before it acts, then scaled
  by ``fesrl.plants.sensing.efficacy_gain`` of the time since the first stimulation-on (the simulated session uses
  the time into each episode; a session's electrodes drift across episodes); white noise and a random-walk bias
  (``fesrl.plants.sensing.Sensing.sense``) go on the served elbow angle at every simulation step, so every IMU read
  (100 Hz, ``scenario.sensor.rate_hz``, slower than the 250 Hz simulation) sees fresh noise of the person's RMS.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from fesrl.emulator.stimulator import ChannelOutput
from fesrl.plants.person import Person, person_from_mapping, preset_values
from fesrl.plants.sensing import Sensing, SensingSettings, efficacy_gain
from fesrl.stim.current import CurrentRange


def check_person_seed(seed: object) -> int:
    """``seed`` if it is an integer >= 0 (``stimulator.emulator.person_seed``), else ``ValueError``."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"person_seed={seed!r} must be an integer >= 0")
    return int(seed)


def served_person(name: str, seed: int) -> Person:
    """The ``Person`` of preset ``name`` (``fesrl/configs/person/<name>.yaml``); a preset with a ``population``
    block is its person ``seed``, as ``person=<name> person.seed=<seed>`` gives. Raises ``ValueError``."""
    if not isinstance(name, str):
        raise ValueError(f"person={name!r} must be a person preset name (nominal, population) or null")
    values = preset_values(name)
    if "population" in values or "seed" in values:
        values = {**values, "seed": check_person_seed(seed)}
    return person_from_mapping(values)


def intensity_from_output(output: ChannelOutput, current_range: CurrentRange) -> float:
    """The normalised intensity ``u`` in [0, 1] the client sent, from what the channel delivers (pure).

    The client sends ``current_min_ma + u * (current_max_ma - current_min_ma)`` mA (rounded down to the device's
    step) at ``current_range.pulse_width_us``. A pulse of another width counts by its charge: ``current_ma *
    pulse_width_us / current_range.pulse_width_us`` mA at the range's width (as
    ``fesrl.emulator.command.recruitment_drive`` does at its reference width). Inactive output: 0. Frequency is
    ignored (fused tetanus, 30-50 Hz).

    Args:
        output: the channel's output (current in mA, pulse width in us).
        current_range: the client's current range of this channel (mA, mA, us; ``pulse_width_us`` > 0).
    """
    if not output.active:
        return 0.0
    current_ma = output.current_ma * output.pulse_width_us / current_range.pulse_width_us
    span_ma = current_range.current_max_ma - current_range.current_min_ma
    if span_ma <= 0.0:  # a one-current range: every non-zero intensity is that current
        return 1.0 if current_ma >= current_range.current_min_ma else 0.0
    return float(np.clip((current_ma - current_range.current_min_ma) / span_ma, 0.0, 1.0))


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
        ``stimulated_s`` s since the first stimulation-on (``None``: none yet, gain 1), within [0, 1]."""
        self._queue.append(float(intensity))
        delayed = self._queue.popleft()
        if not self.settings.gain_drift_per_min or stimulated_s is None:
            return delayed
        return float(np.clip(delayed * efficacy_gain(stimulated_s, self.settings.gain_drift_per_min), 0.0, 1.0))

    def sense(self, angle_deg: float) -> float:
        """The elbow angle the IMUs serve, in deg: ``angle_deg`` plus this step's noise and bias."""
        return float(self._angle.sense(np.array([angle_deg]), 0, self._rng)[0])
