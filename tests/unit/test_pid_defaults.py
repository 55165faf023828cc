"""The shipped PID gains have one source, the packaged controller/pid.yaml: the CLI's composed config and the
Python API (``shipped_gains``, ``PidController`` without gains) give the same gains."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module

from fesrl.control.pid import PidController, PidGains, shipped_gains
from fesrl.runner.build import build_pid


@pytest.mark.parametrize("scenario", ["vertical", "horizontal", "cycling"])
def test_the_cli_and_the_python_api_give_the_same_shipped_gains(scenario: str) -> None:
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=["controller=pid", f"scenario={scenario}"])
    from_cli = build_pid(cfg).gains
    assert isinstance(from_cli, PidGains)
    assert from_cli == shipped_gains(scenario) == PidController(scenario).gains
    assert from_cli.kp > 0 and from_cli.ki > 0  # read from the file, not zeros


def test_unknown_scenario_has_no_shipped_gains() -> None:
    with pytest.raises(ValueError, match="unknown scenario"):
        shipped_gains("rowing")
