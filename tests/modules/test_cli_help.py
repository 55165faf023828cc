"""``fesrl --help`` lists every config group with every choice, and every top-level setting."""

from __future__ import annotations

import dataclasses
from importlib import resources

from fesrl.cli import USAGE
from fesrl.cli_help import GROUPS, NOT_SETTINGS
from fesrl.config_schema import ExperimentConfig

NOT_CHOSEN = {"pairings", "hydra"}
"""Config folders that are not chosen on a command line (pairings are picked by the defaults list)."""


def test_every_config_group_and_choice_is_in_the_help() -> None:
    folder = resources.files("fesrl") / "configs"
    groups = {p.name for p in folder.iterdir() if p.is_dir() and p.name not in NOT_CHOSEN and p.name != "__pycache__"}
    assert groups == set(GROUPS)
    for group in groups:
        choices = sorted(p.name[:-5] for p in (folder / group).iterdir() if p.name.endswith(".yaml")
                         and not p.name.startswith("_"))  # fmt: skip
        assert f"{group}={'|'.join(choices)}" in USAGE
    assert "hydra/launcher=joblib | submitit_local | submitit_slurm" in USAGE


def test_every_top_level_setting_is_in_the_help() -> None:
    for f in dataclasses.fields(ExperimentConfig):
        if f.name not in NOT_SETTINGS:
            assert f" {f.name}=" in USAGE or f" {f.name}.*" in USAGE, f.name
