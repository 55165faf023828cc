"""CMA-ES tuning of the vertical PID on the real env, and a hand-set PID holding a constant target."""

from __future__ import annotations

import numpy as np
import pytest

from fesrl.control.pid import PidController, PidGains
from fesrl.control.pid_tuning import change_penalty, episode_fitness, tune_pid
from fesrl.control.rollout import run_episode
from fesrl.envs.scenarios import make_env
from fesrl.measures import rmse

POOR_START = PidGains(kp=1e-3, ki=1e-3, kd=1e-4)
"""Gains far too low: the integrator needs most of a 10 s episode to lift the arm."""

SEARCH = {"sigma0": 1.0, "log10_bounds": ((-5.0, -5.0, -6.0), (0.0, 0.0, -1.0))}
"""Step size and bounds of the tiny search (tune_pid has no defaults for them; the CLI's are in pid.yaml)."""


def tiny_tuning(workers: int):
    return tune_pid(
        "vertical",
        budget_evaluations=8,  # the start + one generation of 7
        episodes_per_eval=2,
        episode_s=10.0,
        workers=workers,
        seed=1,
        initial_gains=POOR_START,
        **SEARCH,
    )


def test_tiny_cma_run_improves_on_a_poor_start_and_is_deterministic(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = tiny_tuning(workers=2)
    assert first.evaluations == 8 and len(first.history) == 8
    assert first.episode_rested == (False, True)  # "mixed": one random start, one rested start
    assert first.history[0]["rmse"] == first.initial_rmse
    assert first.best_rmse < 0.6 * first.initial_rmse
    assert first.best_rmse == min(h["rmse"] for h in first.history)
    again = tiny_tuning(workers=1)  # same seed, other worker count: same episodes, same samples, same answer
    assert again.gains == first.gains
    assert again.best_rmse == first.best_rmse
    assert list(tmp_path.iterdir()) == []  # cma wrote no outcmaes/ into the working directory


def test_hand_set_pid_holds_a_constant_vertical_target():
    env = make_env("vertical", fatigue="riener")
    controller = PidController("vertical", PidGains(kp=0.003, ki=0.015, kd=0.001), dt_s=env.unwrapped.dt)
    result = run_episode(env, controller, options={"trajectory": np.array([[0.0, 60.0], [30.0, 60.0]])})
    assert result.measured.shape == result.target.shape == (300,)
    assert result.stimulation.shape == (300, 1)
    settled = result.time_s > 10.0
    assert rmse(result.measured[settled], result.target[settled]) < 1.0
    assert abs(np.mean(result.measured[-20:]) - 60.0) < 0.5  # steady error of the last 2 s
    assert result.rmse == pytest.approx(rmse(result.measured, result.target))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"scenario": "rowing"}, "unknown scenario"),
        ({"budget_evaluations": 1}, "budget_evaluations"),
        ({"workers": 0}, "workers"),
        ({"initial_state": "tired"}, "initial_state"),
        ({"tv_weight": -1.0}, "tv_weight"),
        ({"tv_weight": float("nan")}, "tv_weight"),
    ],
)
def test_tune_pid_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        budget = {"budget_evaluations": 8, "episodes_per_eval": 1, "episode_s": 1.0}
        tune_pid(**{"scenario": "vertical", **budget, **SEARCH, **kwargs})


def test_change_penalty_is_sacs_change_cost_in_error_units():
    stimulation = np.array([[0.5, 0.0], [0.5, 0.2], [0.1, 0.2]])  # changes: 0.5 + 0.2 (first step from 0), 0.4
    assert change_penalty(stimulation, 0.0, 2.0) == 0.0
    assert change_penalty(stimulation, 3.0, 2.0) == pytest.approx(3.0 * 2.0 * (0.5 + 0.2 + 0.4) / 6)


def test_a_tv_weight_adds_the_episode_change_penalty_to_its_rmse():
    gains, config = (0.01, 0.04, 0.002), PidController("vertical", PidGains(0.01, 0.04, 0.002), 0.1).config
    kwargs = {"episode_s": 10.0}
    plain = episode_fitness("vertical", kwargs, gains, config, seed=3)
    penalised = episode_fitness("vertical", kwargs, gains, config, seed=3, tv_weight=8.0)
    env = make_env("vertical", episode_s=10.0)
    episode = run_episode(env, PidController("vertical", PidGains(*gains), dt_s=0.1, config=config), seed=3)
    assert plain == pytest.approx(episode.rmse)
    assert penalised == pytest.approx(episode.rmse + change_penalty(episode.stimulation, 8.0, 2.0))
    assert penalised > plain
