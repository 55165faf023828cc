"""``fesrl export <run dir | sweep>... --format csv|parquet|mat [--out DIR]``: a run's records for any tool.

For each run directory (a directory with ``config.yaml`` or episode MCAPs; a sweep's runs are found below it):

- ``steps.<ext>``: every episode's steps stacked, one row per step (``fesrl.export.tables``), an ``episode``
  column naming the MCAP it came from (``eval_traj`` for ``episodes/eval_traj.mcap``);
- ``sensor.<ext>``: the raw hardware readings (``/fes/sensor``), when there are any;
- ``metadata.json``: the run's metrics, config (parsed), session progress, subject (the config's ``person``) and
  one entry per episode (file, steps, whether its log was complete, its MCAP metadata), with ``metrics.json``,
  ``config.yaml`` and ``session.json`` copied beside it unchanged;
- ``--format mat``: ``run.mat`` instead of the tables, with ``steps``, ``sensor`` and the metadata as structs.

An unfinished MCAP (a killed run) is read with ``fesrl.logging.mcap_read.read_episode``, which keeps what
``fesrl recover`` would: every step of the finished chunks. ``--out`` defaults to ``<target>/export``; each export
root gets ``fesrl_export.json`` and is skipped when a later export searches for runs.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from fesrl.config import ConfigError
from fesrl.export.tables import Table, episode_table, num_rows, sensor_table, stack
from fesrl.export.writers import FORMATS, MissingExtra, write_csv, write_mat, write_parquet
from fesrl.logging.mcap_read import EpisodeLogError, read_episode

MANIFEST = "fesrl_export.json"
RUN_FILES = ("metrics.json", "config.yaml", "session.json")
"""Copied beside the export unchanged, when the run has them."""
EPISODES_DIR = "episodes"
USAGE = "usage: fesrl export RUN_OR_SWEEP_DIR... --format csv|parquet|mat [--out DIR]"


@dataclass(frozen=True)
class ExportArgs:
    targets: tuple[Path, ...]
    format: str
    out: Path | None


def parse_args(args: list[str]) -> ExportArgs:
    """The command line of ``fesrl export``; ``ConfigError`` (one line) for a bad one."""
    targets: list[Path] = []
    options: dict[str, str] = {}
    i = 0
    while i < len(args):
        arg = args[i]
        key, eq, value = arg.partition("=")
        if key in ("--format", "--out"):
            if not eq:
                if i + 1 >= len(args):
                    raise ConfigError(f"{key} needs a value; {USAGE}")
                i, value = i + 1, args[i + 1]
            options[key] = value
        elif arg.startswith("-"):
            raise ConfigError(f"unknown option {arg!r}; {USAGE}")
        else:
            targets.append(Path(arg))
        i += 1
    fmt = options.get("--format", "csv")
    if fmt not in FORMATS:
        raise ConfigError(f"unknown --format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    if not targets:
        raise ConfigError(f"no run or sweep directory given; {USAGE}")
    for target in targets:
        if not target.is_dir():
            raise ConfigError(f"{target}: not a run or sweep directory")
    return ExportArgs(tuple(targets), fmt, Path(options["--out"]) if "--out" in options else None)


def _exported(path: Path, root: Path) -> bool:
    """Whether ``path`` lies in an export written before (a directory with a manifest, up to ``root``)."""
    for parent in [path, *path.parents]:
        if (parent / MANIFEST).is_file():
            return True
        if parent == root:
            break
    return False


def find_runs(target: Path) -> list[Path]:
    """``target`` when it is a run directory, else the run directories below it (a sweep), sorted."""
    if (target / "config.yaml").is_file() or (target / EPISODES_DIR).is_dir():
        return [target]
    found = {p.parent for p in target.rglob("config.yaml")} | {p.parent for p in target.rglob(EPISODES_DIR)}
    runs = sorted(p for p in found if ".hydra" not in p.parts and "config_history" not in p.parts
                  and not _exported(p, target))  # fmt: skip
    return [r for r in runs if not any(o != r and o in r.parents for o in runs)]  # nested: part of the outer run


def episode_files(run: Path) -> list[Path]:
    """The episode MCAPs of ``run`` (``episodes/`` and any evaluation subdirectory's), sorted."""
    return sorted(p for p in run.rglob("*.mcap") if p.is_file() and not _exported(p.parent, run))


def episode_name(run: Path, path: Path) -> str:
    """``eval_traj`` for ``<run>/episodes/eval_traj.mcap``, ``baseline_pid/eval_traj`` for a baseline's."""
    parts = [p for p in path.relative_to(run).with_suffix("").parts if p != EPISODES_DIR]
    return "/".join(parts)


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text()) if path.is_file() else None


def run_tables(run: Path) -> tuple[Table, Table, dict[str, Any]]:
    """The stacked steps and sensor tables of ``run`` and its metadata."""
    steps, sensors, episodes = [], [], []
    for path in episode_files(run):
        if path.stat().st_size == 0:
            continue  # killed before its header: nothing in it
        name = episode_name(run, path)
        try:
            episode = read_episode(path)
        except EpisodeLogError as error:
            raise ConfigError(str(error)) from None
        steps.append(episode_table(episode, name))
        sensors.append(sensor_table(episode, name))
        mcap_metadata = {k: v for k, v in episode.metadata.items() if k != "config"}
        episodes.append({"name": name, "file": str(path.relative_to(run)), "steps": len(episode.time_s),
                         "complete": episode.complete, "metadata": mcap_metadata})  # fmt: skip
    config_path = run / "config.yaml"
    config = yaml.safe_load(config_path.read_text()) if config_path.is_file() else None
    metadata = {
        "source": str(run.resolve()),
        "metrics": _read_json(run / "metrics.json"),
        "config": config,
        "session": _read_json(run / "session.json"),
        "subject": config.get("person") if isinstance(config, dict) else None,
        "episodes": episodes,
    }
    return stack(steps), stack(sensors), metadata


def export_run(run: Path, out: Path, fmt: str) -> str:
    """Export ``run`` into ``out`` (created) in format ``fmt``; one line saying what was written."""
    steps, sensor, metadata = run_tables(run)
    out.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if (run / name).is_file():
            shutil.copy2(run / name, out / name)
    metadata_json = json.dumps(metadata, indent=2, allow_nan=True)
    (out / "metadata.json").write_text(metadata_json)
    if fmt == "mat":
        write_mat(out / "run.mat", {"steps": steps, "sensor": sensor}, metadata)
    else:
        for label, table in (("steps", steps), ("sensor", sensor)):
            if not table:
                continue
            if fmt == "csv":
                write_csv(out / f"{label}.csv", table)
            else:
                write_parquet(out / f"{label}.parquet", table, metadata_json)
    unfinished = sum(not e["complete"] for e in metadata["episodes"])
    note = f" ({unfinished} unfinished log(s) read as `fesrl recover` would)" if unfinished else ""
    return f"{run}: {len(metadata['episodes'])} episode(s), {num_rows(steps)} steps -> {out}{note}"


def export_command(args: list[str]) -> None:
    """``fesrl export``; raises ``ConfigError`` (one line, exit 2 in the CLI) for a bad path, format or log."""
    parsed = parse_args(args)
    for target in parsed.targets:
        runs = find_runs(target)
        if not runs:
            raise ConfigError(f"{target}: no run directory (config.yaml or episodes/*.mcap) in it or below it")
        root = parsed.out if parsed.out is not None else target / "export"
        if len(parsed.targets) > 1 and parsed.out is not None:
            root = root / target.resolve().name
        for run in runs:
            out = root if run == target else root / run.relative_to(target)
            try:
                print(export_run(run, out, parsed.format))
            except MissingExtra as error:
                raise ConfigError(str(error)) from None
        root.mkdir(parents=True, exist_ok=True)
        manifest = {"format": parsed.format, "source": str(target.resolve()), "runs": [str(r) for r in runs]}
        (root / MANIFEST).write_text(json.dumps(manifest, indent=2))
