"""MCAP episode logs, the writer: one file per episode, JSON messages with JSON schemas (plottable in Foxglove).

Topics, one message each per control step, all sharing the step's ``sequence`` number:
``/fes/state``, ``/fes/stimulation``, ``/fes/muscle``, ``/fes/reward``; plus ``/fes/sensor`` for raw
hardware readings at their own rate. Log and publish times are the episode time in integer nanoseconds.
Run settings (scenario, controller, seed, resolved config as a YAML string) go in a metadata record
named ``fesrl``. The reader is ``fesrl.logging.mcap_read``.

Crash safety: the mcap ``Writer`` keeps the open chunk in memory, so after ``kill -9`` everything since
the last finished chunk is lost. ``EpisodeWriter`` therefore closes the chunk and flushes the file to
the OS once the chunk is older than ``max_chunk_age_s`` of wall-clock time (checked at each write), and
``read_episode`` recovers a file without a summary by streaming it until the truncated record. A step is
safe once a later write (or ``flush()``) finds its chunk older than the limit, so the 1 s promise holds
while the loop writes at 2 Hz or more. Size overhead against one 1 MiB zstd chunk per 20 s (3000 steps of
2 channels and 6 muscles, random values): +1 % at 50 Hz, +18 % at 10 Hz; fixed 4 KiB chunks +30 %, no
compression +180 %.

Signal safety: a step, a sensor reading, a flush and the summary are each written ``uninterrupted``
(``fesrl.termination``): a SIGTERM or Ctrl-C raised between two of mcap's writes would lose the chunk in
progress (mcap empties its chunk buffer before the chunk reaches the file) or tear a record or a step.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from mcap.writer import CompressionType, Writer

from fesrl.termination import uninterrupted

STATE_TOPIC = "/fes/state"
STIMULATION_TOPIC = "/fes/stimulation"
MUSCLE_TOPIC = "/fes/muscle"
REWARD_TOPIC = "/fes/reward"
SENSOR_TOPIC = "/fes/sensor"
STEP_TOPICS = (STATE_TOPIC, STIMULATION_TOPIC, MUSCLE_TOPIC, REWARD_TOPIC)
METADATA_NAME = "fesrl"
DEFAULT_MAX_CHUNK_AGE_S = 0.5
"""Half the 1 s recovery promise, leaving room for a control period between the age check and a write."""
DEFAULT_CHUNK_SIZE_BYTES = 1024 * 1024
"""mcap's default (uncompressed bytes): in real time the age limit closes chunks long before."""
NS_PER_S = 1_000_000_000
_COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def _numbers(n: int, item_type: str = "number") -> dict[str, Any]:
    return {"type": "array", "items": {"type": item_type}, "minItems": n, "maxItems": n}


def _number_map(keys: Sequence[str]) -> dict[str, Any]:
    return {"type": "object", "properties": {k: {"type": "number"} for k in keys}, "required": list(keys)}


def _object_schema(properties: dict[str, Any]) -> bytes:
    schema = {"type": "object", "properties": {"time_s": {"type": "number"}, **properties}}
    schema["required"] = list(schema["properties"])
    return json.dumps(schema).encode()


@dataclass(frozen=True)
class _Layout:
    """Field names fixed by the first step; later steps must match them."""

    measured: tuple[str, ...]
    channels: tuple[str, ...]
    muscles: tuple[str, ...]
    reward_terms: tuple[str, ...]
    has_current: bool
    has_pulse_width: bool = False

    def schemas(self) -> dict[str, bytes]:
        n_ch, n_mus = len(self.channels), len(self.muscles)
        stim = {"requested": _numbers(n_ch), "applied": _numbers(n_ch), "channel_names": _numbers(n_ch, "string")}
        if self.has_current:
            stim["current_ma"] = _numbers(n_ch)
        if self.has_pulse_width:
            stim["pulse_width_us"] = _numbers(n_ch)
        muscle = {"muscle_names": _numbers(n_mus, "string")} | {
            k: _numbers(n_mus) for k in ("activation", "fitness", "force_n")
        }
        return {
            STATE_TOPIC: _object_schema({"measured": _number_map(self.measured), "target": {"type": "number"}}),
            STIMULATION_TOPIC: _object_schema(stim),
            MUSCLE_TOPIC: _object_schema(muscle),
            REWARD_TOPIC: _object_schema({"total": {"type": "number"}, "terms": _number_map(self.reward_terms)}),
        }


class LiveSink(Protocol):
    """What ``EpisodeWriter`` tees its log to (``fesrl.live.LiveView``); both calls must return at once."""

    def register(self, topic: str, schema_name: str, schema: bytes) -> None: ...

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None: ...


def _floats(values: Sequence[float] | np.ndarray) -> list[float]:
    return [float(v) for v in values]


class EpisodeWriter:
    """Writes one episode to an MCAP file; use as a context manager or call ``close()``.

    Args:
        path: Output file, overwritten; removed again if the header cannot be written.
        metadata: Run settings as strings (scenario, controller, seed, resolved config as YAML).
        max_chunk_age_s: Wall-clock age (s) after which the open chunk is closed and flushed to the OS at
            the next write; bounds what a SIGKILL can lose. ``math.inf`` leaves chunking to size alone.
        chunk_size_bytes: Uncompressed size (bytes) at which mcap closes a chunk regardless of age.
        compression: Chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
        clock: Wall-clock source in seconds (injectable for tests).
        tee: Also hands every schema and message to this sink (the live view, ``fesrl.live.LiveView``): the same
            JSON bytes, log time in ns; the file is written as without it.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, str] | None = None,
        *,
        max_chunk_age_s: float = DEFAULT_MAX_CHUNK_AGE_S,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        compression: str = "zstd",
        clock: Callable[[], float] = time.monotonic,
        tee: LiveSink | None = None,
    ) -> None:
        self._tee = tee
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSIONS)}, got {compression!r}")
        if not max_chunk_age_s > 0:
            raise ValueError(f"max_chunk_age_s must be positive, got {max_chunk_age_s}")
        metadata = dict(metadata or {})
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise TypeError("metadata keys and values must be str (serialise the config to YAML first)")
        self._max_chunk_age_s = max_chunk_age_s
        self._clock = clock
        self._layout: _Layout | None = None
        self._channel_ids: dict[str, int] = {}
        self._step = 0
        self._sensor_count = 0
        self._unflushed_since: float | None = None
        self._closed = False
        self._file = open(path, "wb")  # closed in close()
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size_bytes, compression=_COMPRESSIONS[compression])
            self._writer.start(library="fesrl")
            self._writer.add_metadata(METADATA_NAME, metadata)
            self._writer.flush()  # header and metadata reach the OS before the first step
        except BaseException:  # e.g. SIGTERM raised mid-header: leave no half-written file behind
            self._file.close()
            Path(path).unlink(missing_ok=True)
            raise

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def num_steps(self) -> int:
        """Number of steps written so far."""
        return self._step

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("EpisodeWriter is closed")

    def _register(self, topic: str, schema: bytes) -> None:
        name = "fesrl." + topic.rsplit("/", 1)[-1]
        schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=schema)
        self._channel_ids[topic] = self._writer.register_channel(topic, "json", schema_id)
        if self._tee is not None:
            self._tee.register(topic, name, schema)

    def _check_layout(self, layout: _Layout) -> None:
        if self._layout is None:
            self._layout = layout
            for topic, schema in layout.schemas().items():
                self._register(topic, schema)
        elif layout != self._layout:
            raise ValueError(f"step {self._step} changes the field layout: {layout} != {self._layout}")

    def _add(self, topic: str, time_s: float, sequence: int, message: dict[str, Any]) -> None:
        if not (math.isfinite(time_s) and time_s >= 0):
            raise ValueError(f"time_s must be finite and non-negative, got {time_s}")
        t_ns = round(time_s * NS_PER_S)
        data = json.dumps({"time_s": float(time_s), **message}).encode()
        self._writer.add_message(self._channel_ids[topic], t_ns, data, t_ns, sequence)
        if self._tee is not None:
            self._tee.publish(topic, t_ns, data)

    def write_step(
        self,
        time_s: float,
        *,
        measured: Mapping[str, float],
        target: float,
        requested: Sequence[float] | np.ndarray,
        applied: Sequence[float] | np.ndarray,
        channel_names: Sequence[str],
        activation: Sequence[float] | np.ndarray,
        fitness: Sequence[float] | np.ndarray,
        force_n: Sequence[float] | np.ndarray,
        muscle_names: Sequence[str],
        reward_total: float,
        reward_terms: Mapping[str, float],
        current_ma: Sequence[float] | np.ndarray | None = None,
        pulse_width_us: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Writes one control step on the four per-step topics.

        Args:
            time_s: Episode time (s), the log time of all four messages.
            measured: Measured plant quantities by name, e.g. ``elbow_angle_deg``, ``cadence_rpm``.
            target: Reference value for the tracked quantity (its unit).
            requested: Controller's stimulation intensity per channel, shape (C,).
            applied: Intensity after safety limits per channel, shape (C,).
            channel_names: Stimulation channel names, length C.
            activation: Muscle activation in [0, 1], shape (M,).
            fitness: Muscle fitness (1 = unfatigued) in [0, 1], shape (M,).
            force_n: Muscle force (N), shape (M,).
            muscle_names: Muscle names, length M.
            reward_total: Step reward (weighted sum of the terms).
            reward_terms: Reward terms by name.
            current_ma: Delivered current per channel (mA), hardware only, shape (C,).
            pulse_width_us: Delivered pulse width per channel (us, 0 where off), hardware only, shape (C,).
        """
        self._check_open()
        stim = {"requested": _floats(requested), "applied": _floats(applied)}
        if current_ma is not None:
            stim["current_ma"] = _floats(current_ma)
        if pulse_width_us is not None:
            stim["pulse_width_us"] = _floats(pulse_width_us)
        muscle = {"activation": _floats(activation), "fitness": _floats(fitness), "force_n": _floats(force_n)}
        for group, names in ((stim, channel_names), (muscle, muscle_names)):
            for key, values in group.items():
                if len(values) != len(names):
                    raise ValueError(f"{key} has {len(values)} entries for {len(names)} names")
        layout = _Layout(
            tuple(measured), tuple(channel_names), tuple(muscle_names), tuple(reward_terms), "current_ma" in stim,
            "pulse_width_us" in stim,
        )
        stim_msg = {**stim, "channel_names": list(channel_names)}
        muscle_msg = {**muscle, "muscle_names": list(muscle_names)}
        state = {"measured": {k: float(v) for k, v in measured.items()}, "target": float(target)}
        reward = {"total": float(reward_total), "terms": {k: float(v) for k, v in reward_terms.items()}}
        with uninterrupted():  # the schemas and all four topics or none, and no chunk lost to a signal
            self._check_layout(layout)
            for topic, message in zip(STEP_TOPICS, (state, stim_msg, muscle_msg, reward), strict=True):
                self._add(topic, time_s, self._step, message)
            self._step += 1
            self._maybe_flush()

    def write_sensor(self, time_s: float, values: Mapping[str, float]) -> None:
        """Writes one raw hardware reading on ``/fes/sensor``, at the sensor's own rate.

        Args:
            time_s: Episode time (s) of the reading.
            values: Readings by name with units in the names, e.g. ``imu_pitch_deg``, ``emg_mv``.
        """
        self._check_open()
        with uninterrupted():
            if SENSOR_TOPIC not in self._channel_ids:
                number_map = {"type": "object", "additionalProperties": {"type": "number"}}
                self._register(SENSOR_TOPIC, _object_schema({"values": number_map}))
            self._add(SENSOR_TOPIC, time_s, self._sensor_count, {"values": {k: float(v) for k, v in values.items()}})
            self._sensor_count += 1
            self._maybe_flush()

    def _maybe_flush(self) -> None:
        now = self._clock()
        if self._unflushed_since is None:
            self._unflushed_since = now
        elif now - self._unflushed_since >= self._max_chunk_age_s:
            self.flush()

    def flush(self) -> None:
        """Closes the open chunk and hands everything written so far to the OS (no fsync)."""
        with uninterrupted():
            self._writer.flush()
            self._unflushed_since = None

    def close(self) -> None:
        """Writes the summary (mcap ``finish()``) and closes the file; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            with uninterrupted():
                self._writer.finish()
        finally:
            self._file.close()
