"""Figures: the tracking figure of one evaluation episode (like the paper's Fig. 4)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def tracking_figure(
    path: Path,
    *,
    title: str,
    time_s: np.ndarray,
    measured: np.ndarray,
    target: np.ndarray,
    unit: str,
    stimulation: np.ndarray,
    channel_names: tuple[str, ...],
    fitness_percent: np.ndarray,
) -> Path:
    """Write a PNG: measured vs target, stimulation per channel, and % max force, against time.

    Args:
        path: output file (``.png``).
        title: figure title (controller, scenario, trajectory, RMSE).
        time_s: sample times in s, ``(T,)``.
        measured: tracked quantity, ``(T,)``.
        target: its target, ``(T,)``.
        unit: ``deg`` or ``RPM``.
        stimulation: applied intensity, ``(T, C)``.
        channel_names: one name per channel.
        fitness_percent: mean % max force of each channel's muscles, ``(T, C)``.
    """
    fig, (ax_track, ax_stim) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, height_ratios=(2, 1))
    ax_track.plot(time_s, target, color="0.4", linestyle="--", label="target")
    ax_track.plot(time_s, measured, color="tab:blue", label="measured")
    ax_track.set_ylabel(f"tracked ({unit})")
    ax_track.set_title(title)
    ax_track.legend(loc="upper right")
    ax_force = ax_stim.twinx()
    for c, name in enumerate(channel_names):
        ax_stim.plot(time_s, stimulation[:, c], label=f"stim {name}", linewidth=0.8)
        ax_force.plot(time_s, fitness_percent[:, c], linestyle=":", label=f"%max force {name}")
    ax_stim.set_ylim(-0.02, 1.02)
    ax_stim.set_ylabel("intensity")
    ax_force.set_ylim(0, 102)
    ax_force.set_ylabel("% max force")
    ax_stim.set_xlabel("time (s)")
    ax_stim.legend(loc="upper left", fontsize="small")
    ax_force.legend(loc="lower left", fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def training_figure(path: Path, history: list[dict[str, float]], unit: str) -> Path:
    """Write a PNG of the per-episode mean absolute tracking error and return against the episode."""
    episodes = [row["episode"] for row in history]
    fig, (ax_error, ax_return) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax_error.plot(episodes, [row["mean_abs_error"] for row in history], marker=".")
    ax_error.set_ylabel(f"mean |error| ({unit})")
    ax_return.plot(episodes, [row["return"] for row in history], marker=".", color="tab:green")
    ax_return.set_ylabel("return")
    ax_return.set_xlabel("episode")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
