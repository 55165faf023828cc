"""How a pre-trained SAC-GRU agent learns from its few episodes on a person (``scenario.finetune``).

Two settings, both off by default (the paper's recipe: the same agent goes on learning, its replay kept whole):
``updates_per_episode`` replaces the agent's SAC updates after each fine-tuning episode, and
``pretraining_episodes_kept`` keeps only the newest pre-training episodes in the replay when fine-tuning starts,
so that the person's episodes make a larger share of every batch (0: the person's episodes only).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fesrl.control.sac_gru import SACGRUAgent


def start_finetuning(
    agent: SACGRUAgent,
    *,
    updates_per_episode: int | None,
    pretraining_episodes_kept: int | None,
    first_finetuning_episode: bool,
) -> None:
    """Apply the fine-tuning settings to ``agent`` in place.

    The replay is trimmed only when fine-tuning starts (``first_finetuning_episode``): a session resumed later holds
    the trimmed replay and its person episodes in its checkpoint. ``None`` leaves a setting as the agent has it.
    """
    if updates_per_episode is not None:
        if isinstance(updates_per_episode, bool) or updates_per_episode < 0:
            raise ValueError(f"scenario.finetune.updates_per_episode must be >= 0, got {updates_per_episode!r}")
        agent.config = dataclasses.replace(agent.config, updates_per_episode=int(updates_per_episode))
    if pretraining_episodes_kept is not None:
        if isinstance(pretraining_episodes_kept, bool) or pretraining_episodes_kept < 0:
            raise ValueError(
                f"scenario.finetune.pretraining_episodes_kept must be >= 0, got {pretraining_episodes_kept!r}"
            )
        if first_finetuning_episode:  # the newest ones: [len - k:], all of them when k >= len, none when k = 0
            episodes = agent.replay.episodes
            agent.replay.episodes = episodes[max(0, len(episodes) - pretraining_episodes_kept) :]
