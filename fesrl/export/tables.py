"""Episodes as tidy tables, pure: one row per control step, one column per quantity (``fesrl export``).

A table is an ordered ``dict`` of equal-length 1-D numpy arrays (floats, or ``str`` for the ``episode`` column).
Column names carry the units of the MCAP fields they come from: ``time_s``, ``target``, ``measured_<name>``
(e.g. ``measured_elbow_angle_deg``), ``<field>_<channel>`` for every per-channel array of the log (``requested_``,
``applied_``, ``current_ma_``, and whatever else it holds, e.g. delivered pulse width in us), ``<field>_<muscle>``
for the muscles (``activation_``, ``fitness_``, ``force_n_``; simulated plants only: NaN on hardware),
``reward_total`` and ``reward_<term>``. Tables of a run's episodes are stacked with ``stack``: a column an episode
lacks (e.g. ``current_ma_*`` of a simulated pre-training episode) is NaN there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from fesrl.logging.mcap_read import Episode

Table = dict[str, np.ndarray]

MUSCLE_FIELDS = ("activation", "fitness", "force_n")
"""``Episode`` arrays of shape (T, M); every other 2-D array of the episode is per channel, (T, C)."""
_NOT_COLUMNS = {"time_s", "target", "measured", "channel_names", "muscle_names", "reward_total", "reward_terms",
                "metadata", "complete", "sensor_time_s", "sensor"}  # fmt: skip
"""``Episode`` fields placed by hand (or not per-step): the rest are found by shape, so new logged arrays follow."""


def _column(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).copy()


def episode_table(episode: Episode, name: str) -> Table:
    """One row per step of ``episode``; ``name`` fills the ``episode`` column (e.g. ``eval_traj``)."""
    steps = len(episode.time_s)
    table: Table = {
        "episode": np.full(steps, name, dtype=object),
        "step": np.arange(steps),
        "time_s": _column(episode.time_s),
        "target": _column(episode.target),
    }
    for key, values in episode.measured.items():
        table[f"measured_{key}"] = _column(values)
    for field in dataclasses.fields(episode):
        if field.name in _NOT_COLUMNS:
            continue
        values = getattr(episode, field.name)
        if not isinstance(values, np.ndarray) or values.ndim not in (1, 2) or len(values) != steps:
            continue  # None (not logged) or not per step
        if values.ndim == 1:
            table[field.name] = _column(values)
            continue
        names = episode.muscle_names if field.name in MUSCLE_FIELDS else episode.channel_names
        for i, label in enumerate(names[: values.shape[1]]):
            table[f"{field.name}_{label}"] = _column(values[:, i])
    table["reward_total"] = _column(episode.reward_total)
    for key, values in episode.reward_terms.items():
        table[f"reward_{key}"] = _column(values)
    return table


def sensor_table(episode: Episode, name: str) -> Table:
    """The raw hardware readings of ``episode`` (``/fes/sensor``), one row per reading; empty when there are none."""
    readings = len(episode.sensor_time_s)
    if readings == 0:
        return {}
    table: Table = {"episode": np.full(readings, name, dtype=object), "time_s": _column(episode.sensor_time_s)}
    for key, values in episode.sensor.items():
        table[f"sensor_{key}"] = _column(values)
    return table


def stack(tables: Sequence[Mapping[str, np.ndarray]]) -> Table:
    """Tables one below the other; columns in first-seen order, NaN (or ``""`` for text) where a table lacks one."""
    tables = [t for t in tables if t]
    columns = list(dict.fromkeys(k for t in tables for k in t))
    out: Table = {}
    for key in columns:
        parts = []
        for t in tables:
            rows = len(next(iter(t.values())))
            if key in t:
                parts.append(t[key])
            else:
                text = any(t2.get(key) is not None and t2[key].dtype == object for t2 in tables)
                parts.append(np.full(rows, "", dtype=object) if text else np.full(rows, np.nan))
        out[key] = np.concatenate(parts) if parts else np.zeros(0)
    return out


def num_rows(table: Mapping[str, np.ndarray]) -> int:
    """Rows of ``table`` (0 when it has no columns)."""
    return len(next(iter(table.values()))) if table else 0
