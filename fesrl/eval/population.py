"""Sim-to-real over a population of simulated persons: which evaluations belong to it, and what they show.

A population evaluation (``scripts/population_eval.py``) runs the ``scenario=real`` recipe against simulated
persons (``stimulator=sim person=population person.seed=K``; ``person=nominal`` as the reference). Each of its
evaluations has a *role*, read from the run's config (``ROLES``): SAC-GRU pre-trained only (an ``eval`` of a
session's ``checkpoints/pretrained.pt``), SAC-GRU after fine-tuning on the person (a session's ``run``), the same
trained across persons (``controller.train.person=population``), the oracle trained on the person itself
(``controller.train.person=self``: the sim-to-real gap's yardstick), the PID tuned on the fitted model (a PID
session's ``run``) and the shipped PID (an ``eval`` without gains). Pure: no files are read here beyond what the
caller gives.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fesrl.config import SELF
from fesrl.eval.run_collection import Evaluation
from fesrl.eval.stats import PairedTest, paired_test

PRETRAINED = "SAC-GRU on the fitted model, pre-trained"
FINETUNED = "SAC-GRU on the fitted model, fine-tuned"
ACROSS_PRETRAINED = "SAC-GRU across persons, pre-trained"
ACROSS_FINETUNED = "SAC-GRU across persons, fine-tuned"
ORACLE = "SAC-GRU oracle (trained on the person)"
PID_FIT = "PID tuned on the fit"
PID_SHIPPED = "PID shipped"
ROLES = (PRETRAINED, FINETUNED, ACROSS_PRETRAINED, ACROSS_FINETUNED, ORACLE, PID_FIT, PID_SHIPPED)
"""Every role, in table order."""
NOMINAL = "nominal"
"""The reference person: the fine-tuned SAC-GRU's own RMSE on it is the target's yardstick."""
NOMINAL_FACTOR = 1.25
"""The target: fine-tuned RMSE within this factor of its own on ``person=nominal`` (issue 15)."""
ORACLE_FACTOR = 1.25
"""The target: fine-tuned RMSE within this factor of the oracle's on the same person (issue 24)."""
PID_RMSE_FACTOR = 0.7
"""The target: the fine-tuned median RMSE at most this factor of the PID tuned on the fit (issue 24)."""


FINETUNE_VARIANTS = ("updates_per_episode", "pretraining_episodes_kept")
"""``scenario.finetune`` settings that, set, make a run a variant of the recipe rather than one of its roles."""


def _select(config: Mapping[str, Any], dotted: str) -> Any:
    node: Any = config
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, Mapping) else None
    return node


def role(evaluation: Evaluation) -> str | None:
    """The evaluation's role in a population evaluation (``ROLES``), or None when it is not one: not a simulated
    session (``scenario=real stimulator=sim``), an SAC evaluation of another checkpoint than a session's
    pre-trained one, or a variant of the recipe (a ``FINETUNE_VARIANTS`` setting, or an evaluation of the oracle's
    pre-trained weights)."""
    config = evaluation.config
    if _select(config, "scenario.name") != "real" or _select(config, "stimulator.port") is not None:
        return None
    command, kind = _select(config, "command"), _select(config, "controller.kind")
    if kind == "pid":
        return PID_FIT if command == "run" or _select(config, "controller.gains") else PID_SHIPPED
    trained_on = _select(config, "controller.train.person")
    finetune = _select(config, "scenario.finetune") or {}
    if trained_on not in (None, "population", SELF) or any(finetune.get(k) is not None for k in FINETUNE_VARIANTS):
        return None  # the fine-tuning variants are not the recipe: scripts/variant_table.py
    if trained_on == SELF:
        return ORACLE if command == "run" else None
    across = trained_on == "population"
    if command == "run":
        return ACROSS_FINETUNED if across else FINETUNED
    checkpoint = str(_select(config, "controller.checkpoint") or "")
    if command == "eval" and checkpoint.endswith("pretrained.pt"):
        return ACROSS_PRETRAINED if across else PRETRAINED
    return None


def person_label(config: Mapping[str, Any]) -> str:
    """A resolved config's person: ``population-<seed>`` for a drawn one, else the preset's name (``nominal`` when
    the config names none)."""
    name = str(_select(config, "person.name") or "nominal")
    return f"population-{_select(config, 'person.seed')}" if name == "population" else name


def person_id(evaluation: Evaluation) -> str:
    """The simulated person of an evaluation (``person_label`` of its config)."""
    return person_label(evaluation.config)


def person_order(persons: Sequence[str]) -> list[str]:
    """``nominal`` first, then drawn persons by seed, then any other preset by name."""

    def key(person: str) -> tuple[int, int, str]:
        if person == NOMINAL:
            return 0, 0, person
        seed = person.removeprefix("population-")
        return (1, int(seed), person) if seed.isdigit() else (2, 0, person)

    return sorted(set(persons), key=key)


@dataclass(frozen=True)
class PopulationTable:
    """One test trajectory across persons: ``values[role][person]``, the named metric of that run.

    Attributes:
        trajectory: the test trajectory.
        unit: the metric's unit.
        values: ``{role: {person: value}}``.
    """

    trajectory: str
    unit: str
    values: dict[str, dict[str, float]]

    @property
    def roles(self) -> list[str]:
        return [r for r in ROLES if r in self.values]

    @property
    def persons(self) -> list[str]:
        return person_order([p for by in self.values.values() for p in by])

    @property
    def drawn(self) -> list[str]:
        """The population's persons (every one but the reference)."""
        return [p for p in self.persons if p != NOMINAL]

    def over_persons(self, role_name: str) -> list[float]:
        """The role's values over the drawn persons, in person order (NaN-free)."""
        by = self.values.get(role_name, {})
        return [by[p] for p in self.drawn if p in by and math.isfinite(by[p])]

    def paired(self, a: str, b: str) -> PairedTest | None:
        """``a`` against ``b`` paired over the drawn persons both have; None with fewer than 2."""
        pa, pb = self.values.get(a, {}), self.values.get(b, {})
        common = [p for p in self.drawn if p in pa and p in pb]
        return paired_test([pa[p] for p in common], [pb[p] for p in common]) if len(common) >= 2 else None

    def within(self, role_name: str, reference: str, factor: float) -> tuple[int, int] | None:
        """(drawn persons whose value is within ``factor`` x the ``reference`` role's on the same person, drawn
        persons both roles have); None when no person has both."""
        by, ref = self.values.get(role_name, {}), self.values.get(reference, {})
        common = [p for p in self.drawn if p in by and p in ref and math.isfinite(by[p]) and math.isfinite(ref[p])]
        if not common:
            return None
        return sum(by[p] <= factor * ref[p] for p in common), len(common)

    def within_nominal(self, role_name: str, factor: float = NOMINAL_FACTOR) -> tuple[int, int] | None:
        """(persons whose value is within ``factor`` x the role's own on ``nominal``, persons); None without the
        nominal reference."""
        by = self.values.get(role_name, {})
        if NOMINAL not in by:
            return None
        values = self.over_persons(role_name)
        return sum(v <= factor * by[NOMINAL] for v in values), len(values)


def population_tables(evaluations: Sequence[Evaluation], metric: str = "rmse") -> dict[str, PopulationTable]:
    """``{trajectory: PopulationTable}`` of ``metric`` over the evaluations that have a role (others ignored)."""
    values: dict[str, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(dict))
    units: dict[str, str] = {}
    for e in evaluations:
        r = role(e)
        number = e.metrics.get(metric)
        if r is None or not isinstance(number, int | float):
            continue
        values[e.trajectory][r][person_id(e)] = float(number)
        units.setdefault(e.trajectory, str(e.metrics.get("unit", "")))
    return {t: PopulationTable(t, units[t], {r: dict(by) for r, by in v.items()}) for t, v in sorted(values.items())}


@dataclass(frozen=True)
class IdentificationError:
    """One person's identification: the true and the fitted values of the two identified parameters.

    Attributes:
        person: the person.
        true_fraction, fitted_fraction: recruitable fraction of the arm muscles' force (strength).
        true_threshold, fitted_threshold: recruitment threshold, normalised intensity.
        replay_rmse_deg: the fitted model's replay of the calibration staircase against the recording (deg).
        default_rmse_deg: the same for the prior model (``person=nominal``) (deg).
    """

    person: str
    true_fraction: float
    fitted_fraction: float
    true_threshold: float
    fitted_threshold: float
    replay_rmse_deg: float
    default_rmse_deg: float

    @property
    def fraction_error(self) -> float:
        """Fitted minus true recruitable fraction."""
        return self.fitted_fraction - self.true_fraction

    @property
    def threshold_error(self) -> float:
        """Fitted minus true threshold."""
        return self.fitted_threshold - self.true_threshold


def median(values: Sequence[float]) -> float:
    """The median, NaN for no values."""
    return float(np.median(values)) if len(values) else math.nan
