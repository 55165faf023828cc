"""Fine-tuning settings on a real (small) SAC-GRU agent: its SAC updates per episode and what stays of the
pre-training replay when fine-tuning starts."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.control.episode import Episode
from fesrl.control.finetuning import start_finetuning
from fesrl.control.sac_gru import SACGRUAgent
from fesrl.control.sac_gru_config import SACGRUConfig
from fesrl.envs.tasks import arm_task


def agent_with_episodes(count: int) -> SACGRUAgent:
    task = arm_task("vertical")
    agent = SACGRUAgent(task, 1, SACGRUConfig(hidden_sizes=(8,), updates_per_episode=30))
    rng = np.random.default_rng(0)
    for k in range(count):
        steps = 5 + k  # each episode its own length, to tell them apart
        agent.replay.add(Episode(obs=rng.random((steps + 1, len(task.obs_names))).astype(np.float32),
                                 actions=rng.random((steps, 1)).astype(np.float32),
                                 rewards=rng.random(steps).astype(np.float32),
                                 terminated=np.zeros(steps, dtype=bool)))  # fmt: skip
    return agent


def lengths(agent: SACGRUAgent) -> list[int]:
    return [episode.num_steps for episode in agent.replay.episodes]


@pytest.mark.parametrize(("kept", "expected"), [(None, [5, 6, 7, 8]), (2, [7, 8]), (0, []), (10, [5, 6, 7, 8])])
def test_the_newest_pretraining_episodes_stay_when_fine_tuning_starts(kept, expected) -> None:
    agent = agent_with_episodes(4)
    start_finetuning(agent, updates_per_episode=None, pretraining_episodes_kept=kept, first_finetuning_episode=True)
    assert lengths(agent) == expected
    assert agent.config.updates_per_episode == 30


def test_a_resumed_fine_tuning_keeps_its_replay_and_gets_its_updates() -> None:
    agent = agent_with_episodes(3)
    start_finetuning(agent, updates_per_episode=90, pretraining_episodes_kept=0, first_finetuning_episode=False)
    assert lengths(agent) == [5, 6, 7]  # trimmed once, when fine-tuning started, not on a resume
    assert agent.config.updates_per_episode == 90 and agent.config.hidden_sizes == (8,)


@pytest.mark.parametrize("settings", [{"updates_per_episode": -1}, {"pretraining_episodes_kept": -2},
                                      {"updates_per_episode": True}])  # fmt: skip
def test_bad_settings_name_themselves(settings) -> None:
    arguments = {"updates_per_episode": None, "pretraining_episodes_kept": None, **settings}
    with pytest.raises(ValueError, match=next(iter(settings))):
        start_finetuning(agent_with_episodes(1), first_finetuning_episode=True, **arguments)
