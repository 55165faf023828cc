"""The config schema (``fesrl.config_schema``): every number has a declared range, the agent's schema is
``SACGRUConfig``'s own, and ``check_schema`` refuses what the types let through."""

from __future__ import annotations

import dataclasses
import typing

import pytest
from hydra import compose, initialize_config_module

from fesrl.config import ConfigError, check_schema
from fesrl.config_schema import SCHEMAS, AgentConfig, EmulatorConfig, StaircaseConfig
from fesrl.control.sac_gru_config import SACGRUConfig

CHECKED_ELSEWHERE = {EmulatorConfig: "fesrl.emulator.command.PersonConfig", StaircaseConfig: "CalibrationSchedule",
                     AgentConfig: "SACGRUConfig"}  # fmt: skip
"""Schemas whose numbers another dataclass checks when it is built from them."""
LISTS_CHECKED_ELSEWHERE = {"RehaStimConfig.current_min_ma", "RehaStimConfig.current_max_ma",
                           "RehaStimConfig.pulse_width_us", "SensorConfig.axis",
                           "EnvConfig.target_preview_s", "CyclingEnvConfig.target_preview_s"}  # fmt: skip
"""Lists of numbers checked as a whole (``fesrl.runner.hardware_config``: per channel against the device; the axis;
``fesrl.runner.checks.check_physics_step``: the target preview against the control period)."""


def schemas() -> list[type]:
    """Every schema dataclass reachable from ``SCHEMAS``."""
    seen: list[type] = []
    todo = list(SCHEMAS.values())
    while todo:
        schema = todo.pop()
        if schema in seen:
            continue
        seen.append(schema)
        for hint in typing.get_type_hints(schema).values():
            todo += [t for t in (hint, *typing.get_args(hint)) if dataclasses.is_dataclass(t)]
    return seen


def test_every_number_of_every_schema_declares_its_range() -> None:
    unchecked = []
    for schema in schemas():
        if schema in CHECKED_ELSEWHERE:
            continue
        hints = typing.get_type_hints(schema)
        for field in dataclasses.fields(schema):
            numeric = {int, float} & {hints[field.name], *typing.get_args(hints[field.name])}
            name = f"{schema.__name__}.{field.name}"
            if numeric and "range" not in field.metadata and name not in LISTS_CHECKED_ELSEWHERE:
                unchecked.append(name)
    assert len(schemas()) >= 15 and not unchecked, unchecked


def test_the_agent_schema_is_sacgruconfig_s_fields_and_defaults() -> None:
    agent = {f.name: f for f in dataclasses.fields(AgentConfig)}
    for field in dataclasses.fields(SACGRUConfig):
        if field.name == "seed":  # the run's seed
            assert field.name not in agent
            continue
        default = agent[field.name].default_factory() if agent[field.name].default is dataclasses.MISSING \
            else agent[field.name].default  # fmt: skip
        expected = field.default if field.default is not dataclasses.MISSING else field.default_factory()
        assert (tuple(default) if isinstance(default, list) else default) == expected, field.name


def composed(*overrides: str):
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        return compose("config", list(overrides))


@pytest.mark.parametrize(("override", "says"), [
    ("scenario.env.control_period_s=???", "scenario.env.control_period_s must be set"),
    ("progress=1", "progress=1 must be true or false"),  # a bool field would have taken 1 (and 2) as true
    ("scenario.env.error_scale=inf", "scenario.env.error_scale=inf must be finite"),
    ("controller.train.person=everyone", "controller.train.person='everyone' is not one of null, population, self"),
    ("stimulator.max_slew_per_s=-1", "stimulator.max_slew_per_s=-1.0 must be > 0.0"),
])  # fmt: skip
def test_check_schema_refuses_what_the_types_let_through(override: str, says: str) -> None:
    check_schema(composed())  # the defaults pass
    with pytest.raises(ConfigError) as caught:
        check_schema(composed(override))
    assert str(caught.value) == says or str(caught.value).startswith(says), str(caught.value)


def test_a_wrong_type_or_an_unknown_key_fails_while_composing() -> None:
    from hydra.errors import ConfigCompositionException

    for override in ("seed=abc", "scenario.env.episode_s=long", "controller.agent.nope=1", "scenario.agent.her=false"):
        with pytest.raises(ConfigCompositionException):
            composed(override)


@pytest.mark.parametrize(("overrides", "expected"), [
    ([], {"controller.agent.updates_per_episode": 300, "controller.agent.her": True, "controller.train.episodes": 40}),
    (["scenario=cycling"], {"controller.agent.her": False, "controller.agent.observation_input": True,
                            "controller.agent.error_input": True, "controller.agent.gru_episodes_per_epoch": 16}),
    (["scenario=cycling", "controller=sac_mlp"], {"controller.agent.her": False, "controller.agent.use_gru": False}),
    (["scenario=cycling", "profile=paper_exact"], {"controller.agent.her": True, "controller.agent.error_input": False,
                                                   "scenario.env.stimulation_change_weight": 0.0}),
    (["profile=paper"], {"controller.train.episodes": 200}),
    (["profile=paper", "controller=pid"], {"controller.tune.evaluations": 300,
                                           "controller.tune.episodes_per_evaluation": 5}),
    (["controller=pid", "scenario=cycling"], {"controller.shipped_gains.kp": 0.002992,
                                              "controller.derivative_filter_s": 0.1}),
    (["controller=pid", "scenario=cycling", "profile=paper_exact"], {"controller.shipped_gains.kp": 0.10472}),
    (["controller=pid", "scenario=real"], {"controller.shipped_gains.kp": 0.0078,
                                           "controller.derivative_filter_s": 0.0}),
    (["scenario=cycling", "controller.agent.her=true"], {"controller.agent.her": True}),  # the command line wins
])  # fmt: skip
def test_the_cli_defaults_each_pairing_gives(overrides: list[str], expected: dict) -> None:
    from omegaconf import OmegaConf

    cfg = composed(*overrides)
    assert {key: OmegaConf.select(cfg, key) for key in expected} == expected


def test_gym_make_and_fesrl_run_share_the_reward_defaults() -> None:
    """``make_env`` (behind ``gym.make``) and the CLI's scenario schema give the same reward settings."""
    import inspect

    from fesrl.config_schema import EnvConfig
    from fesrl.envs.scenarios import make_env

    defaults = {name: p.default for name, p in inspect.signature(make_env).parameters.items()}
    schema = EnvConfig()
    for key in ("stimulation_change_weight", "error_scale"):
        assert defaults[key] == getattr(schema, key), key
