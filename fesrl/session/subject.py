"""The session's record: the subject (``session.subject``), the thresholds and the device, in ``session.json``, every
episode's MCAP metadata and ``metrics.json``.

No personal data beyond an id: ``id`` and ``operator`` are pseudonymous ids (``ID_PATTERN``: letters, digits, ``-``,
``_``, ``.``, at most 32 characters, starting with a letter or digit), so a name with a space is refused; free text
(electrodes, placement, notes) is the operator's to keep free of names.
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Iterator
from typing import Any

ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,31}$")
SUBJECT_FIELDS = ("id", "arm", "electrode_type", "electrode_size", "placement", "operator", "notes")
MAX_TEXT = 200
"""Longest free-text field (characters)."""


def subject_problem(subject: dict[str, Any]) -> str | None:
    """Why ``subject`` (``session.subject`` as a mapping) is not a valid record, in one line, or None (pure)."""
    for key in ("id", "operator"):
        value = subject.get(key)
        if value is not None and not ID_PATTERN.match(str(value)):
            return (f"session.subject.{key}={value!r} must be a pseudonymous id (letters, digits, - _ .; at most 32 "
                    "characters, no spaces): never a name")  # fmt: skip
    for key in ("electrode_type", "electrode_size", "placement", "notes"):
        value = subject.get(key)
        if value is not None and (len(str(value)) > MAX_TEXT or "\n" in str(value)):
            return f"session.subject.{key} must be one line of at most {MAX_TEXT} characters"
    return None


def subject_record(subject: dict[str, Any]) -> dict[str, Any]:
    """The subject's fields as recorded (every field, None where not given)."""
    return {key: subject.get(key) for key in SUBJECT_FIELDS}


_ACTIVE: dict[str, Any] = {}
"""The record of the session running in this process (``recording``), for ``session_metadata``."""


@contextlib.contextmanager
def recording(**record: Any) -> Iterator[dict[str, Any]]:
    """While inside, every episode's MCAP metadata carries ``record`` (``subject``, ``thresholds``, ``device``);
    the yielded mapping may be updated (e.g. once the thresholds are measured)."""
    _ACTIVE.clear()
    _ACTIVE.update(record)
    try:
        yield _ACTIVE
    finally:
        _ACTIVE.clear()


def session_metadata() -> dict[str, str]:
    """The running session's record as MCAP metadata (JSON text per key); empty outside a session."""
    return {f"session_{key}": json.dumps(value, sort_keys=True) for key, value in _ACTIVE.items() if value is not None}


def active_record() -> dict[str, Any]:
    """A copy of the running session's record (for ``metrics.json``); empty outside a session."""
    return {key: value for key, value in _ACTIVE.items() if value is not None}
