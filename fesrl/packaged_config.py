"""The packaged config files (``fesrl/configs``) read directly, so that the Python API's defaults are the values the
CLI composes, written once."""

from __future__ import annotations

import copy
import functools
from importlib import resources
from typing import Any

import yaml


@functools.cache
def _parsed(path: tuple[str, ...]) -> dict[str, Any]:
    values = yaml.safe_load(resources.files("fesrl").joinpath("configs", *path).read_text())
    return values if isinstance(values, dict) else {}


def packaged(*path: str) -> dict[str, Any]:
    """The mapping in ``fesrl/configs/<path...>`` (empty when the file holds none); each file is read once per
    process, and every caller gets its own copy."""
    return copy.deepcopy(_parsed(path))


def scenario_control_period_s(scenario: str) -> float:
    """``scenario``'s control period (s): ``env.control_period_s`` of ``configs/scenario/<scenario>.yaml``."""
    return float(packaged("scenario", f"{scenario}.yaml")["env"]["control_period_s"])
