"""Raw-episode replay, the temporary flat buffer and its hindsight copies."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fesrl.control.replay import Episode, EpisodeReplay, FlatBuffer, build_flat_buffer, flatten_episodes
from fesrl.control.state_rep import ObservationScaler
from fesrl.envs.tasks import TaskSpec, arm_task, cycling_task, reward_terms

torch.set_num_threads(1)


def random_episode(spec: TaskSpec, steps: int, channels: int, seed: int) -> Episode:
    """Observations inside the task's ranges, a target that differs from the tracked value, env-style rewards."""
    rng = np.random.default_rng(seed)
    low, high = np.asarray(spec.obs_low), np.asarray(spec.obs_high)
    obs = rng.uniform(low, high, size=(steps + 1, len(low))).astype(np.float32)
    actions = rng.uniform(0.0, 1.0, size=(steps, channels)).astype(np.float32)
    rewards = reward_terms(obs[1:, spec.tracked_index], obs[:-1, spec.target_index], actions, spec)["total"]
    return Episode(obs, actions, rewards.astype(np.float32), np.zeros(steps, dtype=bool))


def identity_reps(scaler: ObservationScaler, episodes: list[Episode]) -> list[np.ndarray]:
    return [scaler.features(e.obs) for e in episodes]


@pytest.mark.parametrize(("spec", "channels"), [(arm_task("vertical"), 1), (cycling_task(), 6)])
def test_hindsight_copies_target_the_reached_value_with_recomputed_reward(spec: TaskSpec, channels: int) -> None:
    episodes = [random_episode(spec, 12, channels, seed) for seed in range(3)]
    scaler = ObservationScaler(spec)
    flat = flatten_episodes(episodes, identity_reps(scaler, episodes), spec, her=True)

    n_real = sum(e.num_steps for e in episodes)
    assert len(flat.rewards) == 2 * n_real
    assert not flat.hindsight[:n_real].any() and flat.hindsight[n_real:].all()
    real = slice(0, n_real)
    her = slice(n_real, None)
    tracked_next = np.concatenate([e.obs[1:, spec.tracked_index] for e in episodes])
    actions = np.concatenate([e.actions for e in episodes])

    # Real rows are the stored experience, untouched.
    np.testing.assert_array_equal(flat.rewards[real], np.concatenate([e.rewards for e in episodes]))
    np.testing.assert_array_equal(flat.targets[real], np.concatenate([e.obs[:-1, spec.target_index] for e in episodes]))
    np.testing.assert_array_equal(
        flat.next_targets[real], np.concatenate([e.obs[1:, spec.target_index] for e in episodes])
    )
    # Hindsight rows: target := tracked value of s[t+1], reward from the same reward_terms the env uses.
    np.testing.assert_array_equal(flat.targets[her], tracked_next)
    # The copy reached its target exactly, so its reward is the stimulation cost alone, written out here by hand
    # (tasks.reward_terms: -mean over channels of a, or of a^2 with the "square" cost; no change term in these specs).
    assert spec.change_weight == 0.0
    a = actions.astype(np.float64)
    cost = (a * a if spec.stimulation_cost == "square" else a).mean(axis=-1)
    np.testing.assert_allclose(flat.rewards[her], -cost, rtol=1e-6)
    assert not np.allclose(flat.rewards[real], -cost)  # the real rows' targets were missed: they carry tracking error
    np.testing.assert_array_equal(flat.actions[her], actions)
    np.testing.assert_array_equal(flat.reps[her], flat.reps[real])
    np.testing.assert_array_equal(flat.next_reps[her], flat.next_reps[real])
    # Next target: the relabelled target of step t+1, held at the last step of each episode.
    start = 0
    for e in episodes:
        rows = slice(n_real + start, n_real + start + e.num_steps)
        reached = e.obs[1:, spec.tracked_index]
        np.testing.assert_array_equal(flat.next_targets[rows][:-1], reached[1:])
        assert flat.next_targets[rows][-1] == reached[-1]
        start += e.num_steps


def test_without_her_only_real_rows() -> None:
    spec = arm_task("horizontal")
    episodes = [random_episode(spec, 7, 2, 0)]
    flat = flatten_episodes(episodes, identity_reps(ObservationScaler(spec), episodes), spec, her=False)
    assert len(flat.rewards) == 7 and not flat.hindsight.any()


def test_flatten_rejects_misaligned_representations() -> None:
    spec = arm_task("vertical")
    episode = random_episode(spec, 5, 1, 0)
    with pytest.raises(ValueError, match="representations"):
        flatten_episodes([episode], [np.zeros((5, 3), np.float32)], spec, her=True)


def test_flat_buffer_batches_concatenate_rep_and_normalised_target() -> None:
    spec = cycling_task()
    scaler = ObservationScaler(spec)
    episodes = [random_episode(spec, 20, 6, s) for s in range(2)]
    buffer = build_flat_buffer(episodes, lambda eps: identity_reps(scaler, list(eps)), scaler, her=True)
    assert len(buffer) == 80
    batch = buffer.sample(16, torch.Generator().manual_seed(0))
    assert batch.obs.shape == (16, scaler.feature_dim + 1) and batch.next_obs.shape == batch.obs.shape
    assert batch.actions.shape == (16, 6) and batch.rewards.shape == (16,) and batch.dones.shape == (16,)
    assert all(t.dtype == torch.float32 for t in batch)
    np.testing.assert_allclose(buffer.obs[:, -1].numpy(), scaler.target_norm(buffer.transitions.targets))
    again = buffer.sample(16, torch.Generator().manual_seed(0))
    assert all(torch.equal(a, b) for a, b in zip(batch, again, strict=True))


def test_flat_buffer_keeps_dones() -> None:
    spec = arm_task("vertical")
    episode = random_episode(spec, 4, 1, 0)._replace(terminated=np.array([False, False, False, True]))
    scaler = ObservationScaler(spec)
    buffer = FlatBuffer(flatten_episodes([episode], identity_reps(scaler, [episode]), spec, her=True), scaler)
    np.testing.assert_array_equal(buffer.dones.numpy(), [0, 0, 0, 1, 0, 0, 0, 1])


def test_episode_replay_evicts_oldest_whole_episodes() -> None:
    spec = arm_task("vertical")
    replay = EpisodeReplay(capacity_steps=25)
    for seed in range(4):
        replay.add(random_episode(spec, 10, 1, seed))
    assert replay.num_steps == 20 and len(replay.episodes) == 2
    np.testing.assert_array_equal(replay.episodes[0].obs, random_episode(spec, 10, 1, 2).obs)
    big = random_episode(spec, 40, 1, 9)
    replay.add(big)
    assert replay.episodes == [big]


def test_episode_replay_rejects_bad_episodes_and_capacity() -> None:
    with pytest.raises(ValueError, match="capacity"):
        EpisodeReplay(0)
    episode = random_episode(arm_task("vertical"), 3, 1, 0)
    with pytest.raises(ValueError, match="observations"):
        EpisodeReplay(10).add(episode._replace(obs=episode.obs[:-1]))


def test_episode_replay_state_dict_round_trip() -> None:
    spec = cycling_task()
    replay = EpisodeReplay(100)
    for seed in range(3):
        replay.add(random_episode(spec, 6, 6, seed))
    restored = EpisodeReplay(1)
    restored.load_state_dict(replay.state_dict())
    assert restored.capacity_steps == 100
    for a, b in zip(replay.episodes, restored.episodes, strict=True):
        for x, y in zip(a, b, strict=True):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)


def test_error_feature_of_hindsight_rows_uses_the_relabelled_target() -> None:
    spec = cycling_task()
    scaler = ObservationScaler(spec)
    episode = random_episode(spec, 12, 6, 4)
    reps = identity_reps(scaler, [episode])
    buffer = build_flat_buffer([episode], lambda eps: reps, scaler, her=True, error_input=True)
    t = buffer.transitions
    cadence = episode.obs[:, spec.tracked_index]
    np.testing.assert_array_equal(t.tracked, np.tile(cadence[:-1], 2))
    np.testing.assert_array_equal(t.next_tracked, np.tile(cadence[1:], 2))
    real, hindsight = slice(0, 12), slice(12, 24)
    gain = 4.0 * spec.error_scale
    expected_real = np.tanh((episode.obs[:-1, spec.target_index] - cadence[:-1]) / gain)
    expected_hindsight = np.tanh((cadence[1:] - cadence[:-1]) / gain)  # target := the cadence reached next
    np.testing.assert_allclose(buffer.obs[real, -1].numpy(), expected_real, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.obs[hindsight, -1].numpy(), expected_hindsight, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(buffer.obs[:, -2].numpy(), scaler.target_norm(t.targets))
    assert buffer.obs.shape[1] == scaler.feature_dim + 2 == buffer.next_obs.shape[1]


def test_hindsight_offset_targets_a_value_reached_later_and_keeps_an_error() -> None:
    spec = arm_task("vertical")
    episode = random_episode(spec, 10, 1, seed=4)
    scaler = ObservationScaler(spec)
    reps = identity_reps(scaler, [episode])
    one = flatten_episodes([episode], reps, spec, her=True)
    default = flatten_episodes([episode], reps, spec, her=True, her_offset_steps=1)
    np.testing.assert_array_equal(one.targets, default.targets)  # 1 is the next-state copy
    three = flatten_episodes([episode], reps, spec, her=True, her_offset_steps=3)
    her = slice(10, None)
    tracked = episode.obs[:, spec.tracked_index]
    expected = tracked[np.minimum(np.arange(10) + 3, 10)]
    np.testing.assert_array_equal(three.targets[her], expected)
    np.testing.assert_array_equal(three.next_targets[her], tracked[np.minimum(np.arange(10) + 4, 10)])
    np.testing.assert_array_equal(three.next_targets[her][:-1], three.targets[her][1:])  # one relabelled trajectory
    # the step reached s[t+1], not s[t+3]: the copy keeps a tracking error (rewards below the cost alone)
    assert (three.rewards[her] < one.rewards[her] - 1e-6).sum() >= 7
    with pytest.raises(ValueError, match="offset_steps"):
        flatten_episodes([episode], reps, spec, her=True, her_offset_steps=0)
