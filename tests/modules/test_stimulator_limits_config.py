"""The stimulator's clinician-unit limits in the config (charge per phase, mA/s slew, off_below, dead-man), checked
before anything opens: a bad value is one ``ConfigError`` line (the CLI's exit code 2); and the same limits for the
env's gate and the driver."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module

from fesrl.config import ConfigError
from fesrl.runner.hardware_config import stimulation_limits, stimulator_settings
from fesrl.stim.current import REHASTIM2, CurrentRange, charge_per_phase_uc


def real(*overrides: str):
    with initialize_config_module("fesrl.configs", version_base="1.3"):
        return compose("config", ["scenario=real", "stimulator=rehastim2", "stimulator.port=/dev/null", *overrides])


def test_the_defaults_pass_and_reach_the_driver() -> None:
    settings = stimulator_settings(real())
    assert settings["deadman_s"] == 0.45 and settings["max_charge_uc"] == 30.0
    assert settings["limits"].off_below == 0.02 and settings["limits"].max_slew_per_s == 2.0


@pytest.mark.parametrize(
    ("overrides", "says"),
    [
        (["stimulator.current_max_ma=[110.0]"], "33 uC per phase, above stimulator.max_charge_per_phase_uc=30"),
        (["stimulator.max_charge_per_phase_uc=40"], "set stimulator.allow_high_charge=true"),
        (["stimulator.max_slew_ma_per_s=-3"], "max_slew_ma_per_s must be > 0"),
    ],
)
def test_bad_limits_are_one_line_before_any_device_opens(overrides: list[str], says: str) -> None:
    with pytest.raises(ConfigError, match=says) as caught:
        stimulator_settings(real(*overrides))
    assert "\n" not in str(caught.value)


def test_a_high_charge_needs_the_explicit_override() -> None:
    cfg = real("stimulator.current_max_ma=[110.0]", "stimulator.max_charge_per_phase_uc=40",
               "stimulator.allow_high_charge=true")  # fmt: skip
    assert stimulator_settings(cfg)["max_charge_uc"] == 40.0


def test_the_ma_per_s_slew_is_converted_over_each_channel_s_range_and_the_tighter_holds() -> None:
    cfg = real("stimulator.channels=[1,2]", "stimulator.current_min_ma=[10.0,10.0]",
               "stimulator.current_max_ma=[40.0,20.0]", "stimulator.pulse_width_us=[300,300]",
               "stimulator.max_slew_ma_per_s=30")  # fmt: skip
    limits = stimulation_limits(cfg)
    assert limits.max_slew_per_s == pytest.approx((1.0, 2.0))  # 30 mA/s over 30 mA; over 10 mA: 3/s, capped by 2/s
    assert stimulator_settings(cfg)["limits"] == limits  # the driver gets the env's limits


def test_charge_per_phase_is_current_times_width() -> None:
    assert charge_per_phase_uc(40.0, 300) == pytest.approx(12.0)
    assert CurrentRange(10, 40, 300).max_charge_uc == pytest.approx(12.0)
    with pytest.raises(ValueError, match="above the ceiling 10 uC"):
        CurrentRange(10, 40, 300).check(REHASTIM2, 10.0)
