"""Stimulator driver errors: each carries a one-line message naming the driver, the port and what failed."""

from __future__ import annotations


class StimulatorError(RuntimeError):
    """A stimulator command failed; the message is one line naming the driver, the port and what failed."""


class StimulatorTimeout(StimulatorError):
    """No answer within ``timeout_s``, or a write blocked that long."""


class StimulatorNak(StimulatorError):
    """The device rejected a command (error ack, result code, UnknownCommand)."""


class StimulatorFault(StimulatorError):
    """The device stopped stimulating on its own (RehaStim 2 StimulationError, or it restarted)."""


class DeviceLost(StimulatorError):
    """The serial port failed (unplugged, closed); the driver cannot be used again."""


class SessionLimitReached(StimulatorError):
    """``max_session_s`` of stimulation (time with any channel above 0 mA) is used up; stimulation was stopped."""


class DeadmanStop(StimulatorError):
    """The control loop sent no update within ``deadman_s``; the driver's supervisor stopped stimulation (the device
    acknowledged the stop)."""


EMERGENCY_SWITCH = "USE THE STIMULATOR'S HARDWARE EMERGENCY SWITCH NOW"
"""What the operator must do when a stop was not acknowledged: the host can no longer prove the current is off."""


class StopUnconfirmed(StimulatorError):
    """A stop was sent (and retried) but the device never acknowledged it, or the port was lost while stimulating:
    stimulation may still be on. The message ends with ``EMERGENCY_SWITCH``."""

    stop_unconfirmed = True
    """Read by layers that must not import the drivers (``fesrl.plants.hardware``) to tell this error apart."""


class StimulatorStateError(StimulatorError):
    """A call in the wrong state: ``set_intensity`` before ``start()``, or after ``close()``."""


def one_line(text: object) -> str:
    """``text`` with all whitespace (newlines included) collapsed to single spaces."""
    return " ".join(str(text).split())
