"""The paper's claims as measurements over seeds: one ``Claim`` per (claim, test trajectory), with a verdict.

The claims (Wannawas et al., abstract and results) and how each is measured on the evaluations ``fesrl report``
collects (``fesrl.eval.run_collection``), always ``sac_gru`` (the default SAC-GRU) against ``pid (tuned)`` (CMA-ES
gains):

- **RMSE within the PID's**: tracking RMSE, paired over seeds.
- **Fewer overshoots**: max overshoot per test (``overshoot_count`` beside it), paired over seeds.
- **Smoother stimulation**: the RMSE-vs-TV fronts. SAC's front: ``sac_gru`` runs differing only in
  ``stimulation_change_weight``; the PID's: ``pid (tuned)`` runs differing only in ``controller.tune.tv_weight``
  and ``derivative_filter_s``. At the default tuned PID's mean RMSE ``r``, each front's TV is that of its smoothest
  point with mean RMSE <= ``r`` (a Pareto reading, no interpolation); the two chosen points are paired over seeds.
- **Held under fatigue**: last-minute / first-minute RMSE ratio (``fesrl.eval.metrics.first_last_rmse``; read from
  the evaluation log for runs made before the metric existed), paired over seeds; final % max force beside it.
- **Learns cycling's muscle pattern**: the default cycling SAC-GRU (no muscle-window mask) against the PID that is
  given de Sousa's windows, on RMSE; the share of its stimulation inside those windows beside it.

Verdict: ``holds`` when the RL side is better with paired-t p < ``ALPHA``, ``does not hold`` when it is worse with
p < ``ALPHA``, ``not significant`` otherwise, ``not measured`` when a side has fewer than 2 paired seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fesrl.eval.claim_figures import FrontPoint
from fesrl.eval.metrics import first_last_rmse
from fesrl.eval.run_collection import PID_TUNED, Evaluation
from fesrl.eval.stats import paired_test

RL_DEFAULT = "sac_gru"
ALPHA = 0.05
SAC_FRONT_KEYS = frozenset({"stimulation_change_weight"})
PID_FRONT_KEYS = frozenset({"tv_weight", "derivative_filter_s"})
"""The variant keys (``fesrl.eval.run_collection.variant``) a front's members may differ in."""


@dataclass(frozen=True)
class Claim:
    """One claim on one test trajectory.

    Attributes:
        claim: what is claimed, in words.
        scenario, trajectory: where it is measured.
        measure: what is compared, with its unit.
        rl, pid: the RL and PID values per seed (paired: same seeds, same order).
        seeds: the paired seeds.
        verdict: ``holds``, ``does not hold``, ``not significant`` or ``not measured``.
        p_t, p_wilcoxon: paired t and exact Wilcoxon p values (NaN when not measured).
        detail: extra evidence in words (chosen front points, force left, window share).
    """

    claim: str
    scenario: str
    trajectory: str
    measure: str
    rl: tuple[float, ...]
    pid: tuple[float, ...]
    seeds: tuple[int, ...]
    verdict: str
    p_t: float = math.nan
    p_wilcoxon: float = math.nan
    detail: str = ""

    @property
    def ratio(self) -> float:
        """Mean RL value / mean PID value (NaN when not measured or the PID's mean is 0)."""
        if not self.rl or not self.pid or np.mean(self.pid) == 0:
            return math.nan
        return float(np.mean(self.rl) / np.mean(self.pid))


def verdict(rl: Sequence[float], pid: Sequence[float], lower_is_better: bool = True) -> tuple[str, float, float]:
    """``(verdict, p_t, p_wilcoxon)`` of paired values (module docstring)."""
    if len(rl) < 2:
        return "not measured", math.nan, math.nan
    test = paired_test(rl, pid)
    better = test.mean_difference < 0 if lower_is_better else test.mean_difference > 0
    if math.isnan(test.p_t) or test.p_t >= ALPHA:
        word = "not significant"
    else:
        word = "holds" if better else "does not hold"
    return word, test.p_t, test.p_wilcoxon


def paired(a: Sequence[Evaluation], b: Sequence[Evaluation], value: Callable[[Evaluation], float | None]
           ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[int, ...]]:  # fmt: skip
    """Values of ``a`` and ``b`` on the seeds both have (and a value on), in seed order."""
    va = {e.seed: value(e) for e in a}
    vb = {e.seed: value(e) for e in b}
    seeds = tuple(sorted(s for s in set(va) & set(vb) if va[s] is not None and vb[s] is not None))
    return tuple(float(va[s]) for s in seeds), tuple(float(vb[s]) for s in seeds), seeds  # type: ignore[arg-type]


def metric(key: str) -> Callable[[Evaluation], float | None]:
    """A function reading the finite number ``key`` of an evaluation's metrics (None if absent)."""

    def read(evaluation: Evaluation) -> float | None:
        value = evaluation.metrics.get(key)
        return float(value) if isinstance(value, int | float) and math.isfinite(value) else None

    return read


def _claim(
    name: str,
    scenario: str,
    trajectory: str,
    measure: str,
    rl: Sequence[Evaluation],
    pid: Sequence[Evaluation],
    value: Callable[[Evaluation], float | None],
    detail: str = "",
) -> Claim:
    a, b, seeds = paired(rl, pid, value)
    word, p_t, p_w = verdict(a, b)
    return Claim(name, scenario, trajectory, measure, a, b, seeds, word, p_t, p_w, detail)


# --- fatigue: first and last minute -----------------------------------------------------------------------------
_SPLITS: dict[Any, tuple[float, float] | None] = {}


def first_last(evaluation: Evaluation) -> tuple[float, float] | None:
    """``(first-minute RMSE, last-minute RMSE)`` of an evaluation: from its metrics, else from its log (runs made
    before the metric existed); None when the test is under 2 minutes or the log cannot be read."""
    first, last = metric("rmse_first_minute")(evaluation), metric("rmse_last_minute")(evaluation)
    if first is not None and last is not None:
        return first, last
    if evaluation.mcap not in _SPLITS:
        from fesrl.logging.mcap_read import EpisodeLogError, read_episode

        try:
            episode = read_episode(evaluation.mcap)
            tracked = episode.metadata.get("tracked") or next(iter(episode.measured))
            _SPLITS[evaluation.mcap] = first_last_rmse(episode.time_s, episode.measured[tracked], episode.target)
        except (OSError, ValueError, KeyError, EpisodeLogError, StopIteration):
            _SPLITS[evaluation.mcap] = None
    return _SPLITS[evaluation.mcap]


def fatigue_ratio(evaluation: Evaluation) -> float | None:
    """Last-minute / first-minute RMSE (None when unknown or the first minute is exact)."""
    split = first_last(evaluation)
    return split[1] / split[0] if split is not None and split[0] > 0 else None


# --- fronts -------------------------------------------------------------------------------------------------------
def _variant_keys(label: str, base: str) -> set[str] | None:
    """The variant keys of ``label`` if it is ``base`` or ``base [k=v, ...]``, else None."""
    if label == base:
        return set()
    if not (label.startswith(base + " [") and label.endswith("]")):
        return None
    return {part.split("=", 1)[0] for part in label[len(base) + 2 : -1].split(", ")}


def _nested(config: Mapping[str, Any], dotted: str, default: float) -> float:
    node: Any = config
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, Mapping) else None
    return float(node) if isinstance(node, int | float) else default


def front(by_label: Mapping[str, Sequence[Evaluation]], base: str, keys: frozenset[str], weight_key: str
          ) -> list[FrontPoint]:  # fmt: skip
    """The front of the family ``base``: one point per value of the config's ``weight_key`` (dotted), over the
    labels that are ``base`` or differ from it only in ``keys``; labels sharing a weight are pooled by seed."""
    by_weight: dict[float, dict[int, Evaluation]] = {}
    for label, evaluations in by_label.items():
        differs = _variant_keys(label, base)
        if differs is None or not differs <= keys:
            continue
        for e in evaluations:
            by_weight.setdefault(_nested(e.config, weight_key, 0.0), {})[e.seed] = e
    points = []
    for weight, by_seed in sorted(by_weight.items()):
        chosen = [by_seed[s] for s in sorted(by_seed)]
        rmse = [metric("rmse")(e) for e in chosen]
        tv = [metric("stimulation_total_variation")(e) for e in chosen]
        points.append(FrontPoint(weight, np.asarray(rmse, float), np.asarray(tv, float), tuple(sorted(by_seed))))
    return points


def smoothest_within(points: Sequence[FrontPoint], rmse_limit: float) -> FrontPoint | None:
    """The point of lowest mean TV among those with mean RMSE <= ``rmse_limit`` (None if there is none)."""
    within = [p for p in points if np.mean(p.rmse) <= rmse_limit]
    return min(within, key=lambda p: float(np.mean(p.tv)), default=None)


def fronts_of(by_label: Mapping[str, Sequence[Evaluation]]) -> dict[str, list[FrontPoint]]:
    """``{"SAC-GRU (stimulation_change_weight)": points, "PID tuned (tv_weight)": points}`` (empty ones left out)."""
    fronts = {
        "SAC-GRU (stimulation_change_weight)": front(
            by_label, RL_DEFAULT, SAC_FRONT_KEYS, "scenario.env.stimulation_change_weight"),
        "PID tuned (tv_weight)": front(by_label, PID_TUNED, PID_FRONT_KEYS, "controller.tune.tv_weight"),
    }  # fmt: skip
    return {name: points for name, points in fronts.items() if points}


def smoothness_claim(scenario: str, trajectory: str, by_label: Mapping[str, Sequence[Evaluation]]) -> Claim:
    """The "smoother stimulation" claim read off the two fronts at the default tuned PID's mean RMSE."""
    name, measure = "smoother stimulation at the PID's RMSE", "stimulation TV (intensity)"
    fronts = fronts_of(by_label)
    sac, pid = fronts.get("SAC-GRU (stimulation_change_weight)"), fronts.get("PID tuned (tv_weight)")
    reference = [e.metrics["rmse"] for e in by_label.get(PID_TUNED, [])]
    if not sac or not pid or not reference:
        return Claim(name, scenario, trajectory, measure, (), (), (), "not measured", detail="a front is missing")
    limit = float(np.mean(reference))
    rl_point, pid_point = smoothest_within(sac, limit), smoothest_within(pid, limit)
    if rl_point is None or pid_point is None:
        side, word = ("SAC-GRU", "does not hold") if rl_point is None else ("PID", "not measured")
        detail = f"no {side} point reaches the tuned PID's RMSE {limit:.3g}"
        return Claim(name, scenario, trajectory, measure, (), (), (), word, detail=detail)
    rl_tv = dict(zip(rl_point.seeds, rl_point.tv, strict=True))
    pid_tv = dict(zip(pid_point.seeds, pid_point.tv, strict=True))
    seeds = tuple(sorted(set(rl_tv) & set(pid_tv)))
    a, b = tuple(float(rl_tv[s]) for s in seeds), tuple(float(pid_tv[s]) for s in seeds)
    word, p_t, p_w = verdict(a, b)
    detail = (f"at RMSE <= {limit:.3g}: SAC weight {rl_point.weight:g} (RMSE {np.mean(rl_point.rmse):.3g}), "
              f"PID tv_weight {pid_point.weight:g} (RMSE {np.mean(pid_point.rmse):.3g})")  # fmt: skip
    return Claim(name, scenario, trajectory, measure, a, b, seeds, word, p_t, p_w, detail)


# --- the table ----------------------------------------------------------------------------------------------------
@dataclass
class ClaimSet:
    """Every claim measured on a collection, and the fronts and patterns behind them."""

    claims: list[Claim] = field(default_factory=list)
    fronts: dict[tuple[str, str], dict[str, list[FrontPoint]]] = field(default_factory=dict)


def _force_detail(rl: Sequence[Evaluation], pid: Sequence[Evaluation]) -> str:
    """Mean final % max force per channel, RL / PID."""
    def mean_force(evaluations: Sequence[Evaluation]) -> dict[str, float]:
        channels: dict[str, list[float]] = {}
        for e in evaluations:
            for channel, value in (e.metrics.get("final_force_percent") or {}).items():
                channels.setdefault(channel, []).append(float(value))
        return {c: float(np.mean(v)) for c, v in channels.items()}

    a, b = mean_force(rl), mean_force(pid)
    return "final % max force (RL / PID): " + ", ".join(f"{c} {a[c]:.0f} / {b[c]:.0f}" for c in a if c in b)


def measure_claims(groups: Mapping[tuple[str, str], Mapping[str, Sequence[Evaluation]]],
                   window_share: Callable[[Sequence[Evaluation]], str] | None = None) -> ClaimSet:  # fmt: skip
    """Every claim on every (scenario, trajectory) that has both ``sac_gru`` and ``pid (tuned)`` evaluations.

    ``window_share``: the cycling SAC-GRU's evidence of a learned pattern, in words (from its logs).
    """
    result = ClaimSet()
    for (scenario, trajectory), by_label in sorted(groups.items()):
        rl, pid = by_label.get(RL_DEFAULT, []), by_label.get(PID_TUNED, [])
        if not rl or not pid:
            continue
        unit = str(rl[0].metrics.get("unit", ""))
        result.fronts[scenario, trajectory] = fronts_of(by_label)
        result.claims += [
            _claim("RL RMSE within the PID's", scenario, trajectory, f"RMSE ({unit})", rl, pid, metric("rmse")),
            _claim("fewer overshoots", scenario, trajectory, f"max overshoot ({unit})", rl, pid,
                   metric("max_overshoot"), detail=_count_detail(rl, pid, unit)),
            smoothness_claim(scenario, trajectory, by_label),
            _claim("tracking held under fatigue", scenario, trajectory, "last-minute / first-minute RMSE", rl, pid,
                   fatigue_ratio, detail=_force_detail(rl, pid)),
        ]  # fmt: skip
        if scenario == "cycling":
            result.claims.append(pattern_claim(trajectory, rl, pid, unit, window_share))
    return result


def _count_detail(rl: Sequence[Evaluation], pid: Sequence[Evaluation], unit: str) -> str:
    a = [v for v in map(metric("overshoot_count"), rl) if v is not None]
    b = [v for v in map(metric("overshoot_count"), pid) if v is not None]
    if not a or not b:
        return ""
    return f"overshoots > 2 {unit} per test (RL / PID): {np.mean(a):.3g} / {np.mean(b):.3g}"


def masked(evaluation: Evaluation) -> bool:
    """Whether the run's SAC policy was masked by a muscle-window pattern (``controller.agent.action_pattern``)."""
    agent = (evaluation.config.get("controller") or {}).get("agent") or {}
    return agent.get("action_pattern") is not None


def pattern_claim(trajectory: str, rl: Sequence[Evaluation], pid: Sequence[Evaluation], unit: str,
                  window_share: Callable[[Sequence[Evaluation]], str] | None) -> Claim:  # fmt: skip
    """The "learned muscle pattern" claim: the unmasked SAC-GRU against the PID given de Sousa's windows."""
    name = "learns the muscle pattern (no window mask) and beats the PID given it"
    if any(masked(e) for e in rl):
        return Claim(name, "cycling", trajectory, f"RMSE ({unit})", (), (), (), "not measured",
                     detail="these SAC-GRU runs were given the window mask (action_pattern)")  # fmt: skip
    detail = window_share(rl) if window_share is not None else ""
    return _claim(name, "cycling", trajectory, f"RMSE ({unit})", rl, pid, metric("rmse"), detail)


def pattern_profiles(evaluations: Sequence[Evaluation]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crank-angle profiles and window shares of cycling evaluations, read from their logs (unreadable ones left
    out): bin centres (deg) ``(B,)``, mean intensity ``(S, B, 6)``, share inside de Sousa's windows ``(S, 6)``."""
    from fesrl.eval.muscle_pattern import PROFILE_BINS, crank_angle_profile, window_share
    from fesrl.logging.mcap_read import EpisodeLogError, read_episode

    centres = (np.arange(PROFILE_BINS) + 0.5) * 360.0 / PROFILE_BINS
    profiles, shares = [], []
    for evaluation in sorted(evaluations, key=lambda e: e.seed):
        try:
            episode = read_episode(evaluation.mcap)
            angle, cadence = episode.measured["crank_angle_deg"], episode.measured["cadence_rpm"]
            centres, profile = crank_angle_profile(angle, episode.applied)
            shares.append(window_share(angle, cadence, episode.applied))
            profiles.append(profile)
        except (OSError, ValueError, KeyError, EpisodeLogError):
            continue
    if not profiles:
        return centres, np.zeros((0, PROFILE_BINS, 6)), np.zeros((0, 6))
    return centres, np.stack(profiles), np.stack(shares)
