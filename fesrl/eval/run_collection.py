"""Find and read finished runs for ``fesrl report``: their ``metrics.json``, configs and evaluation MCAP paths.

A run directory holds ``metrics.json`` (written by ``fesrl run|eval|train|tune``); a multirun directory holds
``multirun.yaml`` and one job directory per job (``<num>_<scenario>_<controller>_seed<seed>``). Anything missing or
unreadable becomes a ``Skipped`` entry naming the path and the reason, never an exception.

Controller labels: an RL run's own name (``sac_gru``, ``sac_mlp``); ``pid (shipped)`` for the shipped gains (the
baseline every RL ``fesrl run`` evaluates, or ``fesrl eval controller=pid`` without a gains file); ``pid (tuned)``
for gains tuned by CMA-ES (``fesrl run controller=pid``, or ``eval`` with ``controller.gains=<file>``);
``sac_gru (pre-trained)`` for an evaluation of a real session's pre-trained weights.
A run made with other settings than the defaults carries them in brackets, from its command-line overrides of
``VARIANT_KEYS`` (``variant``): ``sac_gru [stimulation_change_weight=8.0]``, ``pid (tuned) [tv_weight=2.0]``, ``sac_gru
[paper_exact]``; the shipped PID each RL run evaluates keeps its plain label (its settings do not change).
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fesrl.logging.run_record import RecordError, RunRecord, read_record

PID_SHIPPED = "pid (shipped)"
PID_TUNED = "pid (tuned)"
SKIP_DIRS = frozenset({".submitit", ".hydra", "baseline_pid", "episodes", "figures", "checkpoints"})
"""Directory names never searched for runs: submitit's job files, Hydra's copies, a run's own outputs."""
JOB_DIR = re.compile(r"^(\d+)_")
VARIANT_KEYS = frozenset({
    "scenario.env.stimulation_change_weight", "scenario.env.error_scale", "scenario.env.crank_load_nm_s_rad",
    "scenario.env.target_preview_s",
    "controller.agent.her", "controller.agent.action_pattern", "controller.agent.observation_input",
    "controller.agent.error_input", "controller.agent.target_entropy_per_channel", "controller.agent.use_gru",
    "controller.agent.her_offset_steps", "controller.agent.smooth_temporal", "controller.agent.smooth_spatial",
    "controller.agent.smooth_sigma", "controller.agent.incremental_step", "stimulator.device",
    "stimulator.modulation", "stimulator.max_slew_per_s",
    "controller.tune.tv_weight", "controller.derivative_filter_s", "controller.train.person", "person", "profile",
})  # fmt: skip
"""Overridden settings that make a run a variant of its controller (``variant``), with every ``person.*`` key.
Budgets, trajectories and seeds are not: a run with a smaller budget is the same controller, trained less."""
LAUNCHER_OVERRIDES = ("hydra/launcher=", "hydra.launcher.")
"""Hydra overrides of a sweep shown with its command (the sweep directory is shown apart)."""


@dataclass(frozen=True)
class Evaluation:
    """One controller on one test trajectory in one run.

    Attributes:
        scenario, trajectory, controller, seed: what was evaluated (controller is a label, see the module docstring).
        metrics: that trajectory's entry of ``metrics.json`` (``rmse``, ``unit``, ...).
        mcap: the evaluation episode's log (may be missing).
        run_dir: the run it came from.
        config: the run's resolved config (``config.yaml``; empty when unreadable).
    """

    scenario: str
    trajectory: str
    controller: str
    seed: int
    metrics: dict[str, Any]
    mcap: Path
    run_dir: Path
    config: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def key(self) -> tuple[str, str, str, int]:
        return self.scenario, self.trajectory, self.controller, self.seed


@dataclass(frozen=True)
class TrainingCurve:
    """One RL run's training: per-episode mean absolute tracking error (unit), ``(E,)``, and every numeric column
    of its ``metrics.json`` history (``episode``, ``mean_abs_error``, ``return``, ``wall_s``, the losses), ``(E,)``
    each, NaN where an episode lacks it."""

    scenario: str
    controller: str
    seed: int
    mean_abs_error: np.ndarray
    run_dir: Path
    history: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Sweep:
    """A multirun directory: the command that made it, and each job's overrides (None when unknown)."""

    path: Path
    command: str
    jobs: tuple[str, ...] | None


@dataclass
class Collection:
    """Everything ``collect`` found: evaluations, training curves, sweeps, and what it skipped and why."""

    evaluations: list[Evaluation] = field(default_factory=list)
    curves: list[TrainingCurve] = field(default_factory=list)
    sweeps: list[Sweep] = field(default_factory=list)
    skipped: list[tuple[Path, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_s: dict[str, list[float]] = field(default_factory=dict)
    unevaluated: list[TrainingCurve] = field(default_factory=list)
    """Training curves of runs skipped for having no evaluation (``fesrl train``): not in the report."""


class RunError(Exception):
    """A run directory that cannot be used; the message says why (``curve``: its training, if it has one)."""

    def __init__(self, message: str, curve: TrainingCurve | None = None) -> None:
        super().__init__(message)
        self.curve = curve


def _config(run_dir: Path) -> dict[str, Any]:
    try:
        config = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return config if isinstance(config, dict) else {}


def variant(run_dir: Path) -> str:
    """How a run's settings differ from the defaults, from its Hydra overrides of ``VARIANT_KEYS``: ``key=value`` by
    the key's last part (``stimulation_change_weight=8.0``), a profile by its name, comma-separated; "" for none
    (or no overrides file). ``profile=quick`` (the default) is left out."""
    try:
        overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return ""
    parts = []
    for override in overrides if isinstance(overrides, list) else []:
        key, _, value = str(override).lstrip("+").partition("=")
        if not (key in VARIANT_KEYS or key.startswith("person.")) or str(override) == "profile=quick":
            continue
        name = "train.person" if key == "controller.train.person" else key.rsplit(".", 1)[-1]
        parts.append(value if key == "profile" else f"{name}={value}")
    return ", ".join(parts)


def run_label(controller: str, command: str, config: dict[str, Any], run_dir: Path) -> str:
    """A run's controller label (module docstring): its name, or the PID's source, and its ``variant``."""
    kind = (config.get("controller") or {}).get("kind")  # fesrl.runner.controllers.KINDS
    tuned = kind == "pid" if kind is not None else controller == "pid"  # a run from before controller.kind
    label = pid_label(command, config) if tuned else sac_label(controller, command, config)
    differs = variant(run_dir)
    return f"{label} [{differs}]" if differs else label


def sac_label(controller: str, command: str, config: dict[str, Any]) -> str:
    """An RL run's name; ``<name> (pre-trained)`` for an ``eval`` of a real session's pre-trained weights
    (``checkpoints/pretrained.pt``, before fine-tuning on the person)."""
    checkpoint = str((config.get("controller") or {}).get("checkpoint") or "")
    return f"{controller} (pre-trained)" if command == "eval" and checkpoint.endswith("pretrained.pt") else controller


def pid_label(command: str, config: dict[str, Any]) -> str:
    """``pid (tuned)`` for a run that tuned its gains or loaded a gains file, else ``pid (shipped)``."""
    gains = (config.get("controller") or {}).get("gains")
    return PID_TUNED if command == "run" or gains else PID_SHIPPED


def read_run(run_dir: Path) -> tuple[list[Evaluation], TrainingCurve | None, float | None]:
    """The evaluations, training curve and wall time (s) of the run in ``run_dir``; raises ``RunError``."""
    try:
        record = read_record(run_dir)
    except RecordError as error:
        raise RunError(str(error)) from None
    scenario, controller, seed, command = record.scenario, record.controller, record.seed, record.command
    curve = training_curve(record, run_dir)
    if not record.eval:
        raise RunError(f"no evaluation results (command={command}; an unfinished run, or train/tune only)", curve)
    config = _config(run_dir)
    label = run_label(controller, command, config, run_dir)
    if curve is not None:
        curve = replace(curve, controller=label)
    sources = [(label, record.eval, run_dir)]
    if record.baseline_pid is not None:
        sources.append((PID_SHIPPED, record.baseline_pid, run_dir / "baseline_pid"))
    evaluations = []
    for name, table, log_dir in sources:
        for trajectory, values in table.items():
            if not isinstance(values, dict) or not isinstance(values.get("rmse"), int | float):
                raise RunError(f"metrics.json: {name} on {trajectory} has no numeric rmse")
            mcap = log_dir / "episodes" / f"eval_{trajectory}.mcap"
            evaluations.append(Evaluation(scenario, str(trajectory), name, seed, values, mcap, run_dir, config))
    return evaluations, curve, record.wall_s


def training_curve(record: RunRecord, run_dir: Path) -> TrainingCurve | None:
    """The RL training history of a run record as arrays; None for a PID run or a run that did not train."""
    if record.train is None or not record.train.history:
        return None
    rows = record.train.history
    keys = dict.fromkeys(k for row in rows for k, v in row.items() if isinstance(v, int | float))
    columns = {k: np.asarray([row.get(k, math.nan) for row in rows], dtype=np.float64) for k in keys}
    errors = columns.get("mean_abs_error", np.full(len(rows), math.nan))
    return TrainingCurve(record.scenario, record.controller, record.seed, errors, run_dir, columns)


def sweep_jobs(path: Path) -> Sweep:
    """The command line and expected job count recorded in a multirun directory's ``multirun.yaml``."""
    try:
        hydra = yaml.safe_load((path / "multirun.yaml").read_text())["hydra"]
        task = [str(o) for o in hydra["overrides"]["task"]]
        job = str(hydra["job"]["name"])
        launcher = [str(o) for o in hydra["overrides"].get("hydra", []) if str(o).startswith(LAUNCHER_OVERRIDES)]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return Sweep(path, "(unreadable multirun.yaml)", None)
    shown = [o for o in task if not o.startswith("command=")]
    command = " ".join(["fesrl", job, "-m", *shown, *launcher])
    try:
        jobs: tuple[str, ...] | None = tuple(
            " ".join(o for o in job if not o.startswith("command=")) for job in expand_sweep(task)
        )
    except Exception:  # an override Hydra's parser rejects: the jobs are unknown, not fatal
        jobs = None
    return Sweep(path, command, jobs)


def expand_sweep(overrides: Sequence[str]) -> list[list[str]]:
    """The jobs of a basic Hydra sweep: the Cartesian product of each override's values, in Hydra's order.

    Built on Hydra's public override parser (what ``BasicSweeper.split_arguments`` does, without its internals);
    raises on a range or interval sweep, which the basic sweeper does not run either.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    choices = []
    for override in OverridesParser.create().parse_overrides(list(overrides)):
        key = override.get_key_element()
        if not override.is_sweep_override():
            choices.append([f"{key}={override.get_value_element_as_str()}"])
        elif override.is_discrete_sweep():
            choices.append([f"{key}={value}" for value in override.sweep_string_iterator()])
        else:
            raise ValueError(f"{key}: the basic sweeper runs discrete sweeps only")
    return [list(job) for job in itertools.product(*choices)]


def _candidate_dirs(root: Path) -> Iterable[Path]:
    """``root`` and every directory below it, except those in ``SKIP_DIRS``, in sorted order."""
    yield root
    try:
        children = sorted(p for p in root.iterdir() if p.is_dir() and p.name not in SKIP_DIRS)
    except OSError:
        return
    for child in children:
        yield from _candidate_dirs(child)


def _is_run_dir(path: Path) -> bool:
    return (path / "metrics.json").is_file() or (path / "config.yaml").is_file() or (path / ".hydra").is_dir()


def find_runs(paths: Sequence[Path], collection: Collection) -> list[Path]:
    """Run directories in or under ``paths``; missing paths, failed jobs and absent jobs go to ``skipped``."""
    runs: list[Path] = []
    for root in paths:
        if not root.exists():
            collection.skipped.append((root, "no such file or directory"))
            continue
        if root.is_file():
            root = root.parent
        found = 0
        for path in _candidate_dirs(root):
            if (path / "multirun.yaml").is_file():
                collection.sweeps.append(sweep_jobs(path))
                _check_jobs(path, collection.sweeps[-1], collection)
            if _is_run_dir(path) and not (path / "multirun.yaml").is_file():
                found += 1
                runs.append(path)
        if found == 0:
            collection.skipped.append((root, "no run directories (metrics.json or config.yaml) found"))
    return list(dict.fromkeys(runs))


def _check_jobs(path: Path, sweep: Sweep, collection: Collection) -> None:
    """Name the jobs of a multirun that have no directory at all (never started, or removed)."""
    numbers = {int(m.group(1)) for p in path.iterdir() if p.is_dir() and (m := JOB_DIR.match(p.name))}
    expected = len(sweep.jobs) if sweep.jobs is not None else max(numbers, default=-1) + 1
    for missing in sorted(set(range(expected)) - numbers):
        what = f" ({sweep.jobs[missing]})" if sweep.jobs is not None else ""
        collection.skipped.append((path / f"{missing}_*", f"job {missing}{what} has no directory (never started?)"))


def collect(paths: Sequence[Path]) -> Collection:
    """Read every run in or under ``paths`` (run or multirun directories), skipping and naming the bad ones.

    When two runs give the same (scenario, trajectory, controller, seed), the later path wins and the other is
    named in ``notes`` if their RMSEs differ (the shipped PID evaluated again by each RL run of a sweep does not).
    """
    collection = Collection()
    chosen: dict[tuple[str, str, str, int], Evaluation] = {}
    walls: dict[Path, tuple[str, float]] = {}
    for run_dir in find_runs([Path(p) for p in paths], collection):
        if not (run_dir / "metrics.json").is_file():
            collection.skipped.append((run_dir, "no metrics.json (the job failed or is still running?)"))
            continue
        try:
            evaluations, curve, wall_s = read_run(run_dir)
        except RunError as error:
            collection.skipped.append((run_dir, str(error)))
            if error.curve is not None:
                collection.unevaluated.append(error.curve)
            continue
        for evaluation in evaluations:
            if evaluation.key in chosen and chosen[evaluation.key].metrics.get("rmse") != evaluation.metrics["rmse"]:
                old = chosen[evaluation.key].run_dir
                collection.notes.append(f"{'/'.join(map(str, evaluation.key))}: {run_dir} replaces {old}")
            chosen[evaluation.key] = evaluation
        if curve is not None:
            collection.curves = [c for c in collection.curves if (c.scenario, c.controller, c.seed) !=
                                 (curve.scenario, curve.controller, curve.seed)] + [curve]  # fmt: skip
        if wall_s is not None:
            walls[run_dir] = (evaluations[0].controller, wall_s)
    collection.evaluations = list(chosen.values())
    still_used = {(e.run_dir, e.controller) for e in collection.evaluations}
    for run_dir, (controller, wall_s) in walls.items():  # a run whose own results were all replaced does not count
        if (run_dir, controller) in still_used:
            collection.wall_s.setdefault(controller, []).append(wall_s)
    return collection
