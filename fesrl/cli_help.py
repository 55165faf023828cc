"""What ``fesrl --help`` lists, read from the packaged configs: every group with its choices, and the top-level
settings with their defaults, so that a new config file or setting is listed without editing the help text."""

from __future__ import annotations

import dataclasses
from importlib import resources

GROUPS = ("scenario", "controller", "stimulator", "person", "task", "profile")
"""The config groups a command line chooses from (``configs/<group>/<choice>.yaml``)."""
SWEEP_LAUNCHERS = "hydra/launcher"
NOT_SETTINGS = {*GROUPS, "profile_name", "command"}
"""Fields of the root schema that are groups, or set by the entry point rather than by the user."""


def group_choices(group: str) -> list[str]:
    """The choices of one config group: its YAML files, less the shared bases (names starting with ``_``)."""
    folder = resources.files("fesrl") / "configs" / group
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml") and not p.name.startswith("_"))


def top_level_settings() -> list[str]:
    """``key=default`` of every top-level setting of the root schema (nested groups of settings as ``key.*``)."""
    from fesrl.config_schema import ExperimentConfig

    settings = []
    for f in dataclasses.fields(ExperimentConfig):
        if f.name in NOT_SETTINGS:
            continue
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        settings.append(f"{f.name}.*" if dataclasses.is_dataclass(default) else f"{f.name}={default}")
    return settings


def groups_help() -> str:
    """The help's ``groups:``, ``settings:`` and ``sweeps:`` lines."""
    groups = "  ".join(f"{g}={'|'.join(group_choices(g))}" for g in GROUPS)
    launchers = " | ".join(group_choices(SWEEP_LAUNCHERS))
    return (f"groups: {groups}\nsettings: {'  '.join(top_level_settings())}  (any key: fesrl <command> --cfg job)\n"
            f"sweeps: -m ... {SWEEP_LAUNCHERS}={launchers} (joblib: local, 2 jobs at once; submitit_slurm: SLURM)")
