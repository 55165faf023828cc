"""Python's cyclic garbage collector kept out of a real-time hardware episode.

A full collection of the oldest generation holds the interpreter lock while it scans every tracked object. With
torch, MuJoCo and Hydra loaded a session process tracks a quarter of a million objects, and one such collection
stops the control loop and the IMU reader thread together for about as long as the angle's staleness limit
(``docs/realtime.md``): the loop wakes late and the newest angle is stale at the same tick. Reference counting frees
almost everything an episode allocates; only reference cycles need the collector, and they can wait for the episode
boundary, when stimulation is off.
"""

from __future__ import annotations

import gc
import time
from typing import Any


class CollectorPauses:
    """Counts the collections that run while it is installed and keeps the longest one's duration (s)."""

    def __init__(self) -> None:
        self.collections = 0
        self.longest_s = 0.0
        self._started_s: float | None = None
        self._installed = False

    def install(self) -> None:
        if not self._installed:
            gc.callbacks.append(self._callback)
            self._installed = True

    def remove(self) -> None:
        if self._installed:
            gc.callbacks.remove(self._callback)
            self._installed = False

    def reset(self) -> None:
        self.collections, self.longest_s = 0, 0.0

    def _callback(self, phase: str, info: dict[str, Any]) -> None:
        del info
        if phase == "start":
            self._started_s = time.perf_counter()
        elif self._started_s is not None:
            self.collections += 1
            self.longest_s = max(self.longest_s, time.perf_counter() - self._started_s)
            self._started_s = None


class CollectorHold:
    """Holds the collector off for the length of a hardware episode.

    ``hold()`` collects once (the caller has stopped stimulation), freezes the survivors so that no later collection
    scans them, and turns automatic collection off. ``release()`` puts
    everything back as it was (automatic collection on again if it was on). Both are idempotent. Collections that
    still run during a hold (an explicit ``gc.collect()``) are counted in ``pauses``.
    """

    def __init__(self) -> None:
        self.pauses = CollectorPauses()
        self._held = False
        self._was_enabled = True

    def hold(self) -> None:
        if self._held:
            gc.unfreeze()  # a new episode without a release between: collect what the last one left too
        else:
            self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._held = True
        self.pauses.install()

    def release(self) -> None:
        if not self._held:
            return
        self._held = False
        self.pauses.remove()
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
