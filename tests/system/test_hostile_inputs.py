"""A table of hostile but ordinary user inputs: each one must be refused before anything is written.

The promise (README, "Bad input"): one line on stderr naming the bad value, exit code 2, and no run directory, no
``outputs/``, nothing changed in the files the command was given. Each case runs ``fesrl.cli.main`` in this process
with Hydra's job replaced by a tripwire, so an input the checks let through fails the test at once (it would have
started a run) instead of training for minutes.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import fesrl.cli

GAINS_OK = {"scenario": "vertical", "dt_s": 0.1, "gains": {"kp": 0.01, "ki": 0.04, "kd": 0.002}}
CSV_FILES = {
    "nan.csv": "time_s,target\n0,40\n5,nan\n",
    "inf.csv": "time_s,target\n0,40\n5,inf\n",
    "decreasing.csv": "time_s,target\n0,40\n5,50\n3,60\n",
    "repeated_time.csv": "time_s,target\n0,40\n5,50\n5,60\n",
    "one_row.csv": "time_s,target\n0,40\n",
    "empty.csv": "",
    "header_only.csv": "time_s,target\n",
    "wrong_header.csv": "t,angle\n0,40\n5,50\n",
    "words.csv": "time_s,target\n0,forty\n5,50\n",
    "one_column.csv": "time_s,target\n0\n5\n",
    "out_of_range.csv": "time_s,target\n0,40\n5,400\n",
    "negative_target.csv": "time_s,target\n0,40\n5,-30\n",
    "late_start.csv": "time_s,target\n2,40\n5,50\n",
    "negative_time.csv": "time_s,target\n-1,40\n5,50\n",
    "huge_duration.csv": "time_s,target\n0,40\n1e9,50\n",
    "too_short.csv": "time_s,target\n0,40\n0.01,50\n",
    "binary.csv": "\x00\x01\x02\x03",
    "semicolons.csv": "time_s;target\n0;40\n5;50\n",
}
GAINS_FILES = {
    "gains_garbage.yaml": "{{{ not yaml",
    "gains_list.yaml": "- 1\n- 2\n",
    "gains_empty.yaml": "",
    "gains_other_scenario.yaml": yaml.safe_dump({**GAINS_OK, "scenario": "horizontal"}),
    "gains_other_dt.yaml": yaml.safe_dump({**GAINS_OK, "dt_s": 0.05}),
    "gains_negative_dt.yaml": yaml.safe_dump({**GAINS_OK, "dt_s": -1}),
    "gains_negative_kp.yaml": yaml.safe_dump({**GAINS_OK, "gains": {"kp": -1.0, "ki": 0.04, "kd": 0.002}}),
    "gains_nan_ki.yaml": yaml.safe_dump({**GAINS_OK, "gains": {"kp": 0.01, "ki": float("nan"), "kd": 0.0}}),
    "gains_missing_kd.yaml": yaml.safe_dump({**GAINS_OK, "gains": {"kp": 0.01, "ki": 0.04}}),
    "gains_string_kp.yaml": yaml.safe_dump({**GAINS_OK, "gains": {"kp": "big", "ki": 0.04, "kd": 0.0}}),
}


def numeric_cases() -> list[tuple[list[str], str]]:
    """Bad numbers for the numeric settings every run reads: ``(overrides, fragment the message must name)``."""
    bad = {
        "seed": ["-1", "1.5", "abc"],
        "scenario.env.control_period_s": ["0", "-0.1", "0.0001", "0.003", "2", "nan", "abc"],
        "scenario.env.episode_s": ["0", "-5", "inf", "1e9"],
        "scenario.env.error_scale": ["0", "-1", "nan"],
        "scenario.env.stimulation_change_weight": ["-1", "nan", "inf"],
        "stimulator.max_intensity": ["0", "1.5", "-0.2", "nan"],
        "stimulator.max_slew_per_s": ["0", "-1"],
        "controller.train.episodes": ["0", "-3", "2.5", "abc"],
        "controller.agent.lr": ["-1", "0", "nan", "abc"],
        "controller.agent.alpha_lr": ["-0.1"],
        "controller.agent.gru_lr": ["0"],
        "controller.agent.initial_alpha": ["-1", "0"],
        "controller.agent.gamma": ["1.5", "-0.1", "1"],
        "controller.agent.tau": ["0", "2"],
        "controller.agent.batch_size": ["0", "-8"],
        "controller.agent.buffer_capacity_steps": ["0"],
        "controller.agent.gru_hidden": ["0", "-20"],
        "controller.agent.gru_bptt_steps": ["0"],
        "controller.agent.updates_per_episode": ["-1"],
        "controller.agent.warmup_episodes": ["-2"],
        "controller.agent.target_entropy_per_channel": ["nan", "inf"],
        "controller.agent.hidden_sizes": ["[]", "[0,16]", "[-5]"],
        "controller.agent.action_pattern": ["nope"],
        "person.arm.reachable_fraction": ["1.5", "-0.1", "0", "abc"],
        "person.activation_time_constant_s": ["0", "-1", "nan"],
        "person.fatigue.riener.mu_min": ["2", "-1"],
        "person.fatigue.riener.t_fat_s": ["0", "-70"],
        "person.fatigue.riener.t_rec_s": ["0"],
        "person.arm.recruitment.threshold": ["-0.5", "1.2"],
        "person.arm.recruitment.saturation": ["0", "3"],
        "person.arm.forearm_mass_kg": ["0", "-1"],
        "person.arm.flexor_passive_scale": ["-1"],
        "person.fatigue.three_compartment.rate_scale": ["-1"],
    }
    cases = [([f"{key}={value}"], key.rsplit(".", 1)[-1]) for key, values in bad.items() for value in values]
    cases += [
        (["person.fatigue.model=nope"], "nope"),
        (["person.fatigue.drive=nope"], "nope"),
        (["person.arm.recruitment.shape=cubic"], "cubic"),
        (["progress=maybe"], "progress"),
        (["progress=2"], "progress"),
        (["scenario.env.crank_load_nm_s_rad=-1", "scenario=cycling"], "crank_load"),
    ]
    return cases


def pid_cases() -> list[tuple[list[str], str]]:
    bad = {
        "controller.tune.evaluations": ["0", "-1", "abc"],
        "controller.tune.episodes_per_evaluation": ["0"],
        "controller.tune.episode_s": ["0", "-1"],
        "controller.tune.sigma0": ["0", "-1"],
        "controller.tune.workers": ["0"],
        "controller.tune.tv_weight": ["-1", "nan"],
        "controller.derivative_filter_s": ["-0.1", "abc"],
        "controller.shipped_gains.kp": ["-1", "abc"],
        "controller.tune.log10_gain_bounds.low": ["5", "-100"],
        "controller.tune.start_gains": ["{kp:0,ki:1,kd:1}", "{kp:-1,ki:1,kd:1}"],
    }
    return [(["controller=pid", f"{key}={value}"], key.rsplit(".", 1)[-1]) for key, values in bad.items()
            for value in values]  # fmt: skip


def group_cases() -> list[tuple[list[str], str]]:
    return [
        (["scenario=nope"], "nope"), (["controller=nope"], "nope"), (["stimulator=nope"], "nope"),
        (["profile=nope"], "nope"), (["person=nope"], "nope"), (["task=nope"], "nope"),
        (["nosuchkey=1"], "nosuchkey"), (["scenario.env.nosuch=1"], "nosuch"), (["controller.agent.nope=1"], "nope"),
        (["scenario.test_trajectories=[nope]"], "nope"), (["scenario.test_trajectories=[]"], "test_trajectories"),
        (["scenario=horizontal", "scenario.test_trajectories=[ramp]"], "ramp"),
        (["stimulator=rehastim1"], "rehastim1"), (["stimulator=rehastim2", "scenario=cycling"], "rehastim2"),
        (["scenario=real", "stimulator=rehastim1", "session.go_ahead=auto"], "port"),
        (["scenario=real", "stimulator=sim", "scenario.finetune.episodes=-1"], "episodes"),
        (["controller.checkpoint=/nonexistent/latest.pt"], "latest.pt"),
        (["resume=/nonexistent/run"], "/nonexistent/run"),
        (["controller=pid", "resume={inputs}"], "resume"),
    ]  # fmt: skip


def file_cases() -> list[tuple[list[str], str]]:
    cases = [([f"task.trajectory={{inputs}}/{name}"], name) for name in CSV_FILES]
    cases += [(["controller=pid", f"controller.gains={{inputs}}/{name}"], name) for name in GAINS_FILES]
    cases += [
        (["task.trajectory={inputs}/nosuch.csv"], "nosuch.csv"),
        (["task.trajectory={inputs}"], "trajectory"),
        (["controller=pid", "controller.gains={inputs}/nosuch.yaml"], "nosuch.yaml"),
        (["controller.checkpoint={inputs}/garbage.pt"], "garbage.pt"),
        (["controller.checkpoint={inputs}/empty.pt"], "empty.pt"),
        (["controller.checkpoint={inputs}/dict.pt"], "dict.pt"),
        (["controller.checkpoint={inputs}/gains_list.yaml"], "gains_list.yaml"),
    ]
    return cases


def real_cases() -> list[tuple[list[str], str]]:
    ports = ["stimulator.port=/dev/null", "scenario.sensor.upper_arm_port=/dev/null",
             "scenario.sensor.forearm_port=/dev/null"]  # fmt: skip  # they exist: the value under test is checked
    real = ["scenario=real", "stimulator=rehastim1", "session.go_ahead=auto", *ports]  # no terminal here to ask
    bad = {
        "stimulator.channels": ["[9]", "[0]", "[]", "[1,1]", "[abc]"],
        "stimulator.current_max_ma": ["[200]", "[-5]", "[5]", "[nan]"],
        "stimulator.current_min_ma": ["[-1]", "[50]"],
        "stimulator.pulse_width_us": ["[10]", "[900]"],
        "stimulator.frequency_hz": ["0", "500", "-50"],
        "stimulator.max_session_s": ["0", "-1"],
        "stimulator.ack_timeout_s": ["0", "-1"],
        "stimulator.max_intensity": ["2"],
    }
    cases = [([*real, f"{key}={value}"], key.rsplit(".", 1)[-1]) for key, values in bad.items() for value in values]
    cases += [([*real, "stimulator.port=/nonexistent/tty"], "/nonexistent/tty"),
              (["scenario=real", "stimulator=rehastim2", "session.go_ahead=auto", *ports[1:],
                "stimulator.port=/nonexistent/tty"], "tty"),
              ([*real, "scenario.sensor.forearm_port=/nonexistent/imu"], "/nonexistent/imu"),
              ([*real, "scenario.finetune.episodes=-1"], "episodes"),
              ([*real, "scenario.sensor.max_sample_age_s=0"], "max_sample_age_s"),
              ([*real, "scenario.sensor.timeout_s=0.1"], "timeout_s=0.1 must be at most half"),
              ([*real, "scenario.sensor.axis=[0,0,0]"], "axis=[0.0, 0.0, 0.0]"),
              ([*real, "scenario.sensor.axis=[1,0]"], "axis=[1.0, 0.0]"),
              ([*real, "scenario.env.control_period_s=0.03"], "whole number"),
              ([*real, "scenario.loop_period_s=0"], "loop_period_s"),
              ([*real, "scenario.staircase.levels=[abc]"], "staircase")]
    return cases


def sweep_cases() -> list[tuple[list[str], str]]:
    return [
        (["-m", "scenario=vertical,nope"], "nope"),
        (["-m", "seed=0,-1"], "seed"),
        (["-m", "controller.agent.lr=0.1,-1"], "lr"),
        (["-m", "controller=pid,sac_gru", "controller.tune.workers=0"], "workers"),
        (["-m", "task.trajectory={inputs}/nan.csv,{inputs}/decreasing.csv"], "nan.csv"),
        (["-m", "scenario.env.control_period_s=0.1,0.0001"], "control_period_s"),
    ]


CASES = [*numeric_cases(), *pid_cases(), *group_cases(), *file_cases(), *real_cases(), *sweep_cases()]


GROUPS = ("scenario", "controller", "stimulator", "person", "profile", "task")


def test_every_bad_value_names_a_key_the_config_has() -> None:
    """A renamed key would turn its cases into "no such key" refusals that no longer test the value's check."""
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    configs: dict[tuple[str, ...], object] = {}
    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        for overrides, _ in [*numeric_cases(), *pid_cases()]:
            groups = tuple(o for o in overrides if o.partition("=")[0] in GROUPS)
            [key] = [o.partition("=")[0] for o in overrides if o not in groups]
            cfg = configs[groups] = configs.get(groups) or compose("config", list(groups))
            assert OmegaConf.select(cfg, key.lstrip("+"), default="<missing>") != "<missing>", overrides


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("inputs")
    for name, text in {**CSV_FILES, **GAINS_FILES}.items():
        (folder / name).write_text(text)
    (folder / "garbage.pt").write_bytes(b"not a torch file at all")
    (folder / "empty.pt").write_bytes(b"")
    torch.save({"kind": "something else", "weights": np.zeros(3)}, folder / "dict.pt")
    return folder


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


class ReachedHydra(AssertionError):
    """The checks let the input through: Hydra would now write the run directory and start the job."""


@pytest.mark.parametrize(("command", "overrides", "fragment"),
                         [(("eval" if any(o.startswith("controller.checkpoint") for o in ov) else "run"), ov, frag)
                          for ov, frag in CASES])  # fmt: skip
@pytest.mark.slow
def test_a_hostile_input_is_one_line_exit_2_and_nothing_written(
    command: str, overrides: list[str], fragment: str, inputs: Path, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    def tripwire() -> None:
        raise ReachedHydra(f"fesrl {command} {' '.join(overrides)} passed every check")

    monkeypatch.setattr(fesrl.cli, "hydra_entry", tripwire)
    monkeypatch.chdir(tmp_path)
    before = digest(inputs)
    argv = [command, *(o.replace("{inputs}", str(inputs)) for o in overrides), "progress=false"]
    if "progress=" in " ".join(overrides):
        argv.remove("progress=false")
    with pytest.raises(SystemExit) as caught:
        fesrl.cli.main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert caught.value.code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("fesrl: error: "), lines
    assert fragment.replace("{inputs}", str(inputs)) in lines[0], lines[0]
    assert list(tmp_path.iterdir()) == []  # no outputs/, no run directory, no lock
    assert digest(inputs) == before
