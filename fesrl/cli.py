"""The ``fesrl`` command: ``fesrl run | train | eval | tune [overrides...]`` on Hydra, and ``fesrl report <dirs>``.

Hydra has no subcommands, so ``main`` takes the first argument as the command, checks the overrides by composing
the config first (so a user error is one line and exit code 2, before anything is written), and hands the rest
to a ``@hydra.main`` function with ``command=<name>`` and ``hydra.job.name=<name>`` added. ``report`` takes
directories, not overrides: it runs without Hydra (``fesrl.eval.report``), with the same one-line errors.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException, MissingConfigException
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from fesrl.cli_help import groups_help
from fesrl.config import ConfigError, NothingToDo
from fesrl.plants.hardware import HardwareError, OperatorStop, UnconfirmedStop
from fesrl.stim import unconfirmed
from fesrl.termination import EXIT_STOP_UNCONFIRMED, EXIT_TERMINATED, Terminated, raise_on_sigterm, sigterm_raises

COMMANDS = ("run", "train", "eval", "tune", "threshold")
REPORT = "report"
EMULATE = "emulate"
RECOVER = "recover"
EXPORT = "export"
EXIT_HARDWARE_ERROR = 1
USAGE = f"""usage: fesrl {{{",".join(COMMANDS)}}} [-m] [key=value ...] [--cfg job] [--help]
       fesrl report [--out DIR] RUN_OR_MULTIRUN_DIR... [--help]
       fesrl emulate stimulator=rehastim1|rehastim2 [stimulator.emulator.KEY=VALUE ...]
       fesrl recover FILE_OR_DIR...
       fesrl export RUN_OR_SWEEP_DIR... --format csv|parquet|mat [--out DIR]

  run     prepare the default controller (tune or train), evaluate it, print a results table
  train   train a controller (controller=pid tunes it)
  eval    evaluate a controller on the scenario's test trajectories (or task.trajectory=<file.csv>)
  tune    tune PID gains by CMA-ES
  threshold  scenario=real: measure each channel's motor threshold and tolerated level (thresholds.json)
  report  compare the runs in run/multirun directories over seeds: report.md with tables, paired tests, figures
  emulate an emulated person behind an emulated RehaStim and two BNO055 IMUs on ptys, for scenario=real
  recover make the MCAP logs of a killed run complete (any MCAP reader, Foxglove, opens them); keeps <file>.partial
  export  every episode as tidy tables (one row per step) with the run's metrics and metadata: CSV, Parquet, MATLAB

{groups_help()}
examples: fesrl run; fesrl eval controller=pid scenario=horizontal; fesrl tune -m seed=0,1,2;
          fesrl run -m seed=0,1 hydra/launcher=joblib; fesrl report outputs/multirun/run/<time>
"""
EXIT_USER_ERROR = 2
FLAGS_WITH_VALUE = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                    "--config-dir", "-cd", "--experimental-rerun", "--shell-completion", "-sc")  # fmt: skip
INFO_CHOICES = ("all", "config", "defaults", "defaults-tree", "plugins", "searchpath")
HYDRA_FLAGS_WITHOUT_CHECK = ("--cfg", "-c", "--help", "-h", "--hydra-help", "--info", "-i", "--resolve")


def fail(message: str) -> None:
    """Print a one-line user error and exit with code 2."""
    print(f"fesrl: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_USER_ERROR)


def missing_config_message(error: MissingConfigException) -> str:
    """One line from Hydra's 'Could not find' error: the bad option and the choices."""
    missing = error.missing_cfg_file or ""
    group, _, option = missing.rpartition("/")
    if group and error.options is not None:
        return f"unknown {group} option {option!r}; choose one of: {', '.join(error.options)}"
    return str(error).splitlines()[0]


def composition_message(error: Exception) -> str:
    """One line from a Hydra/OmegaConf error while composing: the override and why its value does not fit."""
    message = str(error).strip().splitlines()[0]
    if message.startswith("Could not override"):
        return f"{message.rstrip('.')}: no such key in this config (check the controller/scenario chosen)"
    cause = error.__cause__
    if message.startswith("Error merging override") and cause is not None and str(cause).strip():
        return f"{message}: {str(cause).strip().splitlines()[0]}"
    return message


def precheck(command: str, overrides: list[str]) -> None:
    """Compose the config with ``overrides`` and run the value checks; ``fail`` on any user error."""
    from hydra import compose, initialize_config_module

    from fesrl.experiment import check

    try:
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose(config_name="config", overrides=[*overrides, f"command={command}"])
        check(cfg)
    except MissingConfigException as error:
        fail(missing_config_message(error))
    except (HydraException, OmegaConfBaseException) as error:
        fail(composition_message(error))
    except ConfigError as error:
        fail(str(error))
    except NothingToDo as note:
        nothing_to_do(note)


def nothing_to_do(note: NothingToDo) -> None:
    """One line on stderr for a command that would change nothing, and exit code 0 (nothing was written)."""
    print(f"fesrl: {note}", file=sys.stderr)
    raise SystemExit(0)


def run_dirs(command: str, overrides: list[str]) -> tuple[Path, Path | None]:
    """The run directory Hydra will create for these overrides (resolved now) and the ``resume`` directory, if any."""
    from hydra import compose, initialize_config_module

    try:
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose(config_name="config", overrides=[*overrides, f"command={command}",
                          f"hydra.job.name={command}"], return_hydra_config=True)  # fmt: skip
            HydraConfig.instance().set_config(cfg)  # for ${hydra:job.name} in hydra.run.dir
            run_dir = Path(os.path.abspath(str(cfg.hydra.run.dir)))
    except (HydraException, OmegaConfBaseException) as error:
        fail(composition_message(error))
    finally:
        HydraConfig.instance().cfg = None
    return run_dir, None if cfg.resume is None else Path(os.path.abspath(str(cfg.resume)))


def resumed_run_dir(overrides: list[str]) -> Path | None:
    """The ``resume=`` directory of ``overrides`` if it is a run directory (it has a lock file), else ``None``."""
    for override in overrides:
        key, _, value = override.partition("=")
        if key.lstrip("+") == "resume" and value.strip("'\"") not in ("", "null", "None"):
            path = Path(os.path.abspath(value.strip("'\"")))
            return path if (path / ".fesrl.lock").is_file() else None
    return None


def pin_run_dir(overrides: list[str], run_dir: Path) -> list[str]:
    """``overrides`` with ``hydra.run.dir`` set to ``run_dir``, so that Hydra uses the directory that was locked
    (its default name has the time in seconds, which may tick between two resolutions)."""
    text = str(run_dir)
    if "'" in text or "\\" in text or "${" in text:  # not expressible as a quoted Hydra value: leave it to Hydra
        return overrides
    kept = [o for o in overrides if o.lstrip("+~").split("=", 1)[0] != "hydra.run.dir"]
    return [*kept, f"hydra.run.dir='{text}'"]


def lock(directories: list[Path]) -> None:
    """Lock each run directory for the rest of this process; ``fail`` (exit 2, nothing written) if one is in use."""
    from fesrl.run_lock import RunDirectoryBusy, lock_run_dir

    try:
        for directory in directories:
            lock_run_dir(directory)
    except RunDirectoryBusy as error:
        fail(f"{error}; wait for it to end or choose another hydra.run.dir")


def session_hint(cfg: DictConfig, run_dir: Path) -> str:
    """``"; continue with: ..."`` after a stopped ``scenario=real`` session that recorded a finished stage, else ""."""
    session = Path(str(cfg.resume)) if cfg.resume is not None else run_dir
    if cfg.scenario.name != "real" or cfg.command not in ("train", "run") or not (session / "session.json").is_file():
        return ""
    return f"; continue with: fesrl {cfg.command} resume={session} and the same device overrides"


def exit_if_stop_unconfirmed() -> None:
    """While a stimulator's stop is not proven (``fesrl.stim.unconfirmed``): its one line, which ends with the
    emergency-switch words, and exit code 3, whatever else ended the job."""
    message = unconfirmed.message()
    if message is not None:
        print(f"fesrl: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_STOP_UNCONFIRMED) from None


@contextlib.contextmanager
def unproven_stop_decides() -> Iterator[None]:
    """Around a job: however it ends (a return, any exception, SIGTERM, Ctrl-C, a ``SystemExit``), an unproven stop
    decides the message and the exit code (``exit_if_stop_unconfirmed``) before any handler could say "stopped"."""
    try:
        yield
    except BaseException:
        exit_if_stop_unconfirmed()
        raise
    exit_if_stop_unconfirmed()


def terminated(cfg: DictConfig | None = None, run_dir: Path | None = None) -> None:
    """One line for a SIGTERM (stimulation is off and logs are finished by now), and exit code 143; exit code 3 and
    the emergency line instead while a stop is not proven."""
    exit_if_stop_unconfirmed()
    message = "fesrl: terminated (SIGTERM); stimulation stopped, episode logs finished"
    hint = session_hint(cfg, run_dir) if cfg is not None and run_dir is not None else ""
    if hint:
        message += hint
    elif cfg is not None and run_dir is not None and cfg.command in ("train", "run"):
        if (run_dir / "checkpoints" / "latest.pt").is_file():
            message += f"; continue with: fesrl {cfg.command} resume={run_dir}"
    print(message, file=sys.stderr)
    raise SystemExit(EXIT_TERMINATED)


@hydra.main(version_base="1.3", config_path="configs", config_name="config")
def hydra_entry(cfg: DictConfig) -> None:
    from fesrl.experiment import execute
    from fesrl.live.session import serving

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    lock([run_dir] + ([Path(str(cfg.resume))] if cfg.resume is not None else []))  # -m jobs; held already otherwise
    try:
        with sigterm_raises(), serving(cfg), unproven_stop_decides():  # a launcher's job does not come through main()
            execute(cfg, run_dir)
    except Terminated:  # SIGTERM, from a scheduler (SLURM preemption) or kill: like Ctrl-C, with its own code
        terminated(cfg, Path(str(cfg.resume)) if cfg.resume is not None else run_dir)
    except ConfigError as error:
        fail(str(error))
    except NothingToDo as note:  # a -m job (no precheck): its .hydra/ is written, its resumed directory untouched
        nothing_to_do(note)
    except UnconfirmedStop as error:  # the stimulator never acknowledged a stop: it may still stimulate
        print(f"fesrl: error: {error}", file=sys.stderr)
        raise SystemExit(EXIT_STOP_UNCONFIRMED) from None
    except OperatorStop as error:  # a key on the terminal: stimulation is off, logs are closed
        print(f"fesrl: {error}{session_hint(cfg, run_dir)}", file=sys.stderr)
        raise SystemExit(130) from None
    except HardwareError as error:  # the stimulator is already stopped; logs are closed by now
        print(f"fesrl: error: {error}{session_hint(cfg, run_dir)}", file=sys.stderr)
        raise SystemExit(EXIT_HARDWARE_ERROR) from None
    except KeyboardInterrupt:
        exit_if_stop_unconfirmed()
        print("fesrl: interrupted", file=sys.stderr)
        raise SystemExit(130) from None


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``fesrl`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        raise SystemExit(0 if args else EXIT_USER_ERROR)
    command, rest = args[0], args[1:]
    if command == REPORT:
        report(rest)
        return
    if command == EMULATE:
        emulate(rest)
        return
    if command == RECOVER:
        recover(rest)
        return
    if command == EXPORT:
        export(rest)
        return
    if command not in COMMANDS:
        fail(f"unknown command {command!r}; choose one of: {', '.join((*COMMANDS, REPORT, EMULATE, RECOVER, EXPORT))}")
    raise_on_sigterm()
    try:
        start(command, rest)
    except Terminated:  # before or after the job itself (composing, Hydra's own files): nothing to stop yet
        terminated()


def start(command: str, rest: list[str]) -> None:
    """Check the overrides, then run ``command`` through Hydra."""
    overrides, flags = split_arguments(rest)
    multirun = any(a in ("-m", "--multirun") for a in flags)
    if multirun and not any(a in HYDRA_FLAGS_WITHOUT_CHECK for a in flags):
        for job in sweep_jobs(overrides):  # every job checked before the sweep writes anything
            precheck(command, job)
    if not multirun and not any(a in HYDRA_FLAGS_WITHOUT_CHECK for a in flags):
        running = resumed_run_dir(overrides)
        if running is not None:  # a resume of a run still going on is refused before its checkpoint is even read
            lock([running])
        precheck(command, overrides)
        run_dir, resumed = run_dirs(command, overrides)
        lock([run_dir] + ([resumed] if resumed is not None else []))  # before Hydra writes .hydra/ and its log
        overrides = pin_run_dir(overrides, run_dir)
    # Hydra's argparse wants the overrides in one contiguous run.
    sys.argv = [f"fesrl {command}", *overrides, f"command={command}", f"hydra.job.name={command}", *flags]
    hydra_entry()


def sweep_jobs(overrides: list[str]) -> list[list[str]]:
    """The overrides of each job of a ``-m`` sweep (``fesrl.eval.run_collection.expand_sweep``); a sweep Hydra's parser
    rejects is one line and exit 2; a range or interval sweep is left to Hydra unchecked (no jobs)."""
    from hydra.errors import OverrideParseException

    from fesrl.eval.run_collection import expand_sweep

    try:
        return expand_sweep(overrides)
    except OverrideParseException as error:
        fail(str(error).strip().splitlines()[0])
    except ValueError:  # range()/interval(): the basic sweeper expands them itself
        return []
    raise AssertionError("unreachable: fail() exits")


def report(args: list[str]) -> None:
    """``fesrl report``: no Hydra composition (it takes directories); a user error is one line and exit code 2."""
    from fesrl.eval.report import report_command

    try:
        report_command(args)
    except ConfigError as error:
        fail(str(error))


def export(args: list[str]) -> None:
    """``fesrl export``: no Hydra (it takes directories); a bad path, format or log is one line and exit code 2."""
    from fesrl.export.command import export_command

    if any(a in ("-h", "--help") for a in args):
        print(USAGE)
        raise SystemExit(0)
    try:
        export_command(args)
    except ConfigError as error:
        fail(str(error))


def recover(args: list[str]) -> None:
    """``fesrl recover FILE_OR_DIR...``: one line per MCAP file; any file that could not be made complete: exit 2."""
    from fesrl.logging.mcap_read import EpisodeLogError
    from fesrl.logging.recover import mcap_files, recover_file
    from fesrl.run_lock import RunDirectoryBusy

    if not args or any(a in ("-h", "--help") for a in args):
        print(USAGE)
        raise SystemExit(0 if args else EXIT_USER_ERROR)
    failed = False
    for target in map(Path, args):
        if not target.exists():
            print(f"fesrl: error: {target}: no such file or directory", file=sys.stderr)
            failed = True
            continue
        for path in mcap_files(target):
            if path.stat().st_size == 0:
                print(f"{path}: empty (killed before its header was written), nothing to recover")
                continue
            try:
                print(recover_file(path).describe())
            except RunDirectoryBusy as error:  # a live writer: replacing its file now would lose what it writes next
                print(f"fesrl: error: {error}; recover {path} after it ends", file=sys.stderr)
                failed = True
            except (EpisodeLogError, OSError) as error:
                print(f"fesrl: error: {error}", file=sys.stderr)
                failed = True
    if failed:
        raise SystemExit(EXIT_USER_ERROR)


def emulate(args: list[str]) -> None:
    """``fesrl emulate``: compose the ``stimulator`` group with the overrides, then serve until SIGINT/SIGTERM.

    The person (``stimulator.emulator.person``, a person preset) answers the pulses it receives (mA, us) on its own
    reference channel (``person.stimulus``), so the client's current range (``stimulator.current_min_ma``, ...) is
    not read here.
    """
    import signal

    from hydra import compose, initialize_config_module

    from fesrl.emulator.command import PROTOCOLS, PersonConfig, serve

    overrides, flags = split_arguments(args)
    if any(flag in ("-h", "--help") for flag in flags):
        print(USAGE)
        raise SystemExit(0)
    if flags:
        fail(f"emulate takes key=value overrides only, not {' '.join(flags)}")
    try:
        with initialize_config_module(config_module="fesrl.configs", version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides)
    except MissingConfigException as error:
        fail(missing_config_message(error))
    except (HydraException, OmegaConfBaseException) as error:
        fail(composition_message(error))
    if cfg.stimulator.name not in PROTOCOLS:
        fail(f"emulate needs stimulator=rehastim1 or rehastim2, not stimulator={cfg.stimulator.name}")
    settings = dict(cfg.stimulator.emulator)
    duration_s = settings.pop("duration_s", None)
    try:
        person = PersonConfig(**settings)
    except (TypeError, ValueError) as error:
        fail(f"stimulator.emulator: {error}")

    def terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # serve() closes the ptys and says so

    signal.signal(signal.SIGTERM, terminate)
    serve(str(cfg.stimulator.name), person, None if duration_s is None else float(duration_s))


def split_arguments(args: list[str]) -> tuple[list[str], list[str]]:
    """Split Hydra arguments into overrides (``key=value``) and flags with their values, order kept in each."""
    overrides, flags = [], []
    expecting_value = False
    for arg in args:
        if expecting_value:
            flags.append(arg)
            expecting_value = False
        elif arg.startswith("-"):
            flags.append(arg)
            expecting_value = arg in FLAGS_WITH_VALUE
        elif flags and flags[-1] in ("--info", "-i") and arg in INFO_CHOICES:
            flags.append(arg)
        else:
            overrides.append(arg)
    return overrides, flags


if __name__ == "__main__":
    main()
