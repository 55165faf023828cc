"""Which stages of a ``scenario=real`` session are finished: ``session.json`` in the run directory.

Each stage is recorded the moment it completes, next to the file that holds its result, so that ``resume=<dir>``
continues at the first unfinished stage instead of starting the volunteer's session again:

=================  =====================================================  ===========================================
stage              its result                                             on resume
=================  =====================================================  ===========================================
thresholds         ``thresholds.json`` (``fesrl.session.thresholds``)     reused (the electrodes must not have moved)
imu_alignment      ``imu_alignment.json``                                 reused (the IMUs must not have been moved)
identification     ``episodes/staircase.mcap``, ``identification.json``  the fit is read back
prepared           ``checkpoints/pretrained.pt`` or ``pid_gains.yaml``    SAC: training continues from ``latest.pt``
finetune_episodes  ``checkpoints/latest.pt`` after each episode          fine-tuning continues after the last one
evaluated          ``metrics.json`` with the test results                 nothing left to do
=================  =====================================================  ===========================================

Beside the stages, what a resumed session must not give again: ``stimulated_s``, the seconds of stimulation used so far
(every process, the threshold ramp included), which the session driver's ``max_session_s`` budget starts from; and
``last_stimulation_end``, when the last stimulating stage ended (wall clock, s since the epoch), from which the first
stimulating stage of a resumed session rests what is left of ``session.rest_s``.

``session.json`` also holds the session's ``record`` (``fesrl.session.subject``): the subject, the device, the
thresholds and the IMUs' calibration status, updated as they become known (``record_session``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from fesrl.logging.run_record import write_json_atomic

PROGRESS_FILE = "session.json"
RECORD_KEY = "record"
"""``session.json``'s key of the session's record (subject, device, thresholds), beside the stages."""


class ProgressError(ValueError):
    """A ``session.json`` that cannot be read as a session's progress."""


@dataclass(frozen=True)
class SessionProgress:
    """The finished stages of one session (module docstring); a fresh session has none."""

    thresholds: bool = False
    imu_alignment: bool = False
    identification: bool = False
    prepared: bool = False
    finetune_episodes: int = 0
    evaluated: bool = False
    stimulated_s: float = 0.0
    """Seconds of stimulation used so far, over every process of the session."""
    last_stimulation_end: float | None = None
    """When the last stimulating stage ended (``time.time()``, s since the epoch); None before any."""

    def describe(self) -> str:
        """The finished stages in words, for the resumed session's first line."""
        done = [name for name in ("thresholds", "imu_alignment", "identification", "prepared") if getattr(self, name)]
        if self.finetune_episodes:
            done.append(f"{self.finetune_episodes} fine-tuning episode(s)")
        if self.evaluated:
            done.append("evaluation")
        if self.stimulated_s:
            done.append(f"{self.stimulated_s:.0f} s of stimulation used")
        return ", ".join(done) or "nothing"


def read_progress(run_dir: Path) -> SessionProgress | None:
    """The progress recorded in ``run_dir`` (None when it has no ``session.json``); raises ``ProgressError``."""
    path = run_dir / PROGRESS_FILE
    if not path.is_file():
        return None
    try:
        values = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ProgressError(f"{path}: unreadable ({error})") from None
    names = {f.name: f.type for f in fields(SessionProgress)}
    if isinstance(values, dict):
        values = {k: v for k, v in values.items() if k != RECORD_KEY}
    if not isinstance(values, dict) or set(values) - set(names):
        raise ProgressError(f"{path}: expected the keys {', '.join(names)}, got {values!r}")
    for name, value in values.items():
        if "float" in names[name]:
            if not (value is None and "None" in names[name]) and not _non_negative_number(value):
                raise ProgressError(f"{path}: {name}={value!r} is not a number of s >= 0")
            continue
        wanted = bool if names[name] == "bool" else int
        if not isinstance(value, wanted) or (wanted is int and (isinstance(value, bool) or value < 0)):
            raise ProgressError(f"{path}: {name}={value!r} is not a {wanted.__name__}")
    return SessionProgress(**values)


def _non_negative_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value >= 0


def record_progress(run_dir: Path, **finished: bool | int | float | None) -> SessionProgress:
    """The progress in ``run_dir`` (none yet: a fresh one) with the ``finished`` stages set, written atomically to
    ``run_dir/session.json``; returns it."""
    updated = replace(read_progress(run_dir) or SessionProgress(), **finished)
    write_json_atomic(run_dir / PROGRESS_FILE, {**asdict(updated), RECORD_KEY: read_session_record(run_dir)})
    return updated


def read_session_record(run_dir: Path) -> dict[str, Any]:
    """The session's record in ``run_dir/session.json`` (empty when none yet)."""
    path = run_dir / PROGRESS_FILE
    try:
        values = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        return {}
    record = values.get(RECORD_KEY) if isinstance(values, dict) else None
    return record if isinstance(record, dict) else {}


def record_session(run_dir: Path, **record: Any) -> dict[str, Any]:
    """``session.json``'s record with ``record``'s keys set (the stages kept), written atomically; returns it."""
    updated = {**read_session_record(run_dir), **record}
    progress = read_progress(run_dir) or SessionProgress()
    write_json_atomic(run_dir / PROGRESS_FILE, {**asdict(progress), RECORD_KEY: updated})
    return updated
