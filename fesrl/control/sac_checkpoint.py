"""SAC-GRU checkpoints: their tag, the error a bad one raises, and what one says about itself.

``SACGRUAgent.save`` writes ``state_dict()`` with ``torch.save``; ``read_checkpoint_info`` reads the metadata back
cheaply (tensors memory-mapped) and ``checked_checkpoint`` the whole state, checked against the task and channel
count an agent is to resume on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from fesrl.control.sac_gru_config import SACGRUConfig
from fesrl.envs.tasks import TaskSpec

CHECKPOINT_FORMAT = "fesrl.sac_gru/1"
"""Tag written into every checkpoint; a file without it is not ours."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed here: broken file, other scenario, other channel count."""


@dataclass(frozen=True)
class CheckpointInfo:
    """What a checkpoint says about itself, read without building an agent (``read_checkpoint_info``).

    Attributes:
        task: the task it was trained on (its ``name`` is the scenario's).
        channels: its stimulation channel count.
        config: its agent settings (``config.use_gru``: ``sac_gru``, else the ``sac_mlp`` ablation).
        episodes_done: training episodes it holds.
    """

    task: TaskSpec
    channels: int
    config: SACGRUConfig
    episodes_done: int

    @property
    def controller_name(self) -> str:
        """The controller config that trains such a checkpoint: ``sac_gru`` or ``sac_mlp``."""
        return "sac_gru" if self.config.use_gru else "sac_mlp"


def read_checkpoint_state(path: Path, mmap: bool = False) -> dict[str, Any]:
    """The saved state of a checkpoint (tensors memory-mapped with ``mmap``); ``CheckpointError`` if unreadable."""
    try:
        state = torch.load(Path(path), map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as exc:  # any failure to read means the same to the caller
        raise CheckpointError(f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a {CHECKPOINT_FORMAT} checkpoint")
    return state


def checkpoint_task_and_config(path: Path, meta: object) -> tuple[TaskSpec, SACGRUConfig]:
    """The task and agent settings a checkpoint's ``meta`` records; ``CheckpointError`` if they are broken."""
    try:
        assert isinstance(meta, dict)
        saved_task = TaskSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["task"].items()})
        config = SACGRUConfig(**meta["config"])
    except (AssertionError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"checkpoint {path} has broken metadata: {exc}") from exc
    return saved_task, config


def read_checkpoint_info(path: Path) -> CheckpointInfo:
    """The metadata and counters of a checkpoint written by ``SACGRUAgent.save``: cheap (tensors are
    memory-mapped, not read), for checks before a run writes anything; ``CheckpointError`` if it is not one."""
    try:
        state = read_checkpoint_state(path, mmap=True)
    except CheckpointError as error:
        if "cannot read" not in str(error):
            raise
        state = read_checkpoint_state(path)  # not a zip-format file (mmap needs one): read it whole
    meta = state.get("meta")
    task, config = checkpoint_task_and_config(path, meta)
    try:
        assert isinstance(meta, dict)
        counters = state["counters"]
        assert isinstance(counters, dict)
        return CheckpointInfo(task, int(meta["channels"]), config, int(counters["episodes_done"]))
    except (AssertionError, KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has broken metadata: {exc}") from exc


def checked_checkpoint(
    path: Path, expected_task: TaskSpec, expected_channels: int
) -> tuple[SACGRUConfig, dict[str, Any]]:
    """The agent settings and saved state of a checkpoint written by ``SACGRUAgent.save``.

    Raises:
        CheckpointError: the file is missing or broken, or was written for another task or channel count.
    """
    state = read_checkpoint_state(path)
    meta = state.get("meta")
    saved_task, config = checkpoint_task_and_config(path, meta)
    assert isinstance(meta, dict)
    if saved_task.name != expected_task.name:
        raise CheckpointError(f"checkpoint {path} is for task '{saved_task.name}', expected '{expected_task.name}'")
    if saved_task.preview_steps != expected_task.preview_steps:
        raise CheckpointError(
            f"checkpoint {path} sees the target {list(saved_task.preview_steps)} control periods ahead, the task "
            f"{list(expected_task.preview_steps)}: set scenario.env.target_preview_s to the checkpoint's"
        )
    if meta["obs_dim"] != len(expected_task.obs_names):
        raise CheckpointError(
            f"checkpoint {path} has obs dim {meta['obs_dim']}, task '{expected_task.name}' has "
            f"{len(expected_task.obs_names)}"
        )
    if meta["channels"] != expected_channels:
        raise CheckpointError(f"checkpoint {path} has {meta['channels']} channel(s), expected {expected_channels}")
    if saved_task != expected_task:
        changed = [
            f.name
            for f in dataclasses.fields(TaskSpec)
            if getattr(saved_task, f.name) != getattr(expected_task, f.name)
        ]
        raise CheckpointError(f"checkpoint {path}: task '{expected_task.name}' differs in {', '.join(changed)}")
    return config, state
