"""MCAP episode logs, the reader: ``read_episode`` turns a file of ``fesrl.logging.mcap_log.EpisodeWriter`` back
into arrays, recovering the finished chunks of a file whose writer was killed (no summary) by streaming it until the
truncated record.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import MCAP0_MAGIC

from fesrl.logging.mcap_log import (
    METADATA_NAME,
    MUSCLE_TOPIC,
    REWARD_TOPIC,
    SENSOR_TOPIC,
    STATE_TOPIC,
    STEP_TOPICS,
    STIMULATION_TOPIC,
)

TRUNCATION_ERRORS = (McapError, ValueError, struct.error, EOFError, RuntimeError, zstandard.ZstdError)
"""What reading a file cut mid-record raises: whichever decoder meets the short bytes first (lz4 raises
``RuntimeError``)."""


class EpisodeLogError(Exception):
    """An episode log that cannot be read at all (not an MCAP file)."""


@dataclass(frozen=True, eq=False)
class Episode:
    """One logged episode, with read-only arrays. T steps, C stimulation channels, M muscles, S readings.

    Attributes:
        time_s: Episode time (s), (T,).
        measured: Measured quantities by name, e.g. ``elbow_angle_deg``, each (T,).
        target: Reference for the tracked quantity, (T,).
        requested, applied: Stimulation intensity from the controller and after safety limits, (T, C).
        channel_names: Stimulation channel names, length C.
        current_ma: Delivered current (mA), (T, C); None when not logged (simulation).
        pulse_width_us: Delivered pulse width (us, 0 where off), (T, C); None when not logged (simulation).
        activation, fitness, force_n: Muscle activation, fitness (1 = fresh) and force (N), (T, M).
        muscle_names: Muscle names, length M.
        reward_total: Step reward, (T,); reward_terms: its terms by name, each (T,).
        metadata: The ``fesrl`` metadata record (run settings).
        complete: False when the file had no summary (writer killed) and was recovered by streaming.
        sensor_time_s: Time (s) of the raw hardware readings, (S,).
        sensor: Raw readings by name, each (S,); NaN where a reading lacked that name.
    """

    time_s: np.ndarray
    measured: dict[str, np.ndarray]
    target: np.ndarray
    requested: np.ndarray
    applied: np.ndarray
    channel_names: tuple[str, ...]
    current_ma: np.ndarray | None
    activation: np.ndarray
    fitness: np.ndarray
    force_n: np.ndarray
    muscle_names: tuple[str, ...]
    reward_total: np.ndarray
    reward_terms: dict[str, np.ndarray]
    metadata: dict[str, str]
    complete: bool
    sensor_time_s: np.ndarray
    sensor: dict[str, np.ndarray]
    pulse_width_us: np.ndarray | None = None


def _frozen(values: Any, width: int | None = None) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    if width is not None:
        array = array.reshape(len(values), width)
    array.setflags(write=False)
    return array


_Records = tuple[list[tuple[str, int, bytes]], dict[str, str]]


def _read_indexed(path: Path) -> _Records:
    with open(path, "rb") as f:
        reader = make_reader(f)
        metadata = next((m.metadata for m in reader.iter_metadata() if m.name == METADATA_NAME), {})
        messages = [(c.topic, m.sequence, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    return messages, metadata


def _read_streaming(path: Path) -> _Records:
    messages: list[tuple[str, int, bytes]] = []
    metadata: dict[str, str] = {}
    with open(path, "rb") as f:
        try:  # the metadata record precedes the first chunk
            metadata = next((m.metadata for m in NonSeekingReader(f).iter_metadata() if m.name == METADATA_NAME), {})
        except TRUNCATION_ERRORS:
            pass
        f.seek(0)
        try:
            for _, c, m in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                messages.append((c.topic, m.sequence, m.data))
        except TRUNCATION_ERRORS:
            pass  # end of the recoverable data
    return messages, metadata


def read_episode(path: str | os.PathLike[str]) -> Episode:
    """Reads an episode log, recovering the finished chunks of a file whose writer was killed.

    Args:
        path: An MCAP file written by ``EpisodeWriter``.

    Returns:
        The episode with only the steps whose four per-step messages all arrived.

    Raises:
        EpisodeLogError: The file is not an MCAP file.
    """
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(len(MCAP0_MAGIC))
        f.seek(-min(len(MCAP0_MAGIC), os.path.getsize(path)), os.SEEK_END)
        tail = f.read()
    if head != MCAP0_MAGIC:
        raise EpisodeLogError(f"{path} is not an MCAP file (bad or missing magic bytes)")
    complete = tail == MCAP0_MAGIC and os.path.getsize(path) > len(MCAP0_MAGIC)
    try:
        messages, metadata = _read_indexed(path) if complete else _read_streaming(path)
    except TRUNCATION_ERRORS:
        complete = False
        messages, metadata = _read_streaming(path)
    steps: dict[int, dict[str, Any]] = {}
    sensor_msgs: list[dict[str, Any]] = []
    for topic, sequence, data in messages:
        if topic in STEP_TOPICS:
            steps.setdefault(sequence, {})[topic] = json.loads(data)
        elif topic == SENSOR_TOPIC:
            sensor_msgs.append(json.loads(data))
    rows = [steps[s] for s in sorted(steps) if len(steps[s]) == len(STEP_TOPICS)]
    state = [r[STATE_TOPIC] for r in rows]
    stim = [r[STIMULATION_TOPIC] for r in rows]
    muscle = [r[MUSCLE_TOPIC] for r in rows]
    reward = [r[REWARD_TOPIC] for r in rows]
    channel_names = tuple(stim[0]["channel_names"]) if rows else ()
    muscle_names = tuple(muscle[0]["muscle_names"]) if rows else ()
    n_ch, n_mus = len(channel_names), len(muscle_names)
    sensor_names = list(dict.fromkeys(k for m in sensor_msgs for k in m["values"]))
    sensor_msgs.sort(key=lambda m: m["time_s"])
    return Episode(
        time_s=_frozen([s["time_s"] for s in state]),
        measured={k: _frozen([s["measured"][k] for s in state]) for k in (state[0]["measured"] if rows else {})},
        target=_frozen([s["target"] for s in state]),
        requested=_frozen([s["requested"] for s in stim], n_ch),
        applied=_frozen([s["applied"] for s in stim], n_ch),
        channel_names=channel_names,
        current_ma=_frozen([s["current_ma"] for s in stim], n_ch) if rows and "current_ma" in stim[0] else None,
        pulse_width_us=(_frozen([s["pulse_width_us"] for s in stim], n_ch)
                        if rows and "pulse_width_us" in stim[0] else None),
        activation=_frozen([m["activation"] for m in muscle], n_mus),
        fitness=_frozen([m["fitness"] for m in muscle], n_mus),
        force_n=_frozen([m["force_n"] for m in muscle], n_mus),
        muscle_names=muscle_names,
        reward_total=_frozen([r["total"] for r in reward]),
        reward_terms={k: _frozen([r["terms"][k] for r in reward]) for k in (reward[0]["terms"] if rows else {})},
        metadata=dict(metadata),
        complete=complete,
        sensor_time_s=_frozen([m["time_s"] for m in sensor_msgs]),
        sensor={k: _frozen([m["values"].get(k, math.nan) for m in sensor_msgs]) for k in sensor_names},
    )
