"""The target preview: the target some control periods ahead in the observation, for the env and the SAC agent."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from fesrl.config import ConfigError
from fesrl.control.base import Transition
from fesrl.control.replay import Episode, FlatBuffer, flatten_episodes
from fesrl.control.sac_checkpoint import CheckpointError
from fesrl.control.sac_gru import SACGRUAgent
from fesrl.control.sac_gru_config import SACGRUConfig
from fesrl.control.state_rep import ObservationScaler
from fesrl.envs.scenarios import make_env
from fesrl.envs.tasks import arm_task, cycling_task, preview_steps_of, reward_terms, with_target_preview
from fesrl.envs.trajectories import target_at, test_trajectory

torch.set_num_threads(1)

PREVIEW = (3, 8)
"""Preview of the tests, control periods (0.3 and 0.8 s on the arm)."""
SPEC = with_target_preview(arm_task("vertical"), PREVIEW)
TINY = SACGRUConfig(hidden_sizes=(16, 16), batch_size=16, updates_per_episode=4, gru_hidden=6, gru_epochs=1,
                    gru_bptt_steps=8, warmup_episodes=1, seed=5)  # fmt: skip


def test_the_previews_follow_the_target_with_its_range() -> None:
    assert SPEC.obs_names == ("elbow_angle_deg", "elbow_velocity_deg_s", "target_angle_deg",
                              "target_angle_deg_ahead_3_steps", "target_angle_deg_ahead_8_steps")  # fmt: skip
    assert SPEC.preview_indices == (3, 4) and SPEC.goal_indices == (2, 3, 4)
    assert SPEC.obs_low[3:] == (0.0, 0.0) and SPEC.obs_high[3:] == (130.0, 130.0)
    assert with_target_preview(arm_task("vertical"), ()) == arm_task("vertical")
    cycling = with_target_preview(cycling_task(), (2,))
    assert cycling.obs_names[-1] == "target_cadence_rpm_ahead_2_steps" and cycling.obs_low[-1] == -20.0
    with pytest.raises(ValueError, match="already has previews"):
        with_target_preview(SPEC, (1,))
    with pytest.raises(ValueError, match="increasing whole numbers"):
        dataclasses.replace(SPEC, preview_steps=(8, 3))
    with pytest.raises(ValueError, match="observation entries"):
        dataclasses.replace(arm_task("vertical"), preview_steps=(1,))


@pytest.mark.parametrize(("seconds", "says"), [
    ([0.25], "0.25 s is not a whole number of control periods (0.1 s)"),
    ([0.8, 0.3], "must increase"),
    ([0.0], "0.0 must be in (0, 5] s"),
    ([6.0], "6.0 must be in (0, 5] s"),
])  # fmt: skip
def test_a_preview_in_seconds_must_be_whole_increasing_control_periods(seconds: list[float], says: str) -> None:
    assert preview_steps_of([0.3, 0.8], 0.1) == PREVIEW and preview_steps_of([], 0.1) == ()
    with pytest.raises(ValueError) as caught:
        preview_steps_of(seconds, 0.1)
    assert says in str(caught.value) and str(seconds) in str(caught.value)


def test_a_bad_preview_is_refused_before_anything_runs() -> None:
    from hydra import compose, initialize_config_module

    from fesrl.runner.checks import check_physics_step

    with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
        good = compose("config", ["scenario.env.target_preview_s=[0.3,0.8]"])
        bad = compose("config", ["scenario.env.target_preview_s=[0.25]"])
    check_physics_step(good)
    with pytest.raises(ConfigError, match=r"scenario\.env\.target_preview_s=\[0\.25\]: 0\.25 s is not a whole"):
        check_physics_step(bad)


def test_the_env_shows_the_trajectory_ahead_and_holds_its_end() -> None:
    env = make_env("vertical", target_preview_s=[0.3, 0.8])
    assert env.task == dataclasses.replace(SPEC, change_weight=2.0) and env.observation_space.shape == (5,)
    obs, _ = env.reset(seed=0, options={"trajectory": "square_70_20"})
    points = test_trajectory("vertical", "square_70_20")
    steps = round(points[-1, 0] / env.dt)
    for step in range(steps):
        expected = target_at(points, (step + np.array([0, 3, 8])).clip(max=steps) * env.dt)
        np.testing.assert_allclose(obs[2:], expected, atol=1e-4, err_msg=f"step {step}")
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.array([0.2]))
    np.testing.assert_allclose(obs[3:], obs[2], atol=1e-4)  # past the end: the last target


def test_the_measured_features_leave_the_previews_out() -> None:
    plain, preview = ObservationScaler(arm_task("vertical")), ObservationScaler(SPEC)
    assert preview.feature_dim == plain.feature_dim == 2
    obs = np.array([[40.0, 5.0, 60.0, 70.0, 20.0]], np.float32)
    np.testing.assert_array_equal(preview.features(obs), plain.features(obs[:, :3]))


def synthetic_episode(steps: int, seed: int) -> Episode:
    rng = np.random.default_rng(seed)
    angle = rng.uniform(10.0, 110.0, steps + 1).astype(np.float32)
    target = np.repeat(rng.uniform(20.0, 100.0, steps // 5 + 4), 5)[: steps + 1 + 8].astype(np.float32)
    obs = np.stack([angle, rng.normal(0, 50, steps + 1), target[: steps + 1],
                    target[3 : steps + 4], target[8 : steps + 9]], axis=1).astype(np.float32)  # fmt: skip
    actions = rng.uniform(0.0, 1.0, (steps, 1)).astype(np.float32)
    rewards = reward_terms(obs[1:, 0], obs[:-1, 2], actions, SPEC)["total"].astype(np.float32)
    return Episode(obs, actions, rewards, np.zeros(steps, dtype=bool))


def test_hindsight_copies_preview_the_values_reached_later() -> None:
    episode = synthetic_episode(12, 0)
    reps = [ObservationScaler(SPEC).features(episode.obs)]
    flat = flatten_episodes([episode], reps, SPEC, her=True)
    real, her = slice(0, 12), slice(12, None)
    np.testing.assert_array_equal(flat.previews[real], episode.obs[:-1, 3:])
    np.testing.assert_array_equal(flat.next_previews[real], episode.obs[1:, 3:])
    angle, t = episode.obs[:, 0], np.arange(12)
    np.testing.assert_array_equal(flat.targets[her], angle[t + 1])
    for column, ahead in enumerate(PREVIEW):  # the copy's target is s[t+1]; its previews, s[t+1+k], held at the end
        np.testing.assert_array_equal(flat.previews[her, column], angle[np.minimum(t + 1 + ahead, 12)])
        np.testing.assert_array_equal(flat.next_previews[her, column], angle[np.minimum(t + 2 + ahead, 12)])


def test_the_agent_acts_on_the_previews_as_it_learns_from_them(tmp_path) -> None:
    agent = SACGRUAgent(SPEC, 1, TINY)
    assert agent.nets.actor.trunk[0].in_features == TINY.gru_hidden + 3  # the target and its two previews
    episode = synthetic_episode(20, 1)
    agent.reset(episode.obs[0])
    acted = []
    for t in range(20):
        acted.append(agent.act(episode.obs[t]))
        agent.observe(Transition(episode.obs[t], episode.actions[t], float(episode.rewards[t]), episode.obs[t + 1],
                                 False, t == 19))  # fmt: skip
    stored = agent.replay.episodes[-1]
    buffer = FlatBuffer(flatten_episodes([stored], agent._encode([stored]), SPEC, her=False), agent.scaler)
    goal = agent.scaler.target_norm(stored.obs[:-1, 2:])
    np.testing.assert_allclose(buffer.obs[:, -3:].numpy(), goal, rtol=1e-6)
    with torch.no_grad():
        recomputed = agent.nets.actor.deterministic(buffer.obs).numpy()
    np.testing.assert_allclose(recomputed, np.array(acted), atol=1e-5)
    changed = episode.obs[5].copy()
    changed[4] = 120.0  # only the far preview differs: the action must too
    agent.reset(episode.obs[5])
    first = agent.act(episode.obs[5])
    agent.reset(changed)
    assert not np.allclose(agent.act(changed), first)
    assert agent.learn()["charts/buffer_transitions"] == 40.0  # the episode and its hindsight copy
    agent.save(tmp_path / "agent.pt")
    assert SACGRUAgent.load(tmp_path / "agent.pt", SPEC, 1).task == SPEC
    with pytest.raises(CheckpointError, match=r"sees the target \[3, 8\] control periods ahead, the task \[\]"):
        SACGRUAgent.load(tmp_path / "agent.pt", arm_task("vertical"), 1)
    with pytest.raises(CheckpointError, match=r"the task \[2, 8\]: set scenario.env.target_preview_s"):
        SACGRUAgent.load(tmp_path / "agent.pt", with_target_preview(arm_task("vertical"), (2, 8)), 1)


def test_a_pid_with_a_lead_takes_its_error_against_the_previewed_target(tmp_path) -> None:
    from fesrl.control.pid import PidConfig, PidController, PidFileError

    config = PidConfig.for_scenario("vertical", target_lead_steps=3)
    leading = PidController("vertical", config=config, preview_steps=PREVIEW)
    plain = PidController("vertical")
    obs = np.array([40.0, 0.0, 30.0, 70.0, 20.0], np.float32)  # the target now 30 deg, in 3 steps 70, in 8 steps 20
    leading.reset(obs)
    plain.reset(obs[:3])
    for _ in range(3):
        np.testing.assert_array_equal(leading.act(obs), plain.act(np.array([40.0, 0.0, 70.0], np.float32)))
    with pytest.raises(ValueError, match=r"leading the target by 3 control period\(s\) needs that preview"):
        PidController("vertical", config=config, preview_steps=(8,))
    leading.save(tmp_path / "pid_gains.yaml")
    assert PidController.load(tmp_path / "pid_gains.yaml", preview_steps=PREVIEW).config.target_lead_steps == 3
    with pytest.raises(PidFileError, match=r"leads the target by 3 control period.*target_preview_s to include it"):
        PidController.load(tmp_path / "pid_gains.yaml")
    with pytest.raises(ValueError, match="target_lead_steps must be a whole number >= 0"):
        PidConfig(target_lead_steps=-1)
