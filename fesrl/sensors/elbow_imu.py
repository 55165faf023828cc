"""The elbow angle from two BNO055s (``ElbowImu``): alignment, reads, and a background reader whose newest angle a
control loop takes with its age (``latest``)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

from fesrl.sensors.bno055 import Bno055, SensorError, SensorTimeout
from fesrl.sensors.elbow_angle import AngleReading, ElbowAlignment, align

T = TypeVar("T")


SETUP_ATTEMPTS = 3
"""Tries of one setup read (alignment samples, the reader's first reading) that times out: the timeout is short
(a few control ticks) so that the control loop's reads can be retried; setup has time to try again."""


def retrying(read: Callable[[], T], attempts: int = SETUP_ATTEMPTS) -> T:
    """``read()``, tried again after a ``SensorTimeout`` up to ``attempts`` times in all (the last one raises)."""
    for _ in range(attempts - 1):
        try:
            return read()
        except SensorTimeout:
            continue
    return read()


class ElbowImu:
    """Elbow angle from two BNO055s (upper arm, forearm) and an ``ElbowAlignment``.

    ``read()`` asks both sensors now. ``start()`` runs a background reader that keeps the newest reading;
    ``latest()`` returns it with its age so a control loop can refuse stale data. A timed-out read is retried
    (counted in ``timeouts``; the reading just ages); a reader that failed otherwise makes ``latest()`` raise.
    """

    def __init__(self, upper: Bno055, forearm: Bno055, alignment: ElbowAlignment | None = None) -> None:
        self.upper, self.forearm, self.alignment = upper, forearm, alignment
        self._lock = threading.Lock()
        self._io_lock = threading.Lock()
        """Serialises port access between ``read()`` callers and the background reader."""
        self._latest: AngleReading | None = None
        self._error: SensorError | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.timeouts = 0
        """Background reads that timed out and were retried."""
        self.longest_read_s = 0.0
        """The longest background read of both sensors, in s (long: the sensors or their link answered late)."""
        self.longest_gap_s = 0.0
        """The longest time between two new background readings, in s (long with short reads: the reader thread
        itself was held up)."""
        self._last_new_s = time.monotonic()
        """When the reader last kept a new reading (or the diagnostics restarted), monotonic s."""

    def reset_stats(self) -> None:
        """Restart the reader's diagnostics (``longest_read_s``, ``longest_gap_s``), the gap counted from now."""
        self.longest_read_s = self.longest_gap_s = 0.0
        self._last_new_s = time.monotonic()

    @classmethod
    def from_ports(
        cls, upper_port: str, forearm_port: str, alignment: ElbowAlignment | None = None, **kwargs: Any
    ) -> ElbowImu:
        """Two ``Bno055`` named ``upper_arm`` and ``forearm``; ``kwargs`` (``timeout_s``, ...) go to both."""
        upper = Bno055(upper_port, name="upper_arm", **kwargs)
        return cls(upper, Bno055(forearm_port, name="forearm", **kwargs), alignment)

    def open(self) -> None:
        """Open and configure both sensors (each tried again after a timeout: ``retrying``)."""
        try:
            retrying(self.upper.open)
            retrying(self.forearm.open)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Stop the reader and close both ports."""
        self.stop()
        self.upper.close()
        self.forearm.close()

    def __enter__(self) -> ElbowImu:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read_quaternions(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(upper, forearm, time s): orientations read one after the other, time the midpoint of both reads."""
        with self._io_lock:
            start = time.monotonic()
            q_upper = self.upper.read_quaternion()
            q_forearm = self.forearm.read_quaternion()
            return q_upper, q_forearm, 0.5 * (start + time.monotonic())

    def collect_static(self, n_samples: int, interval_s: float = 0.01) -> np.ndarray:
        """``(n_samples, 2, 4)`` orientation pairs for alignment, one every ``interval_s`` s (held still); a read
        that times out is retried (``SETUP_ATTEMPTS``)."""
        samples = np.empty((n_samples, 2, 4))
        for i in range(n_samples):
            samples[i, 0], samples[i, 1], _ = retrying(self.read_quaternions)
            time.sleep(interval_s)
        return samples

    def align(
        self, reference_angle_deg: float, *, n_samples: int = 50, axis: Sequence[float] = (0.0, 0.0, 1.0)
    ) -> ElbowAlignment:
        """Single-pose alignment at a known flexion (deg); keeps and returns it.

        For the two-pose variant, call ``collect_static`` at each pose and ``elbow_angle.align_two_pose``.
        """
        self.alignment = align(self.collect_static(n_samples), reference_angle_deg, axis)
        return self.alignment

    def read(self) -> AngleReading:
        """The elbow angle now.

        Raises:
            SensorError: without a alignment; otherwise as ``Bno055.read_quaternion``.
        """
        if self.alignment is None:
            raise SensorError("ElbowImu has no alignment: call align() or pass an ElbowAlignment")
        q_upper, q_forearm, time_s = self.read_quaternions()
        return AngleReading(float(self.alignment.angle_deg(q_upper, q_forearm)), time_s, q_upper, q_forearm)

    # -- background reader --------------------------------------------------------------------------------------

    def start(self, rate_hz: float = 100.0) -> None:
        """Read in a daemon thread at up to ``rate_hz`` (the chip's fusion rate is 100 Hz)."""
        if self._thread is not None:
            return
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        first = retrying(self.read)  # fail here, in the caller's thread, if the setup is wrong
        self._stop.clear()
        with self._lock:
            self._latest, self._error = first, None
        self._thread = threading.Thread(target=self._run, args=(1.0 / rate_hz,), name="elbow-imu", daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        next_s = self._last_new_s = time.monotonic()
        while not self._stop.is_set():
            started_s = time.monotonic()
            try:
                reading = self.read()
            except SensorTimeout:
                # One late answer (a loaded host, a busy chip) is not fatal: the reading ages, and the control
                # loop's staleness limit decides. A lost port or a chip error is.
                self.timeouts += 1
                continue
            except SensorError as exc:
                with self._lock:
                    self._error = exc
                return
            with self._lock:
                self._latest = reading
            now_s = time.monotonic()
            self.longest_read_s = max(self.longest_read_s, now_s - started_s)
            self.longest_gap_s = max(self.longest_gap_s, now_s - self._last_new_s)
            self._last_new_s = now_s
            next_s = max(next_s + period_s, time.monotonic())
            self._stop.wait(next_s - time.monotonic())

    def stop(self) -> None:
        """Stop the background reader (no-op if none)."""
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=1.0)

    def latest(self) -> tuple[AngleReading | None, float]:
        """The newest background reading and its age, s (``None, inf`` before the first).

        Raises:
            SensorError: (the same class) if the background reader stopped on an error.
        """
        with self._lock:
            reading, error = self._latest, self._error
        if error is not None:
            raise type(error)(f"background reader stopped: {error}") from error
        if reading is None:
            return None, math.inf
        return reading, time.monotonic() - reading.time_s
