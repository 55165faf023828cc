"""Results as data: ``fesrl.runs.load(path)`` reads a run's or a sweep's metrics and training curves.

The same loader ``fesrl report`` uses (``fesrl.eval.run_collection.collect``), returned as plain Python and numpy,
and as pandas DataFrames when pandas is installed (it is optional)::

    import fesrl.runs
    results = fesrl.runs.load("outputs/comparison")        # a run, a sweep, or a folder above them
    results.metric("rmse", trajectory="ramp")              # {controller: array over seeds}
    seeds, errors = results.curve_matrix("vertical", "sac_gru")  # (S,), (S, E): mean |error| per episode
    results.rows()                                         # one dict per (run, controller, trajectory)
    results.to_pandas()                                    # the same rows as a DataFrame

Evaluations carry their episode log (``Evaluation.mcap``; read it with ``fesrl.logging.mcap_read.read_episode``).
Runs that cannot be read are in ``skipped`` with the reason, never an exception.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fesrl.eval.run_collection import PID_SHIPPED, PID_TUNED, Collection, Evaluation, Sweep, TrainingCurve, collect

__all__ = ["PID_SHIPPED", "PID_TUNED", "Evaluation", "Results", "Sweep", "TrainingCurve", "load"]

PathLike = str | os.PathLike[str]


def _matches(item: Evaluation | TrainingCurve, filters: dict[str, Any]) -> bool:
    return all(value is None or getattr(item, key) == value for key, value in filters.items())


def _overrides(run_dir: Path) -> str:
    """The job's command-line overrides (Hydra's ``.hydra/overrides.yaml``), ``command=`` left out; "" if none."""
    try:
        overrides = yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return ""
    if not isinstance(overrides, list):
        return ""
    return " ".join(str(o) for o in overrides if not str(o).startswith(("command=", "hydra.job.name=")))


@dataclass
class Results(Collection):
    """Everything found under the loaded paths (see ``fesrl.eval.run_collection.Collection`` for the fields).

    ``evaluations``: one ``Evaluation`` per (scenario, trajectory, controller, seed), metrics as in ``metrics.json``;
    ``curves``/``unevaluated``: training curves of evaluated and of train-only runs; ``sweeps``, ``skipped``
    (path, reason), ``notes`` (runs replaced by a later one), ``wall_s`` (run wall times per controller).
    """

    def select(self, *, scenario: str | None = None, trajectory: str | None = None, controller: str | None = None,
               seed: int | None = None) -> list[Evaluation]:  # fmt: skip
        """The evaluations matching every filter given, sorted by (scenario, trajectory, controller, seed)."""
        filters = {"scenario": scenario, "trajectory": trajectory, "controller": controller, "seed": seed}
        return sorted((e for e in self.evaluations if _matches(e, filters)), key=lambda e: e.key)

    def metric(self, name: str, *, scenario: str | None = None, trajectory: str | None = None,
               controller: str | None = None) -> dict[str, np.ndarray]:  # fmt: skip
        """``{controller: values of metric name over the selected evaluations, by seed}``; NaN where missing.

        ``final_force_percent.<channel>`` names one channel's final % max force.
        """
        out: dict[str, list[float]] = {}
        for evaluation in self.select(scenario=scenario, trajectory=trajectory, controller=controller):
            out.setdefault(evaluation.controller, []).append(_number(evaluation.metrics, name))
        return {label: np.asarray(values, dtype=np.float64) for label, values in out.items()}

    def training(self, *, scenario: str | None = None, controller: str | None = None,
                 evaluated_only: bool = False) -> list[TrainingCurve]:  # fmt: skip
        """Training curves (of evaluated runs, and of train-only runs unless ``evaluated_only``), sorted."""
        curves = self.curves if evaluated_only else [*self.curves, *self.unevaluated]
        filters = {"scenario": scenario, "controller": controller}
        return sorted((c for c in curves if _matches(c, filters)), key=lambda c: (c.scenario, c.controller, c.seed))

    def curve_matrix(
        self, scenario: str, controller: str, key: str = "mean_abs_error"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Seeds ``(S,)`` and a history column per seed and episode ``(S, E)``, NaN-padded to the longest run."""
        curves = self.training(scenario=scenario, controller=controller)
        columns = [c.history.get(key, c.mean_abs_error if key == "mean_abs_error" else np.array([])) for c in curves]
        matrix = np.full((len(curves), max((len(c) for c in columns), default=0)), math.nan)
        for row, column in zip(matrix, columns, strict=True):
            row[: len(column)] = column
        return np.asarray([c.seed for c in curves], dtype=np.int64), matrix

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per evaluation: scenario, trajectory, controller, seed, every scalar metric,
        ``final_force_percent.<channel>``, ``run_dir``, ``mcap`` and the job's ``overrides``."""
        rows = []
        for e in self.select():
            row: dict[str, Any] = {"scenario": e.scenario, "trajectory": e.trajectory, "controller": e.controller,
                                   "seed": e.seed}  # fmt: skip
            for key, value in e.metrics.items():
                if isinstance(value, dict):
                    row |= {f"{key}.{k}": v for k, v in value.items() if _scalar(v)}
                elif _scalar(value):
                    row[key] = value
            row |= {"run_dir": str(e.run_dir), "mcap": str(e.mcap), "overrides": _overrides(e.run_dir)}
            rows.append(row)
        return rows

    def training_rows(self) -> list[dict[str, Any]]:
        """One flat dict per training episode of every curve: scenario, controller, seed, run_dir, history columns."""
        rows = []
        for c in self.training():
            history = c.history or {"episode": np.arange(len(c.mean_abs_error)), "mean_abs_error": c.mean_abs_error}
            for i in range(len(c.mean_abs_error)):
                row = {"scenario": c.scenario, "controller": c.controller, "seed": c.seed, "run_dir": str(c.run_dir)}
                rows.append(row | {k: float(v[i]) for k, v in history.items()})
        return rows

    def to_pandas(self) -> Any:
        """``rows()`` as a ``pandas.DataFrame`` (needs pandas)."""
        return _pandas().DataFrame(self.rows())

    def training_to_pandas(self) -> Any:
        """``training_rows()`` as a ``pandas.DataFrame`` (needs pandas)."""
        return _pandas().DataFrame(self.training_rows())


def _scalar(value: object) -> bool:
    return value is None or isinstance(value, str | int | float)


def _number(metrics: dict[str, Any], name: str) -> float:
    group, _, key = name.partition(".")
    value = (metrics.get(group) or {}).get(key) if key and isinstance(metrics.get(group), dict) else metrics.get(name)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def _pandas() -> Any:
    try:
        import pandas
    except ImportError:
        raise ImportError("fesrl.runs: to_pandas needs pandas (pip install pandas); rows() gives plain dicts") from None
    return pandas


def load(*paths: PathLike | Sequence[PathLike]) -> Results:
    """Read every run in or under ``paths`` (run directories, multirun directories, or folders above them).

    Same rules as ``fesrl report``: a later path's run replaces an earlier one with the same (scenario, trajectory,
    controller, seed), noted in ``notes``; missing or unreadable runs go to ``skipped``.
    """
    flat: list[Path] = []
    for path in paths:
        flat += [Path(p) for p in path] if isinstance(path, list | tuple) else [Path(path)]  # type: ignore[arg-type]
    if not flat:
        raise TypeError("fesrl.runs.load: give at least one run or sweep directory")
    return Results(**vars(collect(flat)))
