"""A population of simulated persons: draw one reproducibly from documented ranges (pure; no MuJoCo).

``person=population person.seed=K`` composes ``fesrl/configs/person/population.yaml``: the nominal person's values
plus a ``population`` block of ranges, one per physiological value. ``draw_person_values`` replaces each value by a
draw from its range, seeded by ``K`` alone, so the same seed is the same person in every process and on every
machine. Where each range comes from: docs/population.md (the spread is a stated choice, from
docs/reference/physiology.md "Person-to-person spread").
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

HELD_OUT_SEEDS: tuple[int, ...] = tuple(range(1000, 1010))
"""The 10 persons every population evaluation uses (``person.seed``); training across persons draws other seeds."""


@dataclass(frozen=True)
class ValueRange:
    """Where one value of a person is drawn from.

    Attributes:
        low, high: the range's ends (the value's own unit).
        log: draw uniformly in ``log`` (a factor spread, e.g. strength 0.5x-2x), else uniformly.
    """

    low: float
    high: float
    log: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ValueError(f"need finite low <= high, got low={self.low}, high={self.high}")
        if self.log and self.low <= 0:
            raise ValueError(f"a log range needs low > 0, got {self.low}")

    def draw(self, rng: np.random.Generator) -> float:
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


def parse_ranges(block: Mapping[str, Any]) -> dict[str, ValueRange]:
    """``{dotted path: ValueRange}`` from a config's ``population`` block (``{path: {low, high, log}}``); raises
    ``ValueError`` naming the bad entry."""
    ranges = {}
    for path, spec in block.items():
        if not isinstance(spec, Mapping) or set(spec) - {"low", "high", "log"} or not {"low", "high"} <= set(spec):
            raise ValueError(f"person.population.{path} must be {{low, high[, log]}}, got {spec!r}")
        try:
            ranges[str(path)] = ValueRange(float(spec["low"]), float(spec["high"]), bool(spec.get("log", False)))
        except (TypeError, ValueError) as error:
            raise ValueError(f"person.population.{path}: {error}") from None
    return ranges


def draw_person_values(values: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """The person ``values`` (nested, as in a preset file) with every ``population`` range drawn for ``seed``.

    Ranges are drawn in sorted path order from ``numpy.random.default_rng([seed, 15])``; the result has no
    ``population`` or ``seed`` key and is named ``population-<seed>``. Raises ``ValueError`` for a path that is not
    a number of the person.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"person.seed={seed!r} must be an integer >= 0")
    ranges = parse_ranges(values.get("population") or {})
    person = copy.deepcopy({k: v for k, v in values.items() if k not in ("population", "seed")})
    rng = np.random.default_rng([seed, 15])
    for path in sorted(ranges):
        *parents, leaf = path.split(".")
        node = person
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(leaf), int | float) or isinstance(node[leaf], bool):
            raise ValueError(f"person.population.{path}: not a number of the person")
        value = ranges[path].draw(rng)
        if isinstance(node[leaf], int):  # an integer value: each integer of [low, high] equally likely
            low, high = math.ceil(ranges[path].low), math.floor(ranges[path].high)
            value = min(high, low + int((value - ranges[path].low) / max(ranges[path].high - ranges[path].low,
                                                                           1e-12) * (high - low + 1)))  # fmt: skip
        node[leaf] = value
    person["name"] = f"population-{seed}"
    return person
