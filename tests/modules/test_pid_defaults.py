"""The shipped PID settings have one source, the packaged configs (the gains and derivative filter in
``pairings/controller_scenario/pid_<scenario>.yaml``, the control period in ``scenario/<scenario>.yaml``): the CLI's
composed config and the Python API (``shipped_gains``, ``PidController`` without arguments) give the same values."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module

from fesrl.control.pid import PidController, PidGains, shipped_gains
from fesrl.runner.build import build_pid, pid_config


@pytest.mark.parametrize("scenario", ["vertical", "horizontal", "cycling"])
def test_the_cli_and_the_python_api_give_the_same_shipped_gains(scenario: str) -> None:
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=["controller=pid", f"scenario={scenario}"])
    from_cli = build_pid(cfg).gains
    assert isinstance(from_cli, PidGains)
    assert from_cli == shipped_gains(scenario) == PidController(scenario).gains
    assert from_cli.kp > 0 and from_cli.ki > 0  # read from the file, not zeros
    default = PidController(scenario)
    assert pid_config(cfg) == default.config and default.dt_s == cfg.scenario.env.control_period_s
    assert default.config.derivative_filter_s == (0.1 if scenario == "cycling" else 0.0)


def test_unknown_scenario_has_no_shipped_gains() -> None:
    with pytest.raises(ValueError, match="unknown scenario"):
        shipped_gains("rowing")
