"""The packaged config files (``fesrl/configs``) read directly, so that the Python API's defaults are the values the
CLI composes, written once."""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml


def packaged(*path: str) -> dict[str, Any]:
    """The mapping in ``fesrl/configs/<path...>`` (empty when the file holds none)."""
    values = yaml.safe_load(resources.files("fesrl").joinpath("configs", *path).read_text())
    return values if isinstance(values, dict) else {}


def scenario_control_period_s(scenario: str) -> float:
    """``scenario``'s control period (s): ``env.control_period_s`` of ``configs/scenario/<scenario>.yaml``."""
    return float(packaged("scenario", f"{scenario}.yaml")["env"]["control_period_s"])
