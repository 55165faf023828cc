"""``metrics.json``, the run record: one typed shape, written atomically and read back by this module only.

A record holds who ran (command, scenario, controller, seed), the evaluation metrics per test trajectory (each
``fesrl.eval.metrics.episode_metrics``'s, with ``duration_s``, ``wall_s`` and ``unit``), the shipped PID's on the
same trajectories (``baseline_pid``, ``fesrl run`` with a learning controller), the training log, the PID tuning
result, and timings. Files written before ``schema_version`` existed (version 0) are read too; their real-session
``train`` (``{"pretrain": [...], "finetune": [...]}``) becomes one history with ``phases``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fesrl.atomic_io import write_atomic

SCHEMA_VERSION = 1
METRICS_FILE = "metrics.json"

TrajectoryMetrics = dict[str, Any]
"""One test trajectory's metrics: ``rmse``, ``mae``, ... (``fesrl.eval.metrics.episode_metrics``), ``unit``."""


class RecordError(ValueError):
    """A ``metrics.json`` that cannot be read as a run record; the message says why."""


@dataclass
class TrainingLog:
    """A learning controller's training curves.

    Attributes:
        history: one row per episode, in order: ``episode``, ``mean_abs_error`` (deg or RPM), ``return``,
            ``wall_s`` (s) and the agent's namespaced metrics (``losses/qf1``, ...).
        phases: episodes per phase in order (``{"pretrain": 40, "finetune": 5}`` on a person); ``None``: one phase.
        wall_s: wall-clock time of the training (s), once it finished.
    """

    history: list[dict[str, float]] = field(default_factory=list)
    phases: dict[str, int] | None = None
    wall_s: float | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"history": self.history}
        if self.phases is not None:
            out["phases"] = self.phases
        if self.wall_s is not None:
            out["wall_s"] = self.wall_s
        return out

    @classmethod
    def from_json(cls, data: Any) -> TrainingLog:
        if not isinstance(data, dict):
            raise RecordError(f"train is not an object: {data!r}")
        if "history" not in data and all(isinstance(v, list) for v in data.values()):  # version 0, real session
            history = [row for rows in data.values() for row in rows]
            return cls(history, {phase: len(rows) for phase, rows in data.items()})
        history = data.get("history", [])
        if not isinstance(history, list):
            raise RecordError("train.history is not a list")
        wall = data.get("wall_s")
        return cls([row for row in history if isinstance(row, dict)], data.get("phases"), _number_or_none(wall))


@dataclass
class RunRecord:
    """Everything a run reports in ``metrics.json``; fields left ``None`` are not written.

    Attributes:
        command: ``run``, ``train``, ``eval`` or ``tune``.
        scenario, controller, seed: what ran.
        eval: ``{trajectory: metrics}`` of the run's controller.
        baseline_pid: ``{trajectory: metrics}`` of the shipped PID in the same run.
        train: the training log of a learning controller.
        tune: the PID tuning result: ``gains`` (kp, ki, kd), ``best_rmse``, ``initial_rmse``, ``wall_s``,
            ``evaluations``, ``history``.
        identification: the person's fitted arm model (``fesrl.envs.identification.ArmFit.as_dict``).
        timing: real-time loop jitter of the session's training, or of an evaluation-only session (s).
        eval_timing: real-time loop jitter of the evaluation after training on a person (s).
        wall_s: wall-clock time of the whole command (s).
        session: ``scenario=real``: the session's record (subject, device, thresholds; ``fesrl.session.subject``);
            optional, so schema version 1 files without it are read unchanged.
    """

    command: str
    scenario: str
    controller: str
    seed: int
    eval: dict[str, TrajectoryMetrics] | None = None
    baseline_pid: dict[str, TrajectoryMetrics] | None = None
    train: TrainingLog | None = None
    tune: dict[str, Any] | None = None
    identification: dict[str, Any] | None = None
    timing: dict[str, Any] | None = None
    eval_timing: dict[str, Any] | None = None
    wall_s: float | None = None
    session: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON object written to ``metrics.json``."""
        out: dict[str, Any] = {"schema_version": SCHEMA_VERSION}
        for name, value in vars(self).items():
            if value is not None:
                out[name] = value.to_json() if isinstance(value, TrainingLog) else value
        return out

    @classmethod
    def from_json(cls, data: Any) -> RunRecord:
        """A record from a parsed ``metrics.json``; raises ``RecordError`` naming what is missing or wrong."""
        if not isinstance(data, dict):
            raise RecordError("metrics.json is not a JSON object")
        version = data.get("schema_version", 0)
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise RecordError(f"metrics.json has schema_version {version!r}; this fesrl reads up to {SCHEMA_VERSION}")
        try:
            scenario, controller, seed = str(data["scenario"]), str(data["controller"]), int(data["seed"])
        except (KeyError, TypeError, ValueError) as error:
            raise RecordError(f"metrics.json lacks scenario/controller/seed ({error})") from None
        return cls(
            command=str(data.get("command", "?")), scenario=scenario, controller=controller, seed=seed,
            eval=_table(data.get("eval")), baseline_pid=_table(data.get("baseline_pid")),
            train=None if data.get("train") is None else TrainingLog.from_json(data["train"]),
            tune=_object(data.get("tune")), identification=_object(data.get("identification")),
            timing=_object(data.get("timing")), eval_timing=_object(data.get("eval_timing")),
            wall_s=_number_or_none(data.get("wall_s")), session=_object(data.get("session")),
        )  # fmt: skip


def write_record(run_dir: Path, record: RunRecord) -> None:
    """Write ``run_dir/metrics.json`` atomically."""
    write_json_atomic(Path(run_dir) / METRICS_FILE, record.to_json())


def read_record(run_dir: Path) -> RunRecord:
    """The record in ``run_dir/metrics.json``; raises ``RecordError`` if it is missing, unreadable or malformed."""
    path = Path(run_dir) / METRICS_FILE
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RecordError(f"unreadable metrics.json ({type(error).__name__}: {error})") from None
    return RunRecord.from_json(data)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON through a temporary file and ``os.replace``: a reader never sees half a file."""
    write_atomic(path, lambda f: f.write((json.dumps(data, indent=2, sort_keys=True) + "\n").encode()))


def _table(value: Any) -> dict[str, TrajectoryMetrics] | None:
    return value if isinstance(value, dict) else None


def _object(value: Any) -> dict[str, Any] | None:
    return value if isinstance(value, dict) else None


def _number_or_none(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None
