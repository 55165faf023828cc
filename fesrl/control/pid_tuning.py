"""Tune a scenario's PID gains with CMA-ES (``cma``) on random training trajectories.

The search runs in ``log10`` gain space within bounds (gains span decades; ``sigma0 = 1`` explores a decade around
the start, as in docs/reference/measured.md). The fitness of a candidate is the mean tracking RMSE (deg or RPM)
over ``episodes_per_eval`` random training episodes, fatigue on, drawn from a fixed set of seeds shared by every
candidate (common random numbers): the fitness is a deterministic function of the gains, so one seed gives one
result whatever the worker count. Episodes run in worker processes, each holding one env per scenario.

With ``tv_weight > 0`` each episode's fitness adds a stimulation-change penalty in the same terms as SAC's reward
(``fesrl.envs.tasks``, ``change_weight * mean|a[t] - a[t-1]|`` per step against ``|error| / error_scale``):
``RMSE + tv_weight * error_scale * TV / (T * C)`` (TV summed over the T steps and C channels), so the PID's
RMSE-vs-TV front is swept with the same weights as SAC's (``fesrl report``'s "Paper claims").
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import multiprocessing
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from fesrl.control.pid import PidConfig, PidController, PidGains

FAILED_RMSE = 1e3
"""Fitness given to a candidate whose episode produced a non-finite error."""

START_GAINS: dict[str, PidGains] = {
    "vertical": PidGains(kp=0.0078, ki=0.045, kd=0.0018),
    "horizontal": PidGains(kp=0.0078, ki=0.045, kd=0.0018),
    "cycling": PidGains(kp=0.105, ki=0.047, kd=0.0),
}
"""Default starting points of the search. Arm: the tuned vertical-elbow anchor of docs/reference/measured.md (a
slightly different model). Cycling: de Sousa et al.'s (2016) Kp = 1.0 /(rad/s), Ki = 0.45 /rad, Kd = 0, in RPM
(1 RPM = 0.1047 rad/s); a zero gain starts at its lower bound."""

InitialState = Literal["random", "rested", "mixed"]
INITIAL_STATES = ("random", "rested", "mixed")
"""How training episodes start. The arm's random initial states begin partly fatigued (fitness down to 0.6) and
fatigue within a minute, so ``random`` episodes rarely show the tuner the rested arm, whose plant gain is higher. The
test trajectories start rested; ``mixed`` shows the tuner both, though the rested phase is a short part of 90 s
episodes against the gain the fatigued phase rewards (measurements: docs/notes.md, "PID")."""


@dataclass(frozen=True)
class TuningResult:
    """Outcome of ``tune_pid``.

    Attributes:
        gains: the best gains found.
        best_rmse: their fitness, mean RMSE over the training episodes (deg or RPM), plus the stimulation-change
            penalty when ``tv_weight > 0``.
        initial_rmse: fitness of the starting gains.
        tv_weight: the penalty's weight (0: RMSE alone).
        history: one entry per evaluation, in order: ``{"evaluation", "generation", "kp", "ki", "kd", "rmse"}``
            (generation 0 is the starting guess).
        wall_s: wall-clock time of the search (s).
        evaluations: number of fitness evaluations made.
        episode_seeds: the fixed env seeds of the training episodes.
        episode_rested: per training episode, whether it started rested.
    """

    gains: PidGains
    best_rmse: float
    initial_rmse: float
    history: list[dict[str, float]] = field(repr=False)
    wall_s: float
    evaluations: int
    episode_seeds: tuple[int, ...]
    episode_rested: tuple[bool, ...]
    tv_weight: float = 0.0


# --- fitness, run in worker processes -----------------------------------------------------------------------------
_WORKER_ENVS: dict[tuple[str, tuple[tuple[str, Any], ...]], Any] = {}


def _env_key(scenario: str, env_kwargs: dict[str, Any]) -> tuple[str, str]:
    """A hashable key of the env's settings (they nest: ``person`` is a mapping)."""
    return scenario, json.dumps(env_kwargs, sort_keys=True, default=repr)


def training_episode_options(env: Any, seed: int, rested: bool) -> dict[str, Any] | None:
    """``env.reset`` options of tuning episode ``seed``: ``None`` (random start), or, ``rested``, a random
    trajectory drawn from ``seed`` with the env's settings, started the way the test trajectories are."""
    from fesrl.envs.trajectories import random_trajectory

    if not rested:
        return None
    base = env.unwrapped
    return {"trajectory": random_trajectory(np.random.default_rng(seed), base.training_targets, base.episode_s)}


def change_penalty(stimulation: np.ndarray, tv_weight: float, error_scale: float) -> float:
    """``tv_weight * error_scale * TV / (T * C)`` (deg or RPM) of applied intensities ``(T, C)``: SAC's reward cost
    on stimulation change (``fesrl.envs.tasks.reward_terms``) expressed in tracking-error units; 0 when ``tv_weight``
    is 0."""
    if tv_weight == 0.0:
        return 0.0
    stim = np.asarray(stimulation, dtype=np.float64).reshape(len(stimulation), -1)
    previous = np.vstack([np.zeros((1, stim.shape[1])), stim[:-1]])  # the first step changes from 0, as in the env
    return float(tv_weight * error_scale * np.abs(stim - previous).sum() / stim.size)


def episode_fitness(
    scenario: str,
    env_kwargs: dict[str, Any],
    gains: tuple[float, float, float],
    config: PidConfig,
    seed: int,
    rested: bool = False,
    tv_weight: float = 0.0,
) -> float:
    """Fitness (deg or RPM) of one random training episode of ``scenario`` seeded ``seed`` under a PID of
    ``gains``: its RMSE, plus ``change_penalty`` when ``tv_weight > 0`` (``error_scale``: the env's task's).

    ``rested``: start the way the test trajectories do (rested muscles, the default initial state) instead of the
    env's random initial state; the random trajectory is then drawn here from ``seed`` with the env's settings.
    The env is built once per process and kept (building the cycling model takes a while).
    """
    from fesrl.control.rollout import run_episode
    from fesrl.envs.scenarios import make_env

    key = _env_key(scenario, env_kwargs)
    if key not in _WORKER_ENVS:
        _WORKER_ENVS[key] = make_env(scenario, **env_kwargs)
    env = _WORKER_ENVS[key]
    controller = PidController(scenario, PidGains.from_array(gains), dt_s=env.unwrapped.dt, config=config,
                               preview_steps=env.unwrapped.task.preview_steps)  # fmt: skip
    episode = run_episode(env, controller, seed=seed, options=training_episode_options(env, seed, rested))
    value = episode.rmse + change_penalty(episode.stimulation, tv_weight, env.unwrapped.task.error_scale)
    return value if math.isfinite(value) else FAILED_RMSE


def _fitness(
    executor: Executor | None,
    scenario: str,
    env_kwargs: dict[str, Any],
    config: PidConfig,
    candidates: list[np.ndarray],
    seeds: tuple[int, ...],
    rested: tuple[bool, ...],
    tv_weight: float = 0.0,
) -> list[float]:
    """Mean episode fitness of each candidate (gains, not logs); episodes in the pool, or here if ``executor`` is
    None."""
    jobs = [
        (scenario, env_kwargs, tuple(float(g) for g in c), config, s, r, tv_weight)
        for c in candidates
        for s, r in zip(seeds, rested, strict=True)
    ]
    if executor is None:
        values = [episode_fitness(*job) for job in jobs]
    else:
        values = list(executor.map(episode_fitness, *zip(*jobs, strict=True)))
    per_candidate = np.asarray(values, dtype=np.float64).reshape(len(candidates), len(seeds))
    return [float(v) for v in per_candidate.mean(axis=1)]


# --- the search ----------------------------------------------------------------------------------------------------
STANDARD_START_METHODS = ("fork", "spawn", "forkserver")


def can_spawn_workers() -> bool:
    """Whether this process can start worker processes of its own.

    Not inside a sweep's joblib (loky) worker: there the global start method is ``loky``, which a spawned child
    cannot set up (``ValueError: cannot find context for 'loky'``), and the sweep already keeps the cores busy. Tuning
    then evaluates in-process; the fitness is the same whatever the worker count.
    """
    return multiprocessing.get_start_method(allow_none=True) in (None, *STANDARD_START_METHODS)


def _episode_seeds(seed: int, episodes: int) -> tuple[int, ...]:
    return tuple(int(s) for s in np.random.SeedSequence([seed, 1]).generate_state(episodes))


def _cma_seed(seed: int) -> int:
    # cma treats seed 0 (and None) as "seed from the clock": derive a nonzero one.
    return int(np.random.SeedSequence([seed, 2]).generate_state(1)[0]) % (2**31 - 2) + 1


def tune_pid(
    scenario: str,
    env_kwargs: dict[str, Any] | None = None,
    *,
    budget_evaluations: int,
    episodes_per_eval: int,
    episode_s: float,
    sigma0: float,
    log10_bounds: tuple[tuple[float, ...], tuple[float, ...]],
    workers: int = 1,
    seed: int = 0,
    progress: bool = False,
    initial_gains: PidGains | None = None,
    popsize: int | None = None,
    config: PidConfig | None = None,
    initial_state: InitialState = "mixed",
    output_dir: str | None = None,
    tv_weight: float = 0.0,
) -> TuningResult:
    """Tune the PID gains of ``scenario`` with CMA-ES in ``log10`` gain space.

    The budget, episode length, step size and bounds have no defaults here: the CLI's are ``controller.tune`` in
    ``fesrl/configs/controller/pid.yaml`` (``profile=paper``'s: ``pairings/controller_profile/pid_paper.yaml``), which
    ``fesrl.runner.tune_run.tune`` passes.

    Args:
        scenario: ``vertical``, ``horizontal`` or ``cycling``.
        env_kwargs: keyword arguments of ``make_env`` (fatigue on by default); ``episode_s`` is set from the
            argument below.
        budget_evaluations: the most fitness evaluations (the starting guess counts as one); whole CMA-ES
            generations only, at least one.
        episodes_per_eval: random training episodes per evaluation (K).
        episode_s: length of a training episode (s).
        workers: worker processes for the episodes; 1 (the default) runs them in this process.
        seed: the one seed: fixes CMA-ES's samples and the training episodes.
        progress: print one line per generation to stderr.
        initial_gains: starting point; ``None`` for ``START_GAINS[scenario]``.
        sigma0: initial CMA-ES step size in decades of gain.
        log10_bounds: ``(lower, upper)`` of ``log10([kp, ki, kd])``, each three numbers.
        popsize: CMA-ES population size; ``None`` for cma's default (7 for 3 gains).
        config: fixed PID settings; ``None`` for ``PidConfig.for_scenario(scenario)``.
        initial_state: how training episodes start: ``random`` (the env's random initial state and partly fatigued
            muscles), ``rested`` (rested muscles, default state: how the test trajectories start) or ``mixed``
            (alternating, random first). A fixed-gain PID meets both; see ``INITIAL_STATES``.
        output_dir: where cma may write its logs (``outcmaes`` files); ``None`` writes none.
        tv_weight: weight of the stimulation-change penalty added to each episode's RMSE (``change_penalty``);
            0: RMSE alone.

    Returns:
        the best gains and the search's record.
    """
    import cma  # here, not at the top: the workers never need it

    _check_arguments(scenario, budget_evaluations, episodes_per_eval, workers, initial_state, tv_weight)
    env_kwargs = {**(env_kwargs or {}), "episode_s": float(episode_s)}
    config = PidConfig.for_scenario(scenario) if config is None else config
    start = START_GAINS[scenario] if initial_gains is None else initial_gains
    lower, upper = np.asarray(log10_bounds, dtype=np.float64)
    x0 = np.clip(np.log10(np.maximum(start.as_array(), 10.0**lower)), lower, upper)
    seeds = _episode_seeds(seed, episodes_per_eval)
    rested = tuple(initial_state == "rested" or (initial_state == "mixed" and k % 2 == 1) for k in range(len(seeds)))

    began = time.perf_counter()
    with _worker_pool(workers) as executor:
        fitness = functools.partial(_fitness, executor, scenario, env_kwargs, config, seeds=seeds, rested=rested,
                                    tv_weight=tv_weight)  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cma warns about a missing matplotlib and about bounds handling
            es = cma.CMAEvolutionStrategy(list(x0), sigma0, _cma_options(lower, upper, seed, output_dir, popsize))
        history, best_x, best_rmse = _search(es, fitness, 10.0**x0, budget_evaluations, scenario if progress else None)
    return TuningResult(
        gains=PidGains.from_array(best_x),
        best_rmse=best_rmse,
        initial_rmse=history[0]["rmse"],
        history=history,
        wall_s=time.perf_counter() - began,
        evaluations=len(history),
        episode_seeds=seeds,
        episode_rested=rested,
        tv_weight=tv_weight,
    )


def _check_arguments(
    scenario: str,
    budget_evaluations: int,
    episodes_per_eval: int,
    workers: int,
    initial_state: str,
    tv_weight: float,
) -> None:
    """``ValueError`` naming the first of ``tune_pid``'s arguments that is out of range."""
    if scenario not in START_GAINS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {', '.join(START_GAINS)}")
    if budget_evaluations < 2:
        raise ValueError(f"budget_evaluations must be >= 2 (the start and one candidate), got {budget_evaluations}")
    if not (math.isfinite(tv_weight) and tv_weight >= 0.0):
        raise ValueError(f"tv_weight must be a finite number >= 0, got {tv_weight}")
    if episodes_per_eval < 1 or workers < 1:
        raise ValueError(f"episodes_per_eval and workers must be >= 1, got {episodes_per_eval} and {workers}")
    if initial_state not in INITIAL_STATES:
        raise ValueError(f"unknown initial_state {initial_state!r}; choose one of {', '.join(INITIAL_STATES)}")


def _cma_options(
    lower: np.ndarray, upper: np.ndarray, seed: int, output_dir: str | None, popsize: int | None
) -> dict[str, Any]:
    """``cma`` options: the ``log10`` bounds, a seed derived from ``seed``, quiet, logs only into ``output_dir``."""
    options: dict[str, Any] = {
        "bounds": [list(lower), list(upper)],
        "seed": _cma_seed(seed),
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0 if output_dir is None else 1,
        "verb_filenameprefix": str(output_dir or tempfile.gettempdir()) + "/outcmaes_",
    }
    if popsize is not None:
        options["popsize"] = popsize
    return options


@contextlib.contextmanager
def _worker_pool(workers: int) -> Iterator[Executor | None]:
    """A pool of ``workers`` spawned processes (shut down after), or None: evaluate here (``can_spawn_workers``)."""
    executor = None
    if workers > 1 and can_spawn_workers():
        executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        yield executor
    finally:
        if executor is not None:
            executor.shutdown()


def _search(
    es: Any,
    fitness: Callable[[list[np.ndarray]], list[float]],
    start: np.ndarray,
    budget_evaluations: int,
    label: str | None,
) -> tuple[list[dict[str, float]], np.ndarray, float]:
    """Evaluate the ``start`` gains, then whole CMA-ES generations of ``es`` (in ``log10`` gain space) while the
    budget allows (at least one); ``(history, best gains, best fitness)``. ``label``: print one line per generation
    to stderr under that name; None prints nothing."""
    initial_rmse = fitness([start])[0]
    history = [_record(0, 0, start, initial_rmse)]
    best_x, best_rmse = start, initial_rmse
    generation = 0
    while generation == 0 or len(history) + es.popsize <= budget_evaluations:
        generation += 1
        log_candidates = es.ask()
        gains = [10.0 ** np.asarray(x) for x in log_candidates]
        values = fitness(gains)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            es.tell(log_candidates, values)
        for g, v in zip(gains, values, strict=True):
            history.append(_record(len(history), generation, g, v))
            if v < best_rmse:
                best_x, best_rmse = g, v
        if label is not None:
            print(
                f"[tune_pid {label}] generation {generation} evaluations {len(history)} "
                f"best {best_rmse:.3f} gen-best {min(values):.3f} sigma {es.sigma:.3f}",
                file=sys.stderr,
                flush=True,
            )
    return history, best_x, best_rmse


def _record(evaluation: int, generation: int, gains: np.ndarray, value: float) -> dict[str, float]:
    kp, ki, kd = (float(g) for g in gains)
    return {"evaluation": evaluation, "generation": generation, "kp": kp, "ki": ki, "kd": kd, "rmse": value}
