"""Write tidy tables (``fesrl.export.tables``) as CSV, Parquet or a MATLAB ``.mat`` file.

CSV: a header row, floats in Python's shortest round-trip form (``repr``), NaN as an empty field (what R's
``read.csv``, pandas and MATLAB's ``readtable`` read as missing). Parquet: through ``pyarrow`` (the ``parquet``
extra). MAT: ``scipy.io.savemat`` (MATLAB 5 format), the tables as structs of column vectors, the run's metadata as
nested structs; names that are not MATLAB identifiers are rewritten (``_`` for other characters, ``x`` in front of
a leading digit or underscore), and a missing value (JSON ``null``) becomes ``[]``.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

FORMATS = ("csv", "parquet", "mat")
PARQUET_EXTRA = "parquet"
MATLAB_NAME_MAX = 63
"""MATLAB's ``namelengthmax``."""


class MissingExtra(Exception):
    """An export format whose optional dependency is not installed."""


def _cell(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    return "" if math.isnan(value) else repr(value)


def write_csv(path: Path, table: Mapping[str, np.ndarray]) -> None:
    """``table`` as a CSV file at ``path``."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(table)
        for row in zip(*table.values(), strict=True):
            writer.writerow([_cell(v) for v in row])


def write_parquet(path: Path, table: Mapping[str, np.ndarray], metadata_json: str) -> None:
    """``table`` as a Parquet file at ``path``, ``metadata_json`` in its schema metadata under ``fesrl``."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MissingExtra(f"--format parquet needs pyarrow: pip install 'fesrl[{PARQUET_EXTRA}]'") from None
    columns = {k: pa.array(list(v), pa.string()) if v.dtype == object else pa.array(v) for k, v in table.items()}
    arrow = pa.table(columns).replace_schema_metadata({"fesrl": metadata_json})
    pq.write_table(arrow, path)


def matlab_name(name: str) -> str:
    """``name`` as a MATLAB identifier: letters, digits and ``_``, starting with a letter, at most 63 characters."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", name) or "x"
    if not name[0].isalpha():
        name = "x" + name
    return name[:MATLAB_NAME_MAX]


def matlab_value(value: Any) -> Any:
    """A JSON-like value (dict, list, str, number, bool, None) in the shape ``savemat`` takes."""
    if value is None:
        return np.zeros((0, 0))
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out[matlab_name(str(key))] = matlab_value(item)
        return out
    if isinstance(value, np.ndarray):
        return np.array(list(value), dtype=object) if value.dtype == object else value
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return np.asarray(value, dtype=np.float64)
        cells = np.empty(len(value), dtype=object)
        for i, item in enumerate(value):
            cells[i] = matlab_value(item)
        return cells
    return value


def write_mat(path: Path, tables: Mapping[str, Mapping[str, np.ndarray]], metadata: Mapping[str, Any]) -> None:
    """``tables`` (e.g. ``steps``, ``sensor``) and ``metadata`` as variables of one MATLAB file at ``path``."""
    from scipy.io import savemat

    variables: dict[str, Any] = {matlab_name(k): matlab_value(dict(t)) for k, t in tables.items() if t}
    variables.update({matlab_name(k): matlab_value(v) for k, v in metadata.items()})
    savemat(path, variables, long_field_names=True, do_compression=True, oned_as="column")
