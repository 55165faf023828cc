"""The controller kinds: how a ``controller`` config is checked, prepared (tuned or trained) and built.

``controller.kind`` picks one entry of ``KINDS``; no other code branches on a controller's name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fesrl.config import ConfigError, check_pid, check_sac, require_file
from fesrl.control.base import Controller
from fesrl.envs.fes_env import FesEnv
from fesrl.logging.run_record import RunRecord
from fesrl.runner.build import (
    build_pid,
    check_checkpoint,
    load_gains_file,
    load_sac,
    sac_config,
    trained_pid,
    trained_sac,
)
from fesrl.runner.training import train_sac
from fesrl.runner.tune_run import tune


@dataclass(frozen=True)
class ControllerKind:
    """One kind of controller.

    Attributes:
        learns: trained on episodes (SAC; ``fesrl run`` then also evaluates the shipped PID), else tuned (PID).
        check: the config checks of its settings.
        build: the evaluation controller a config describes (gains file, checkpoint, shipped defaults).
        prepare: ``fesrl train`` in simulation: tune or train in a run directory, returning the run record.
        trained: the controller a ``prepare`` left in a run directory, for the env, tuned for the named scenario.
    """

    learns: bool
    check: Callable[[DictConfig], None]
    build: Callable[[DictConfig, FesEnv], Controller]
    prepare: Callable[[DictConfig, Path], RunRecord]
    trained: Callable[[Path, FesEnv, str], Controller]


def _check_sac(cfg: DictConfig) -> None:
    check_sac(cfg)
    sac_config(cfg)
    if cfg.command == "eval" and OmegaConf.select(cfg, "controller.checkpoint") is None:
        raise ConfigError(
            f"fesrl eval controller={cfg.controller.name} needs a trained checkpoint: train one with `fesrl train "
            f"controller={cfg.controller.name}` (or `fesrl run`) and pass controller.checkpoint=<run dir>/checkpoints/"
            "latest.pt, or evaluate the PID: controller=pid"
        )
    path = require_file(cfg, "controller.checkpoint")
    if path is not None:
        check_checkpoint(cfg, path, f"controller.checkpoint={path}")


def _check_pid(cfg: DictConfig) -> None:
    check_pid(cfg)
    path = require_file(cfg, "controller.gains")
    if path is not None:
        load_gains_file(cfg, path)  # scenario=real: gains of its model, the vertical arm


def _build_sac(cfg: DictConfig, env: FesEnv) -> Controller:
    path = require_file(cfg, "controller.checkpoint", optional=False)
    assert path is not None
    return load_sac(path, env, acting_only=True)


KINDS: dict[str, ControllerKind] = {
    "pid": ControllerKind(learns=False, check=_check_pid, build=lambda cfg, env: build_pid(cfg), prepare=tune,
                          trained=trained_pid),
    "sac": ControllerKind(learns=True, check=_check_sac, build=_build_sac, prepare=train_sac, trained=trained_sac),
}  # fmt: skip


def controller_kind(cfg: DictConfig) -> ControllerKind:
    """The kind of ``cfg.controller`` (``controller.kind``); an unknown one is a ``ConfigError``."""
    kind = cfg.controller.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"controller.kind={kind!r} is not one of {', '.join(KINDS)}")
    return KINDS[kind]
