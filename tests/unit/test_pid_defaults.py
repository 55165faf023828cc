"""The shipped PID gains have one value: the config's and the Python API's agree."""

from __future__ import annotations

from importlib import resources

import pytest
import yaml

from fesrl.control.pid import DEFAULT_GAINS


@pytest.mark.parametrize("scenario", ["vertical", "horizontal", "cycling"])
def test_config_default_gains_match_the_python_defaults(scenario: str) -> None:
    text = (resources.files("fesrl") / "configs" / "controller" / "pid.yaml").read_text()
    shipped = yaml.safe_load(text)["default_gains"][scenario]
    gains = DEFAULT_GAINS[scenario]
    assert (shipped["kp"], shipped["ki"], shipped["kd"]) == pytest.approx((gains.kp, gains.ki, gains.kd), rel=1e-3)
