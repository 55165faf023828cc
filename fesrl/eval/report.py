"""``fesrl report <run or multirun dirs...>``: compare controllers over seeds in ``report.md`` with figures.

Reads every run's ``metrics.json`` and evaluation MCAPs with ``fesrl.runs.load`` (the loader researchers use for
their own figures; see ``fesrl.eval.run_collection``), and writes into the output folder
``report.md`` and ``figures/`` (PNG and SVG): per scenario the training curves over seeds, and per test trajectory a
table of every metric (mean +- sample standard deviation over seeds) for each controller, paired tests over seeds
of the RMSE of each RL controller against each PID source, and a tracking figure with one column per controller.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fesrl.atomic_io import write_atomic
from fesrl.config import ConfigError
from fesrl.eval.claims import fatigue_ratio
from fesrl.eval.claims_report import claims_section
from fesrl.eval.markdown import fmt, fmt_mean_std, fmt_p, safe_name
from fesrl.eval.metrics import OVERSHOOT_COUNT_THRESHOLD, SLOW_ERROR_WINDOW_S, group_force_percent, rmse
from fesrl.eval.plots import TrackingPanel, comparison_figure, training_curves_figure
from fesrl.eval.population import role as population_role
from fesrl.eval.population_report import population_section
from fesrl.eval.run_collection import PID_SHIPPED, PID_TUNED, Collection, Evaluation
from fesrl.eval.stats import paired_test
from fesrl.runs import load

METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    ("rmse", "RMSE", "{unit}"),
    ("mae", "MAE", "{unit}"),
    ("mean_error", "mean error (measured - target)", "{unit}"),
    ("slow_error_rms", f"slow error RMS ({SLOW_ERROR_WINDOW_S:g} s moving average)", "{unit}"),
    ("ripple_rms", "ripple RMS (error - slow error)", "{unit}"),
    ("max_overshoot", "max overshoot", "{unit}"),
    ("overshoot_count", f"overshoots > {OVERSHOOT_COUNT_THRESHOLD:g} {{unit}}", "count"),
    ("settling_time_mean_s", "settling time, mean over steps", "s"),
    ("settling_time_max_s", "settling time, max over steps", "s"),
    ("unsettled_steps", "steps never settled", "count"),
    ("stimulation_total_variation", "stimulation total variation", "intensity"),
    ("stimulation_rms", "stimulation RMS", "intensity"),
    ("stimulation_energy", "stimulation energy", "intensity^2 s"),
)
"""(metrics.json key, row label, unit) of the per-trajectory table; final % max force rows follow, per channel."""
PID_NOTE = (
    f"`{PID_SHIPPED}`: the shipped CMA-ES-tuned gains (`configs/pairings/controller_scenario/pid_<scenario>.yaml`), "
    "evaluated inside each RL "
    f"`fesrl run` on the same seed and trajectories (or by `fesrl eval controller=pid`). `{PID_TUNED}`: gains tuned "
    "by CMA-ES with the run's own seed (`fesrl run controller=pid`). Tests pair runs by (scenario, trajectory, seed)."
)


def controller_order(labels: Sequence[str]) -> list[str]:
    """RL controllers (sorted) first, then the PID sources, then the PID variants (sorted)."""
    pid = [label for label in (PID_SHIPPED, PID_TUNED) if label in labels]
    variants = sorted(label for label in set(labels) - set(pid) if label.startswith("pid"))
    return sorted(set(labels) - set(pid) - set(variants)) + pid + variants


def numbers(evaluations: Sequence[Evaluation], key: str) -> list[float]:
    """The finite numeric values of ``key`` in ``evaluations`` (missing or null ones left out)."""
    values = [e.metrics.get(key) for e in evaluations]
    return [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]


def force_numbers(evaluations: Sequence[Evaluation], channel: str) -> list[float]:
    """Final % max force of ``channel`` over ``evaluations``."""
    values = [(e.metrics.get("final_force_percent") or {}).get(channel) for e in evaluations]
    return [float(v) for v in values if isinstance(v, int | float)]


def metric_table(by_controller: dict[str, list[Evaluation]], unit: str) -> list[str]:
    """Markdown rows: every metric for every controller, mean +- std over seeds."""
    labels = controller_order(list(by_controller))
    seeds = [len(by_controller[label]) for label in labels]
    lines = [f"| metric | {' | '.join(f'{lb} (n={n})' for lb, n in zip(labels, seeds, strict=True))} |",
             "|---" * (len(labels) + 1) + "|"]  # fmt: skip
    for key, label, row_unit in METRIC_ROWS:
        cells = [fmt_mean_std(numbers(by_controller[c], key), with_n=False) for c in labels]
        if all(cell == "n/a" for cell in cells):
            continue
        lines.append(f"| {label.format(unit=unit)} ({row_unit.format(unit=unit)}) | {' | '.join(cells)} |")
    every = [e for evals in by_controller.values() for e in evals]
    channels = list(dict.fromkeys(ch for e in every for ch in e.metrics.get("final_force_percent") or {}))
    for channel in channels:
        cells = [fmt_mean_std(force_numbers(by_controller[c], channel), with_n=False) for c in labels]
        lines.append(f"| final % max force, {channel} (%) | {' | '.join(cells)} |")
    return lines


def rmse_pairs(by_controller: dict[str, list[Evaluation]]) -> list[tuple[str, str, list[float], list[float]]]:
    """``(rl, pid, rl_rmse, pid_rmse)`` over the seeds both have, for every RL controller and PID source."""
    pairs = []
    pid_labels = [c for c in (PID_SHIPPED, PID_TUNED) if c in by_controller]
    for rl in controller_order(list(by_controller)):
        if rl in pid_labels:
            continue
        for pid in pid_labels:
            a = {e.seed: e.metrics["rmse"] for e in by_controller[rl]}
            b = {e.seed: e.metrics["rmse"] for e in by_controller[pid]}
            common = sorted(set(a) & set(b))
            pairs.append((rl, pid, [a[s] for s in common], [b[s] for s in common]))
    return pairs


def paired_table(by_controller: dict[str, list[Evaluation]], unit: str) -> list[str]:
    """Markdown rows of the paired t and exact Wilcoxon signed-rank tests of RMSE (difference = RL - PID)."""
    pairs = rmse_pairs(by_controller)
    if not pairs:
        return ["No RL and PID runs to pair on this trajectory."]
    lines = [f"Paired tests over seeds, RMSE, difference = first - second ({unit}; negative: the first is better):",
             "", "| comparison | n | mean difference +- std | t | p (paired t) | W+ | p (Wilcoxon, exact) |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for rl, pid, a, b in pairs:
        if len(a) < 2:
            difference = fmt_mean_std([x - y for x, y in zip(a, b, strict=True)], with_n=False)
            lines.append(f"| {rl} - {pid} | {len(a)} | {difference} | n/a | n/a | n/a | n/a |")
            continue
        test = paired_test(a, b)
        lines.append(
            f"| {rl} - {pid} | {test.n} | {fmt(test.mean_difference)} +- {fmt(test.std_difference)} | {fmt(test.t)} "
            f"| {fmt_p(test.p_t)} | {fmt(test.w_plus)} | {fmt_p(test.p_wilcoxon)} |"
        )
    return lines


def tracked_name(measured: dict[str, np.ndarray], metadata: dict[str, str], unit: str) -> str:
    """The tracked measurement of a log: its ``tracked`` metadata, else the one name ending in ``_<unit>``."""
    if metadata.get("tracked") in measured:
        return metadata["tracked"]
    names = [n for n in measured if n.endswith(f"_{unit.lower()}")]
    if len(names) != 1:
        raise ValueError(f"cannot tell the tracked measurement among {sorted(measured)}")
    return names[0]


def channel_groups(metadata: dict[str, str], channel_names: Sequence[str], muscle_names: Sequence[str],
                   scenario: str) -> list[tuple[str, ...]] | None:  # fmt: skip
    """Muscles of each channel: the log's ``channel_muscles`` metadata, else one muscle per channel if the names
    match, else the simulated scenario's plant; None when unknown."""
    if "channel_muscles" in metadata:
        groups = json.loads(metadata["channel_muscles"])
        return [tuple(groups[c]) for c in channel_names]
    if set(channel_names) <= set(muscle_names):
        return [(c,) for c in channel_names]
    try:
        from fesrl.envs.scenarios import make_env

        return list(make_env(scenario).plant.channel_muscles)
    except Exception:  # an unknown or hardware scenario: the figure goes without force
        return None


def panel_from_log(
    path: Path, label: str, unit: str, scenario: str, subtitle: str = ""
) -> tuple[TrackingPanel, tuple[str, ...]]:
    """A tracking panel and the channel names from an evaluation MCAP.

    Raises:
        OSError, ValueError, KeyError, EpisodeLogError: the log is missing, unreadable or lacks what is needed.
    """
    from fesrl.logging.mcap_read import read_episode

    episode = read_episode(path)
    if len(episode.time_s) == 0:
        raise ValueError("the log holds no complete step")
    measured = episode.measured[tracked_name(episode.measured, episode.metadata, unit)]
    groups = channel_groups(episode.metadata, episode.channel_names, episode.muscle_names, scenario)
    force = None if groups is None else group_force_percent(episode.fitness, episode.muscle_names, groups)
    if not subtitle:
        subtitle = f"RMSE {rmse(measured, episode.target):.2f} {unit}" + ("" if episode.complete else " (cut log)")
    panel = TrackingPanel(label, episode.time_s, measured, episode.target, episode.applied, force, subtitle)
    return panel, episode.channel_names


def comparison_from_logs(
    path: Path, logs: Sequence[tuple[str, Path, str]], *, title: str, unit: str, scenario: str
) -> tuple[Path | None, list[str]]:
    """Comparison figure of ``(label, mcap, subtitle)`` logs; returns the PNG (None if no log was readable) and the
    problems met, one line per unreadable log."""
    from fesrl.logging.mcap_read import EpisodeLogError

    panels, problems, channels = [], [], ()
    for label, log, subtitle in logs:
        try:
            panel, names = panel_from_log(log, label, unit, scenario, subtitle)
            panels.append(panel)
            channels = channels or names
        except (OSError, ValueError, KeyError, EpisodeLogError) as error:
            problems.append(f"{log}: {label} left out of the figure ({type(error).__name__}: {error})")
    if not panels:
        return None, problems
    return comparison_figure(path, panels, title=title, unit=unit, channel_names=channels), problems


def figure_seed(by_controller: dict[str, list[Evaluation]]) -> int | None:
    """The lowest seed evaluated for every controller, else None."""
    common = set.intersection(*({e.seed for e in evals} for evals in by_controller.values()))
    return min(common) if common else None


def trajectory_section(scenario: str, trajectory: str, by_controller: dict[str, list[Evaluation]],
                       out_dir: Path, notes: list[str]) -> list[str]:  # fmt: skip
    """Markdown of one test trajectory: metric table, paired tests, tracking figure."""
    unit = str(next(iter(by_controller.values()))[0].metrics.get("unit", ""))
    lines = [f"### {scenario} / {trajectory}", "", *metric_table(by_controller, unit), "",
             *paired_table(by_controller, unit), ""]  # fmt: skip
    plain = {label: evals for label, evals in by_controller.items() if "[" not in label}  # variants: tables only
    seed = figure_seed(plain or by_controller)
    logs = []
    for label in controller_order(list(plain or by_controller)):
        chosen = min(by_controller[label], key=lambda e: (e.seed != seed, e.seed))
        subtitle = f"seed {chosen.seed}, RMSE {chosen.metrics['rmse']:.2f} {unit}"
        logs.append((label, chosen.mcap, subtitle))
    name = f"tracking_{safe_name(scenario)}_{safe_name(trajectory)}"
    png, problems = comparison_from_logs(
        out_dir / "figures" / f"{name}.png", logs, title=f"{scenario} / {trajectory}", unit=unit, scenario=scenario
    )
    notes.extend(problems)
    if png is not None:
        which = f"seed {seed}" if seed is not None else "each controller's lowest seed (no seed common to all)"
        lines += [f"![{scenario} {trajectory}](figures/{png.name}) ", f"Tracking, {which} (also as SVG); "
                  "controllers with other settings (`[...]`) are in the tables only.", ""]  # fmt: skip
    return lines


def training_section(scenario: str, collection: Collection, out_dir: Path) -> list[str]:
    """Markdown and figure of the RL controllers' training curves on ``scenario``, mean +- std over seeds."""
    curves: dict[str, list[np.ndarray]] = defaultdict(list)
    for curve in sorted(collection.curves, key=lambda c: (c.controller, c.seed)):
        if curve.scenario == scenario:
            curves[curve.controller].append(curve.mean_abs_error)
    if not curves:
        return []
    unit = next((str(e.metrics.get("unit")) for e in collection.evaluations if e.scenario == scenario), "")
    png = training_curves_figure(
        out_dir / "figures" / f"training_{safe_name(scenario)}.png", curves,
        title=f"{scenario}: training episodes, mean |error| over seeds (±1 std)", unit=unit,
    )  # fmt: skip
    return [f"![{scenario} training](figures/{png.name})", "Per-episode mean |error| of the random training "
            "episodes: mean and +-1 standard deviation over seeds.", ""]  # fmt: skip


def summary_table(groups: dict[tuple[str, str], dict[str, list[Evaluation]]]) -> list[str]:
    """Markdown summary, one row per (trajectory, controller): RMSE, stimulation TV, max overshoot, last-minute /
    first-minute RMSE, and the paired-t / Wilcoxon p of the RMSE against each PID source (RL controllers only)."""
    pids = [pid for pid in (PID_SHIPPED, PID_TUNED) if any(pid in by for by in groups.values())]
    header = ["scenario / trajectory", "controller", "RMSE", "stimulation TV", "max overshoot",
              "last / first minute RMSE", *[f"RMSE vs {pid}: p (t / Wilcoxon)" for pid in pids]]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for (scenario, trajectory), by in sorted(groups.items()):
        unit = str(next(iter(by.values()))[0].metrics.get("unit", ""))
        pairs = {(rl, pid): (a, b) for rl, pid, a, b in rmse_pairs(by)}
        for label in controller_order(list(by)):
            evals = by[label]
            ratios = [r for r in map(fatigue_ratio, evals) if r is not None]
            cells = [f"{scenario} `{trajectory}`", label, fmt_mean_std(numbers(evals, "rmse"), unit),
                     fmt_mean_std(numbers(evals, "stimulation_total_variation"), with_n=False),
                     fmt_mean_std(numbers(evals, "max_overshoot"), with_n=False),
                     fmt_mean_std(ratios, with_n=False)]  # fmt: skip
            for pid in pids:
                a, b = pairs.get((label, pid), ([], []))
                test = paired_test(a, b) if len(a) >= 2 else None
                cells.append("n/a" if test is None else f"{fmt_p(test.p_t)} / {fmt_p(test.p_wilcoxon)}")
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def machine_description() -> str:
    """This machine in one line: OS, CPU model and count, Python."""
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))  # fmt: skip
    except (OSError, StopIteration):
        pass
    return f"{platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def group_evaluations(evaluations: Sequence[Evaluation]) -> dict[tuple[str, str], dict[str, list[Evaluation]]]:
    """``{(scenario, trajectory): {controller: evaluations sorted by seed}}``."""
    groups: dict[tuple[str, str], dict[str, list[Evaluation]]] = defaultdict(lambda: defaultdict(list))
    for evaluation in sorted(evaluations, key=lambda e: e.key):
        groups[evaluation.scenario, evaluation.trajectory][evaluation.controller].append(evaluation)
    return {key: dict(by) for key, by in groups.items()}


def write_report(paths: Sequence[Path], out_dir: Path, command: str = "fesrl report") -> Path:
    """Collect the runs in or under ``paths`` and write ``out_dir/report.md`` with its figures; returns its path.

    Raises:
        ConfigError: no evaluated run was found (the reasons are in the message).
    """
    collection = load(list(paths))
    if not collection.evaluations:
        reasons = "; ".join(f"{p}: {why}" for p, why in collection.skipped) or "nothing found"
        raise ConfigError(f"no evaluated runs in {' '.join(map(str, paths))} ({reasons})")
    members = [e for e in collection.evaluations if population_role(e) is not None]  # their own section
    groups = group_evaluations([e for e in collection.evaluations if population_role(e) is None])
    notes = list(collection.notes)
    now = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    runs = {e.run_dir for e in collection.evaluations}
    lines = ["# fesrl report", "", f"Generated {now} by `{command}` on {machine_description()}.", ""]
    for sweep in collection.sweeps:
        jobs = "" if sweep.jobs is None else f", {len(sweep.jobs)} jobs"
        lines.append(f"- Sweep `{sweep.command}` (`{sweep.path}`{jobs})")
    walls = [f"{label} {np.mean(w):.0f} s ({len(w)} runs)" for label, w in sorted(collection.wall_s.items())]
    lines += ["", f"{len(runs)} evaluated runs; {len(collection.skipped)} skipped (listed at the end). "
              f"Mean wall time per run: {', '.join(walls) or 'n/a'}.", "",
              "Values are mean +- sample standard deviation over seeds. " + PID_NOTE, "",
              "## Summary", "", *(summary_table(groups) if groups else ["No runs outside the population section."]),
              "", *claims_section(groups, out_dir), *population_section(members, out_dir)]  # fmt: skip
    for scenario in sorted({s for s, _ in groups}):
        lines += [f"## {scenario}", "", *training_section(scenario, collection, out_dir)]
        for (s, trajectory), by in sorted(groups.items()):
            if s == scenario:
                lines += trajectory_section(scenario, trajectory, by, out_dir, notes)
    lines += ["## Skipped runs", ""] + ([f"- `{p}`: {why}" for p, why in collection.skipped] or ["None."])
    if notes:
        lines += ["", "## Notes", "", *[f"- {note}" for note in notes]]
    path = out_dir / "report.md"
    write_atomic(path, lambda f: f.write(("\n".join(lines) + "\n").encode()))
    return path


class _Parser(argparse.ArgumentParser):
    """argparse that raises ``ConfigError`` (one line, exit code 2 in ``fesrl.cli``) instead of printing usage."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise ConfigError(f"report: {message}")


def report_command(argv: Sequence[str]) -> Path:
    """``fesrl report [--out DIR] PATH...``: write the report and print where it went."""
    parser = _Parser(
        prog="fesrl report",
        description="Compare controllers over seeds: collect the runs in run or multirun directories (metrics.json "
        "and evaluation MCAPs) and write report.md with PNG/SVG figures. Missing or unreadable runs are named "
        "in the report and skipped.",
    )
    parser.add_argument("paths", nargs="+", type=Path, help="run directories, multirun directories, or folders above")
    parser.add_argument(
        "--out", "-o", type=Path, default=None,
        help="output folder (default: outputs/report/<date>_<time>); report.md and figures/ go there",
    )  # fmt: skip
    args = parser.parse_args(list(argv))
    out_dir = args.out or Path("outputs", "report", dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S"))
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"report: --out {out_dir} is not a directory")
    command = " ".join(["fesrl report", *map(str, argv)])
    try:
        path = write_report(args.paths, out_dir, command)
    except OSError as error:  # the output folder cannot be written
        raise ConfigError(f"report: cannot write to --out {out_dir}: {error.strerror or error}") from None
    print(f"report written to {path}")
    return path
