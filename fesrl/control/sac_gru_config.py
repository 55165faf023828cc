"""The hyper-parameters of the SAC-GRU agent (``fesrl.control.sac_gru``), checked on construction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SACGRUConfig:
    """Hyper-parameters of :class:`SACGRUAgent`."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the actor and of each critic."""
    lr: float = 3e-4
    """Adam learning rate of actor and critics."""
    alpha_lr: float = 3e-4
    """Adam learning rate of the entropy temperature."""
    initial_alpha: float = 0.1
    """Entropy temperature before tuning."""
    gamma: float = 0.99
    """Discount factor per control step."""
    tau: float = 0.005
    """Polyak factor of the target critics."""
    target_entropy_per_channel: float = -1.0
    """Entropy the temperature tuning holds, per channel (nats; -1 is SAC's usual ``-action_dim`` in all). Lower
    would let the policy hold a channel nearer 0 intensity; every scenario keeps -1 (docs/notes.md, "SAC-GRU")."""
    batch_size: int = 256
    """Transitions per SAC update."""
    updates_per_episode: int = 300
    """SAC updates in each learning phase."""
    buffer_capacity_steps: int = 200_000
    """Raw control steps kept in the replay (oldest episodes dropped first)."""
    gru_hidden: int = 20
    """GRU hidden units (20 in the paper)."""
    gru_epochs: int = 5
    """Passes over the stored episodes per learning phase when training the GRU."""
    gru_lr: float = 1e-3
    """Adam learning rate of the GRU's next-state prediction."""
    gru_bptt_steps: int = 50
    """Window of truncated back-propagation through time, control steps."""
    gru_batch_episodes: int = 16
    """Episodes per GRU minibatch."""
    her: bool = True
    """Add a hindsight copy of every transition (target := tracked value reached)."""
    her_offset_steps: int = 1
    """The hindsight copy of step ``t`` targets the tracked value reached at step ``t + her_offset_steps`` (held at
    the episode's end): 1, the state the step reached (the paper: its error is 0, only the stimulation cost is
    left); more, a target a few steps ahead of the one reached, so that the copy keeps an informative error."""
    smooth_temporal: float = 0.0
    """CAPS temporal smoothness weight on the actor (``fesrl.control.sac.SACUpdateConfig``); 0: off."""
    smooth_spatial: float = 0.0
    """CAPS spatial smoothness weight on the actor; 0: off."""
    smooth_sigma: float = 0.05
    """CAPS spatial term's input noise (normalised input units)."""
    use_gru: bool = True
    """False: the ``sac_mlp`` ablation, the networks see the normalised raw observation."""
    observation_input: bool = False
    """True: actor and critics see ``concat(z[t], s[t], target[t])``, the GRU's summary of the history *and* the
    normalised measurement itself (crank angle as sin/cos), not the summary alone (the paper). Ours, on for cycling
    (docs/notes.md, "SAC-GRU"). No effect with ``use_gru=False`` (the measurement is already the input)."""
    error_input: bool = False
    """True: the networks also see the tracking error at a fixed gain
    (:meth:`~fesrl.control.state_rep.ObservationScaler.error_feature`), recomputed for hindsight copies. Ours: the
    target and measurement, each normalised over its whole range, resolve a few RPM of error only weakly."""
    action_pattern: str | None = None
    """A state-dependent on/off mask on the policy's intensities (:mod:`fesrl.control.action_pattern`):
    ``cycling_selection``, the PID's crank-angle muscle-selection windows; None: every channel free (the paper)."""
    action_pattern_lookahead_s: float = 0.025
    """The pattern is read this far ahead along the crank (s): half the 0.05 s cycling control period, as the PID."""
    gru_episodes_per_epoch: int | None = None
    """At most this many stored episodes (drawn at random) per GRU epoch; None: all of them. Bounds the learning
    phase's GRU cost, which otherwise grows with the buffer (docs/notes.md, "SAC-GRU")."""
    incremental_step: float | None = None
    """None: the policy sets each channel's intensity (the paper). A number in (0, 1]: the policy sets its change,
    at most this much per action (``fesrl.control.incremental``; the stimulator's 2 /s slew at 10 Hz is 0.2), and the
    networks also see the intensity delivered at the previous action. Not with an ``action_pattern``."""
    warmup_episodes: int = 2
    """First episodes explored with uniform random actions instead of the policy."""
    seed: int = 0
    """Seed of the agent's own generators (initial weights, exploration, sampling)."""

    def __post_init__(self) -> None:
        for name in ("lr", "alpha_lr", "gru_lr", "initial_alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.action_pattern is not None:
            from fesrl.control.action_pattern import ACTION_PATTERNS

            if self.action_pattern not in ACTION_PATTERNS:
                raise ValueError(f"unknown action_pattern {self.action_pattern!r}; choose one of "
                                 f"{', '.join(ACTION_PATTERNS)} or null")  # fmt: skip
        positive = ("batch_size", "buffer_capacity_steps", "gru_hidden", "gru_bptt_steps", "gru_batch_episodes",
                    "her_offset_steps")  # fmt: skip
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("smooth_temporal", "smooth_spatial", "smooth_sigma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        step = self.incremental_step
        if step is not None:
            if isinstance(step, bool) or not isinstance(step, int | float) or not 0.0 < step <= 1.0:
                raise ValueError(f"incremental_step must be null or a number in (0, 1], got {step!r}")
            if self.action_pattern is not None:
                pattern = self.action_pattern
                raise ValueError(f"incremental_step={step} does not combine with action_pattern={pattern!r} "
                                 "(a masked channel's change has no meaning); use one")  # fmt: skip
        if not np.isfinite(self.target_entropy_per_channel):
            raise ValueError(f"target_entropy_per_channel must be finite, got {self.target_entropy_per_channel}")
        if self.gru_episodes_per_epoch is not None and self.gru_episodes_per_epoch <= 0:
            raise ValueError(f"gru_episodes_per_epoch must be > 0 or None, got {self.gru_episodes_per_epoch}")
        for name in ("updates_per_episode", "gru_epochs", "warmup_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.gamma < 1.0 or not 0.0 < self.tau <= 1.0:
            raise ValueError(f"need 0 <= gamma < 1 and 0 < tau <= 1, got gamma={self.gamma}, tau={self.tau}")
        if not self.hidden_sizes or min(self.hidden_sizes) <= 0:
            raise ValueError(f"hidden_sizes must be non-empty positive widths, got {self.hidden_sizes}")
