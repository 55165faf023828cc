"""``report.md``'s "Paper claims" section: the claims table (``fesrl.eval.claims``), the RMSE-vs-TV front of each
test trajectory and the cycling muscle-pattern figure."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from fesrl.eval.claim_figures import front_figure, muscle_pattern_figure
from fesrl.eval.claims import ALPHA, RL_DEFAULT, ClaimSet, measure_claims, pattern_profiles
from fesrl.eval.markdown import fmt, fmt_mean_std, fmt_p, safe_name
from fesrl.eval.muscle_pattern import uniform_window_share
from fesrl.eval.run_collection import PID_TUNED, Evaluation
from fesrl.physiology.cycling_pattern import CHANNEL_NAMES

CLAIMS_NOTE = (
    f"`{RL_DEFAULT}` (default settings) against `{PID_TUNED}`, paired over seeds (differences RL - PID). Verdict: "
    f"*holds* when RL is better with paired-t p < {ALPHA:g}, *does not hold* when it is worse with p < {ALPHA:g}, "
    "*not significant* otherwise, *not measured* when a side has fewer than 2 paired seeds. Smoother stimulation: "
    "each front's smoothest point whose mean RMSE is within the tuned PID's (fronts below). Fatigue: RMSE of the "
    "last minute over the first. Definitions: `fesrl/eval/claims.py`."
)


def window_share_text(evaluations: Sequence[Evaluation]) -> str:
    """The share of each muscle's stimulation inside its de Sousa window, mean over seeds, against blind stimulation."""
    _, _, shares = pattern_profiles(evaluations)
    if len(shares) == 0:
        return "no readable cycling log"
    mean = np.nanmean(shares, axis=0)
    uniform = uniform_window_share()
    per_muscle = ", ".join(f"{name} {m:.2f}" for name, m in zip(CHANNEL_NAMES, mean, strict=True))
    return (f"stimulation inside de Sousa's windows: {np.nanmean(mean):.2f} of it on average (angle-blind "
            f"stimulation: {np.mean(uniform):.2f}); per muscle {per_muscle}")  # fmt: skip


def claims_table(result: ClaimSet) -> list[str]:
    """Markdown rows: one per claim and trajectory."""
    header = ("claim", "scenario / trajectory", "measure", "RL", "PID", "RL / PID", "p (t / Wilcoxon)", "verdict",
              "evidence")  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for c in result.claims:
        p = "n/a" if not c.rl else f"{fmt_p(c.p_t)} / {fmt_p(c.p_wilcoxon)}"
        lines.append(
            f"| {c.claim} | {c.scenario} `{c.trajectory}` | {c.measure} | {fmt_mean_std(c.rl)} | "
            f"{fmt_mean_std(c.pid, with_n=False)} | {fmt(c.ratio)} | {p} | **{c.verdict}** | {c.detail} |"
        )
    return lines


def front_lines(result: ClaimSet, out_dir: Path) -> list[str]:
    """One RMSE-vs-TV figure per trajectory with a front, and its points as a table."""
    lines: list[str] = []
    for (scenario, trajectory), fronts in sorted(result.fronts.items()):
        if not fronts:
            continue
        unit = next((c.measure.split("(")[-1].rstrip(")") for c in result.claims
                     if (c.scenario, c.trajectory) == (scenario, trajectory)), "")  # fmt: skip
        name = f"front_{safe_name(scenario)}_{safe_name(trajectory)}"
        png = front_figure(out_dir / "figures" / f"{name}.png", fronts, title=f"{scenario} / {trajectory}: RMSE vs "
                           "stimulation TV", unit=unit)  # fmt: skip
        lines += [f"#### {scenario} / {trajectory}", "", f"![front {scenario} {trajectory}](figures/{png.name})", "",
                  "| family | weight | n | RMSE | stimulation TV |", "|---|---|---|---|---|"]  # fmt: skip
        for family, points in fronts.items():
            for point in points:
                lines.append(f"| {family} | {point.weight:g} | {len(point.seeds)} | "
                             f"{fmt_mean_std(list(point.rmse), unit, with_n=False)} | "
                             f"{fmt_mean_std(list(point.tv), with_n=False)} |")  # fmt: skip
        lines.append("")
    return lines


def pattern_lines(groups: Mapping[tuple[str, str], Mapping[str, Sequence[Evaluation]]], out_dir: Path) -> list[str]:
    """The cycling muscle-pattern figure of each cycling trajectory: every controller's profile over its seeds."""
    lines: list[str] = []
    for (scenario, trajectory), by_label in sorted(groups.items()):
        if scenario != "cycling":
            continue
        profiles, centres = {}, None
        for label, evaluations in sorted(by_label.items()):
            if "[" in label and not label.endswith("[action_pattern=cycling_selection]"):
                continue  # the default controllers (and a masked SAC-GRU); other variants are in the tables
            centres, per_seed, _ = pattern_profiles(evaluations)
            if len(per_seed):
                profiles[label] = per_seed
        if not profiles or centres is None:
            continue
        name = f"muscle_pattern_{safe_name(trajectory)}"
        png = muscle_pattern_figure(out_dir / "figures" / f"{name}.png", centres, profiles,
                                    title=f"cycling / {trajectory}: mean intensity against crank angle")  # fmt: skip
        lines += [f"![muscle pattern {trajectory}](figures/{png.name})",
                  "Each muscle's mean intensity against crank angle (10-deg bins), mean +- std over seeds; grey: de "
                  "Sousa's window (at rest cadence), which the PID is given.", ""]  # fmt: skip
    return lines


def claims_section(groups: Mapping[tuple[str, str], Mapping[str, Sequence[Evaluation]]], out_dir: Path) -> list[str]:
    """The "Paper claims" section, or nothing when no trajectory has both the default SAC-GRU and a tuned PID."""
    result = measure_claims(groups, window_share_text)
    if not result.claims:
        return []
    return ["## Paper claims", "", CLAIMS_NOTE, "", *claims_table(result), "",
            "### RMSE vs stimulation TV fronts", "", *front_lines(result, out_dir),
            "### Cycling muscle pattern", "", *pattern_lines(groups, out_dir)]  # fmt: skip
