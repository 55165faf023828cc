"""``report.md``'s "Sim-to-real over persons" section: per person and in summary, the RMSE of each role
(``fesrl.eval.population``) on each vertical test, the issue-15 targets, stimulation TV, identification error, and a
figure of RMSE per person; with the oracle, the issue-24 targets (the sim-to-real gap, and the fine-tuned policy
against the PID tuned on the fit in RMSE and stimulation TV)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from fesrl.eval.markdown import fmt, fmt_mean_std, fmt_p
from fesrl.eval.plots import save_figure
from fesrl.eval.population import (
    ACROSS_FINETUNED,
    FINETUNED,
    NOMINAL,
    NOMINAL_FACTOR,
    ORACLE,
    ORACLE_FACTOR,
    PID_FIT,
    PID_RMSE_FACTOR,
    PRETRAINED,
    ROLES,
    IdentificationError,
    PopulationTable,
    median,
    person_id,
    person_order,
    population_tables,
    role,
)
from fesrl.eval.run_collection import Evaluation

SECTION_NOTE = (
    "Each person is a simulated volunteer met through the `scenario=real` recipe (`stimulator=sim`: staircase, "
    "identification of strength and threshold, SAC-GRU pre-trained across persons around the fitted values (the "
    "default) or on the fitted model alone (`controller.train.person=null`) and fine-tuned for "
    "`scenario.finetune.episodes` episodes on the person, or the PID tuned by CMA-ES on the fitted model), "
    "then the vertical tests on the person. The oracle is the same SAC-GRU session pre-trained on the simulated "
    "person itself (`controller.train.person=self`), same budget and device model. "
    "The persons differ from the model in kind (docs/population.md); "
    "`nominal` is the reference person. Summary rows are over the drawn persons only."
)


def rmse_table(table: PopulationTable) -> list[str]:
    """Markdown: one row per person, one column per role, then the median and mean +- std over drawn persons."""
    roles = table.roles
    lines = ["| person | " + " | ".join(roles) + " |", "|---" * (len(roles) + 1) + "|"]
    for person in table.persons:
        cells = [fmt(table.values[r].get(person)) for r in roles]
        lines.append(f"| {person} | " + " | ".join(cells) + " |")
    lines.append("| **median** | " + " | ".join(fmt(median(table.over_persons(r))) for r in roles) + " |")
    lines.append("| **mean +- std** | " + " | ".join(fmt_mean_std(table.over_persons(r)) for r in roles) + " |")
    return lines


def _paired_text(table: PopulationTable, a: str, b: str) -> str:
    test = table.paired(a, b)
    if test is None:
        return f"{a} vs {b}: not measured (fewer than 2 persons with both)"
    return (f"{a} - {b}: {fmt(test.mean_difference)} +- {fmt(test.std_difference)} {table.unit} over {test.n} "
            f"persons (paired t p = {fmt_p(test.p_t)}, Wilcoxon p = {fmt_p(test.p_wilcoxon)})")  # fmt: skip


def target_lines(table: PopulationTable) -> list[str]:
    """The issue-15 targets on one trajectory, measured."""
    lines = []
    within = table.within_nominal(FINETUNED)
    if within is not None:
        reference = table.values[FINETUNED][NOMINAL]
        lines.append(f"- {FINETUNED} within {NOMINAL_FACTOR}x its own RMSE on `nominal` ({fmt(reference)} "
                     f"{table.unit}): **{within[0]} of {within[1]}** persons (target: 8 of 10)")  # fmt: skip
    for a, b in ((FINETUNED, PID_FIT), (FINETUNED, PRETRAINED), (ACROSS_FINETUNED, FINETUNED)):
        if a in table.values and b in table.values:
            ma, mb = median(table.over_persons(a)), median(table.over_persons(b))
            lines.append(f"- median person: {a} {fmt(ma)} vs {b} {fmt(mb)} {table.unit}; {_paired_text(table, a, b)}")
    return lines


def gap_target_lines(rmse: PopulationTable, tv: PopulationTable | None) -> list[str]:
    """The issue-24 targets on one trajectory, for each fine-tuned role: RMSE within ``ORACLE_FACTOR`` x the
    oracle's on the same person, and median RMSE / median stimulation TV against the PID tuned on the fit."""
    lines = []
    for name in (FINETUNED, ACROSS_FINETUNED):
        if name not in rmse.values:
            continue
        within = rmse.within(name, ORACLE, ORACLE_FACTOR)
        if within is not None:
            lines.append(f"- {name} within {ORACLE_FACTOR}x the oracle's RMSE on the same person: "
                         f"**{within[0]} of {within[1]}** persons (target: 8 of 10)")  # fmt: skip
        mine, pid = median(rmse.over_persons(name)), median(rmse.over_persons(PID_FIT))
        if math.isfinite(mine) and math.isfinite(pid) and pid > 0:
            verdict = "met" if mine <= PID_RMSE_FACTOR * pid else "missed"
            lines.append(f"- {name} median RMSE {fmt(mine)} {rmse.unit} = **{fmt(mine / pid)}x** the {PID_FIT}'s "
                         f"{fmt(pid)} (target <= {PID_RMSE_FACTOR}x: {verdict})")  # fmt: skip
        if tv is not None:
            mine_tv, pid_tv = median(tv.over_persons(name)), median(tv.over_persons(PID_FIT))
            if math.isfinite(mine_tv) and math.isfinite(pid_tv):
                verdict = "met" if mine_tv <= pid_tv else "missed"
                lines.append(f"- {name} median stimulation TV {fmt(mine_tv)} vs the {PID_FIT}'s {fmt(pid_tv)} "
                             f"(target <= it: {verdict})")  # fmt: skip
    return lines


def identification_errors(evaluations: Sequence[Evaluation]) -> list[IdentificationError]:
    """Per person, the true values (the simulated session's ``simulated_person.json``) against its
    ``identification.json``."""
    found: dict[str, IdentificationError] = {}
    for e in evaluations:
        person = person_id(e)
        path, truth_path = e.run_dir / "identification.json", e.run_dir / "simulated_person.json"
        if role(e) is None or person in found or not path.is_file() or not truth_path.is_file():
            continue
        try:
            fit, truth = json.loads(path.read_text()), json.loads(truth_path.read_text())
            found[person] = IdentificationError(
                person, float(truth["recruitable_fraction"]), float(fit["recruitable_fraction"]),
                float(truth["recruitment_threshold"]), float(fit["recruitment_threshold"]),
                float(fit["rmse_deg"]), float(fit["initial_rmse_deg"]),
            )  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return [found[p] for p in person_order(list(found))]


def identification_table(errors: Sequence[IdentificationError]) -> list[str]:
    """Markdown: true, fitted and error of each identified value per person, and the replay RMSEs."""
    lines = ["| person | strength true | fitted | error | threshold true | fitted | error | replay RMSE (deg) | "
             "prior model's (deg) |", "|---" * 9 + "|"]  # fmt: skip
    for e in errors:
        lines.append(f"| {e.person} | {fmt(e.true_fraction)} | {fmt(e.fitted_fraction)} | {fmt(e.fraction_error)} | "
                     f"{fmt(e.true_threshold)} | {fmt(e.fitted_threshold)} | {fmt(e.threshold_error)} | "
                     f"{fmt(e.replay_rmse_deg)} | {fmt(e.default_rmse_deg)} |")  # fmt: skip
    drawn = [e for e in errors if e.person != NOMINAL]
    if drawn:
        abs_f = [abs(e.fraction_error) for e in drawn]
        abs_t = [abs(e.threshold_error) for e in drawn]
        lines.append(f"| **mean abs error (drawn)** | | | {fmt(float(np.mean(abs_f)))} | | | "
                     f"{fmt(float(np.mean(abs_t)))} | {fmt(float(np.mean([e.replay_rmse_deg for e in drawn])))} | "
                     f"{fmt(float(np.mean([e.default_rmse_deg for e in drawn])))} |")  # fmt: skip
    return lines


def population_figure(path: Path, tables: dict[str, PopulationTable]) -> Path:
    """RMSE per person, one marker per role, one panel per trajectory (PNG and SVG)."""
    fig, axes = plt.subplots(1, len(tables), figsize=(6.5 * len(tables), 4.2), squeeze=False)
    markers = "osD^vP"
    for ax, (trajectory, table) in zip(axes[0], tables.items(), strict=True):
        persons = table.persons
        x = np.arange(len(persons))
        for k, r in enumerate(table.roles):
            y = [table.values[r].get(p, math.nan) for p in persons]
            offset = (k - (len(table.roles) - 1) / 2) * 0.12
            ax.plot(x + offset, y, markers[k % len(markers)], label=r, alpha=0.85)
        ax.set_xticks(x, [p.removeprefix("population-") for p in persons], rotation=45)
        ax.set_xlabel("person (population seed)")
        ax.set_ylabel(f"RMSE ({table.unit})")
        ax.set_title(f"`{trajectory}` on each person")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def population_section(evaluations: Sequence[Evaluation], out_dir: Path) -> list[str]:
    """The section's Markdown (empty when no evaluation has a population role); writes its figure."""
    members = [e for e in evaluations if role(e) is not None]
    if not members:
        return []
    rmse = population_tables(members, "rmse")
    tv = population_tables(members, "stimulation_total_variation")
    figure = population_figure(out_dir / "figures" / "population_rmse.png", rmse)
    lines = ["## Sim-to-real over persons", "", SECTION_NOTE, "", f"![RMSE per person]({figure.relative_to(out_dir)})",
             ""]  # fmt: skip
    for trajectory, table in rmse.items():
        lines += [f"### `{trajectory}`: RMSE ({table.unit}) per person", "", *rmse_table(table), "",
                  *target_lines(table), *gap_target_lines(table, tv.get(trajectory)), ""]  # fmt: skip
    roles = [r for r in ROLES if any(r in table.values for table in tv.values())]
    lines += ["### Stimulation total variation over the drawn persons", "",
              "| trajectory | " + " | ".join(roles) + " |", "|---" * (len(roles) + 1) + "|"]  # fmt: skip
    for trajectory, table in tv.items():
        lines.append(f"| `{trajectory}` | " + " | ".join(fmt_mean_std(table.over_persons(r)) for r in roles) + " |")
    errors = identification_errors(members)
    lines += ["", "### Identification error", "",
              "Strength is the recruitable fraction of the arm muscles' force; threshold the normalised intensity "
              "where recruitment starts. The drawn persons also differ in what identification does not fit "
              "(saturation, forearm mass, passive stiffness, activation time, fatigue, sensing), so the fit "
              "absorbs those too.", "", *identification_table(errors), ""]  # fmt: skip
    return lines
