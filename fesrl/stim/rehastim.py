"""RehaStim 1 and RehaStim 2 drivers over pyserial: acks with timeouts, keep-alive, and a stop on every exit path.

Every ``set_intensity`` goes through the ``SafetyGate`` (clamp, NaN to 0, slew) and then the channel's current range
(the device model, ``fesrl.stim.pulses.stimulus_pulses``) before any byte is written. Every command's answer is
awaited for ``timeout_s``; a missing answer, a rejection, a device fault or a serial error raises a
``StimulatorError`` subclass with a one-line message, after the driver has tried to send a stop. ``close()`` (and
leaving the ``with`` block) always sends a stop. RehaStim 1 has no device watchdog: if this process dies, only the
host can stop it, so wrap the session in ``stop_on_signals``. RehaStim 2 stops by itself 1.2 s after the last
packet; a background thread sends ``Watchdog`` packets while stimulating.

Example::

    with make_stimulator("rehastim2", port="/dev/ttyUSB0", channels=(1, 2), current_ranges=cals) as stim:
        with stop_on_signals(stim):
            stim.start()
            currents_ma = stim.set_intensity(np.array([0.2, 0.0]))
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from fesrl.stim.current import CurrentRange
from fesrl.stim.errors import (
    DeviceLost,
    SessionLimitReached,
    StimulatorError,
    StimulatorFault,
    StimulatorNak,
    StimulatorStateError,
    StimulatorTimeout,
)
from fesrl.stim.limits import StimulationLimits
from fesrl.stim.rehastim1 import RehaStim1
from fesrl.stim.rehastim2 import RehaStim2
from fesrl.stim.signals import stop_on_signals
from fesrl.stim.stimulator import Stimulator

__all__ = [
    "DeviceLost", "RehaStim1", "RehaStim2", "SessionLimitReached", "Stimulator", "StimulatorError",
    "StimulatorFault", "StimulatorNak", "StimulatorStateError", "StimulatorTimeout", "make_stimulator",
    "stop_on_signals",
]  # fmt: skip
_KINDS: dict[str, type[Stimulator]] = {"rehastim1": RehaStim1, "rehastim2": RehaStim2}


def stimulator_class(kind: str) -> type[Stimulator]:
    """The driver class of ``kind`` (``'rehastim1'`` or ``'rehastim2'``); raises ``ValueError`` for another."""
    if kind not in _KINDS:
        raise ValueError(f"unknown stimulator kind {kind!r}; expected one of {sorted(_KINDS)}")
    return _KINDS[kind]


def make_stimulator(kind: str, **settings: Any) -> Stimulator:
    """A connected driver: ``kind`` is ``'rehastim1'`` or ``'rehastim2'``; ``settings`` are ``Stimulator``'s.

    ``current_ranges`` may be mappings of ``CurrentRange`` fields and ``limits`` a mapping of
    ``StimulationLimits`` fields (as from a config file).

    Raises:
        ValueError: an unknown ``kind``.
    """
    if kind not in _KINDS:
        raise ValueError(f"unknown stimulator kind {kind!r}; expected one of {sorted(_KINDS)}")
    cals = [c if isinstance(c, CurrentRange) else CurrentRange(**c) for c in settings.pop("current_ranges")]
    limits = settings.get("limits")
    if isinstance(limits, Mapping):
        fields = {k: tuple(v) if isinstance(v, Sequence) and not isinstance(v, str) else v for k, v in limits.items()}
        settings["limits"] = StimulationLimits(**fields)
    return _KINDS[kind](current_ranges=cals, **settings)
