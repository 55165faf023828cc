"""``metrics.json``: the run record, written atomically (a reader never sees half a file)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fesrl.atomic_io import write_atomic


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temporary file and ``os.replace``: a reader never sees half a file."""
    write_atomic(path, lambda f: f.write((json.dumps(data, indent=2, sort_keys=True) + "\n").encode()))
