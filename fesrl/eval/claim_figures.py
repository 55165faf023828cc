"""Figures of the paper's claims (matplotlib, Agg; PNG and SVG like ``fesrl.eval.plots``).

- ``muscle_pattern_figure``: each cycling muscle's mean intensity against crank angle, mean +- std over seeds, per
  controller, beside de Sousa et al.'s (2016) windows.
- ``front_figure``: RMSE against stimulation total variation, one line per controller family (SAC over
  ``stimulation_change_weight``, the PID over its tuning's ``tv_weight``), error bars over seeds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from fesrl.eval.plots import save_figure
from fesrl.physiology.cycling_pattern import CHANNEL_NAMES, muscle_selection_pattern


def muscle_pattern_figure(
    path: Path, centres_deg: np.ndarray, profiles: Mapping[str, np.ndarray], *, title: str
) -> Path:
    """Write a 3 x 2 grid (muscles x legs): mean intensity against crank angle, with de Sousa's window shaded.

    Args:
        path: output ``.png`` (the ``.svg`` goes next to it).
        centres_deg: crank-angle bin centres (deg), ``(B,)``.
        profiles: ``{label: (S, B, 6)}``, one profile per seed (``fesrl.eval.muscle_pattern.crank_angle_profile``),
            channels in ``CHANNEL_NAMES`` order; drawn as the mean over seeds with a +-1 std band.
        title: figure title.
    """
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True, sharey=True)
    fine = np.linspace(0.0, 360.0, 721)
    windows = muscle_selection_pattern(fine)  # at rest cadence; the PID moves them ~10-20 deg earlier at 30-45 RPM
    for c, name in enumerate(CHANNEL_NAMES):
        ax = axes[c % 3, c // 3]
        ax.fill_between(fine, 0.0, windows[:, c], color="0.85", step="mid", label="de Sousa window")
        for label, per_seed in profiles.items():
            per_seed = np.asarray(per_seed, dtype=np.float64)
            mean = np.nanmean(per_seed[:, :, c], axis=0)
            line = ax.plot(centres_deg, mean, linewidth=1.2, label=f"{label} (n={len(per_seed)})")[0]
            if len(per_seed) > 1:
                std = np.nanstd(per_seed[:, :, c], axis=0, ddof=1)
                ax.fill_between(centres_deg, mean - std, mean + std, color=line.get_color(), alpha=0.2)
        ax.set_title(name, fontsize="medium")
        ax.set_xlim(0, 360)
        ax.set_xticks(range(0, 361, 60))
        ax.set_ylim(0, 1.02)
    for ax in axes[-1]:
        ax.set_xlabel("crank angle (deg, 0 = right pedal at the top)")
    for ax in axes[:, 0]:
        ax.set_ylabel("mean intensity")
    axes[0, 1].legend(loc="upper right", fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


@dataclass(frozen=True)
class FrontPoint:
    """One setting of a controller family on one test trajectory, over seeds.

    Attributes:
        weight: the swept weight (SAC's ``stimulation_change_weight`` or the PID tuning's ``tv_weight``).
        rmse: RMSE per seed (unit), ``(S,)``.
        tv: stimulation total variation per seed (intensity), ``(S,)``.
        seeds: the seeds, ``(S,)``.
    """

    weight: float
    rmse: np.ndarray
    tv: np.ndarray
    seeds: tuple[int, ...]


def front_figure(path: Path, fronts: Mapping[str, Sequence[FrontPoint]], *, title: str, unit: str) -> Path:
    """Write RMSE (x) against stimulation TV (y): per family its points in weight order, mean +- std over seeds
    as error bars, each point labelled with its weight. Lower and further left is better on both axes."""
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for family, points in fronts.items():
        points = sorted(points, key=lambda p: p.weight)
        x = np.asarray([np.mean(p.rmse) for p in points])
        y = np.asarray([np.mean(p.tv) for p in points])
        xerr = [np.std(p.rmse, ddof=1) if len(p.rmse) > 1 else 0.0 for p in points]
        yerr = [np.std(p.tv, ddof=1) if len(p.tv) > 1 else 0.0 for p in points]
        n = ", ".join(sorted({str(len(p.rmse)) for p in points}))
        ax.errorbar(x, y, xerr=xerr, yerr=yerr, marker="o", capsize=3, linewidth=1.2, label=f"{family} (n={n})")
        for p, xi, yi in zip(points, x, y, strict=True):
            ax.annotate(f"{p.weight:g}", (xi, yi), textcoords="offset points", xytext=(5, 4), fontsize="small")
    ax.set_xlabel(f"RMSE ({unit})")
    ax.set_ylabel("stimulation total variation (intensity)")
    ax.set_title(title, fontsize="medium")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)
