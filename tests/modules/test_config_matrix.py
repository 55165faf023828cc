"""Every scenario x controller x stimulator x profile composes (Hydra's compose API, in-process) and the CLI's
check accepts the valid ones and refuses the others with a one-line ``ConfigError``.

The options are read from the packaged config groups, so a new scenario, controller, stimulator or profile file joins
the matrix by itself (files starting with ``_`` are shared bases, not choices).
"""

from __future__ import annotations

import itertools
from importlib import resources

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig

from fesrl.config import ConfigError
from fesrl.runner.checks import check
from fesrl.runner.hardware_config import HARDWARE_STIMULATORS


def group_options(group: str) -> list[str]:
    folder = resources.files("fesrl") / "configs" / group
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml") and not p.name.startswith("_"))


GROUPS = ("scenario", "controller", "stimulator", "profile")
OPTIONS = {group: group_options(group) for group in GROUPS}
MATRIX = list(itertools.product(*(OPTIONS[g] for g in GROUPS)))


def composed(overrides: list[str]) -> DictConfig:
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        return compose("config", overrides)


def expected_refusal(scenario: str, stimulator: str) -> str | None:
    """The start of the one-line error the check gives, or ``None`` for a valid combination."""
    if scenario == "real" and stimulator not in (*HARDWARE_STIMULATORS, "sim"):
        return "scenario=real needs stimulator=rehastim1|rehastim2|sim"
    if scenario != "real" and stimulator in HARDWARE_STIMULATORS:
        return f"stimulator={stimulator} drives a person"
    return None


def test_the_matrix_covers_every_shipped_choice() -> None:
    assert {"vertical", "horizontal", "cycling", "real"} <= set(OPTIONS["scenario"])
    assert {"pid", "sac_gru", "sac_mlp"} <= set(OPTIONS["controller"])
    assert {"sim", "rehastim1", "rehastim2"} <= set(OPTIONS["stimulator"])
    assert {"quick", "paper"} <= set(OPTIONS["profile"])
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        loader = GlobalHydra.instance().config_loader()
        for group in GROUPS:  # what Hydra itself offers as choices, less the shared bases, is what the matrix runs
            hydra_choices = {o for o in loader.get_group_options(group) if not o.startswith("_")}
            assert hydra_choices == set(OPTIONS[group]), group


@pytest.mark.parametrize(("scenario", "controller", "stimulator", "profile"), MATRIX)
@pytest.mark.slow
def test_every_combination_composes_and_is_checked(scenario: str, controller: str, stimulator: str, profile: str):
    ports = ["++stimulator.port=/dev/null", "scenario.sensor.upper_arm_port=/dev/null",  # ports that exist, and no
             "scenario.sensor.forearm_port=/dev/null", "session.go_ahead=auto",  # terminal to ask (tests/system:
             ] if scenario == "real" else []  # fmt: skip  # test_operator_session.py refuses that)
    cfg = composed([f"scenario={scenario}", f"controller={controller}", f"stimulator={stimulator}",
                    f"profile={profile}", "command=run", *ports])  # fmt: skip
    assert (cfg.scenario.name, cfg.controller.name, cfg.stimulator.name, cfg.profile_name) == (
        scenario, controller, stimulator, profile
    )  # fmt: skip
    refusal = expected_refusal(scenario, stimulator)
    if refusal is None:
        check(cfg)
        return
    with pytest.raises(ConfigError) as caught:
        check(cfg)
    message = str(caught.value)
    assert message.startswith(refusal)
    assert "\n" not in message


@pytest.mark.parametrize(
    ("overrides", "refusal"),
    [
        (["command=eval", "controller=sac_gru"], "fesrl eval controller=sac_gru needs a trained checkpoint"),
        (["command=eval", "controller=sac_mlp", "scenario=cycling"], "fesrl eval controller=sac_mlp needs a trained"),
        (["command=tune", "controller=pid", "scenario=real", "stimulator=rehastim2", "session.go_ahead=auto"],
         "scenario=real: `fesrl train"),
        (["command=tune", "controller=pid", "controller.tune.tv_weight=-1"], "controller.tune.tv_weight=-1"),
    ],
)
def test_command_specific_refusals(overrides: list[str], refusal: str) -> None:
    with pytest.raises(ConfigError) as caught:
        check(composed(overrides))
    assert str(caught.value).startswith(refusal) and "\n" not in str(caught.value)


@pytest.mark.parametrize("command", ["run", "train", "tune", "eval"])
def test_the_pid_passes_the_check_for_every_command(command: str) -> None:
    check(composed([f"command={command}", "controller=pid"]))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["vertical", "horizontal", "cycling"])
def test_paper_exact_is_the_papers_reward_and_de_sousas_cycling_gains(scenario: str) -> None:
    from fesrl.runner.build import build_pid

    cfg = composed([f"scenario={scenario}", "controller=pid", "profile=paper_exact", "command=eval"])
    check(cfg)
    assert cfg.scenario.env.stimulation_change_weight == 0.0
    gains = build_pid(cfg).gains
    if scenario == "cycling":  # Kp = 1.0 /(rad/s), Ki = 0.45 /rad in RPM (1 RPM = 2 pi / 60 rad/s)
        assert (gains.kp, gains.ki, gains.kd) == pytest.approx((2 * 3.14159265 / 60, 0.45 * 2 * 3.14159265 / 60, 0.0),
                                                               rel=1e-4)  # fmt: skip
    else:  # the arm keeps the shipped CMA-ES-tuned gains (the paper tuned its arm PID the same way)
        shipped = composed([f"scenario={scenario}", "controller=pid"]).controller.shipped_gains
        assert (gains.kp, gains.ki, gains.kd) == (shipped.kp, shipped.ki, shipped.kd)


@pytest.mark.parametrize("controller", ["pid", "sac_gru"])
def test_a_session_previews_the_target_and_the_simulated_scenarios_do_not(controller: str) -> None:
    session = composed(["scenario=real", "stimulator=sim", f"controller={controller}", "command=run"])
    assert list(session.scenario.env.target_preview_s) == [0.3, 0.8]
    check(session)  # the PID's lead is one of the session's previews
    if controller == "pid":
        assert session.controller.target_lead_s == 0.3
    for scenario in ("vertical", "horizontal", "cycling"):  # the paper's observation
        simulated = composed([f"scenario={scenario}", f"controller={controller}", "command=run"])
        assert list(simulated.scenario.env.target_preview_s) == []
        assert simulated.controller.get("target_lead_s", 0.0) == 0.0
