"""Every ``fesrl ...`` command of the README and the docs works as written.

The commands are read from the fenced blocks of ``README.md`` and ``docs/*.md`` and from the README's command table.
Placeholders are filled from tiny runs this module makes (``<run dir>``: a SAC-GRU run with a checkpoint; its
``pid_gains.yaml``: a PID tuning run), emulated device ports from pseudo-terminals, literal output paths from
temporary folders. Then each command passes the CLI's own validation (``fesrl.cli.precheck`` on every job, as the
CLI runs it before anything is written), and the cheap ones run for real: ``report``, ``recover``, ``export``,
``emulate`` (for a second), ``--cfg job`` and an evaluation on a short user trajectory. A placeholder the test does
not know fails the test: a new one must be added here, so that it is tested too.
"""

from __future__ import annotations

import os
import re
import shlex
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from fesrl.cli import precheck, split_arguments, sweep_jobs

from .test_cli import fesrl

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
"""docs/results/*/report.md are reports as generated and docs/reference/ holds cited facts: neither has commands."""
TABLE_COMMAND = re.compile(r"\| `(fesrl [^`]+)` \|\s*$")
TINY = ["progress=false", "controller.train.episodes=1"]
"""One training episode with every other setting at its default: ``fesrl train resume=<run dir>`` refuses a run whose
scenario or agent settings differ from the command's, and the docs' command has none."""
TINY_TUNE = ["progress=false", "controller.tune.evaluations=3", "controller.tune.episodes_per_evaluation=1",
             "controller.tune.episode_s=4", "controller.tune.workers=1"]  # fmt: skip
HYDRA_COMMANDS = ("run", "train", "eval", "tune", "threshold")


def documented_commands() -> Iterator[tuple[str, str]]:
    """``(where, command)`` for every ``fesrl`` command line of the documents (continuation lines joined, trailing
    ``# comments`` dropped)."""
    for path in DOCUMENTS:
        in_block, pending = False, ""
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if line.startswith("```"):
                in_block, pending = not in_block, ""
                continue
            if in_block:
                text, pending = pending + line.strip(), ""
                if text.endswith("\\"):
                    pending = text[:-1] + " "
                    continue
                if text.startswith("fesrl "):
                    yield f"{path.name}:{number}", re.sub(r"\s+#.*$", "", text)
            elif path.name == "README.md" and (match := TABLE_COMMAND.search(line)):
                yield f"{path.name}:{number}", match.group(1)


COMMANDS = list(documented_commands())


@pytest.fixture(scope="module")
def places(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The tiny runs and ports the placeholders stand for."""
    root = tmp_path_factory.mktemp("documented")
    (root / "short.csv").write_text("time_s,target\n0,20\n2,40\n")
    sweep = root / "sweep"
    run_dir, tune_dir = sweep / "0_vertical_sac_gru_seed0", root / "tune"
    made = fesrl("run", *TINY, f"task.trajectory={root / 'short.csv'}", f"hydra.run.dir={run_dir}", cwd=root)
    assert made.returncode == 0, made.stderr[-2000:]
    tuned = fesrl("tune", "controller=pid", "scenario=horizontal", *TINY_TUNE, f"hydra.run.dir={tune_dir}", cwd=root)
    assert tuned.returncode == 0, tuned.stderr[-2000:]
    ptys = []
    for _ in range(3):  # the device ports `fesrl emulate` would print: real pseudo-terminals
        _controller, device = os.openpty()
        ptys.append(os.ttyname(device))
    overrides = f"stimulator.port={ptys[0]} scenario.sensor.upper_arm_port={ptys[1]} " \
                f"scenario.sensor.forearm_port={ptys[2]}"  # fmt: skip
    return {
        "<run dir>/pid_gains.yaml": str(tune_dir / "pid_gains.yaml"),
        "<run dir>": str(run_dir),
        "<sweep dir>": str(sweep),
        "<report dir>": str(root / "report"),
        "/shared/fesrl/comparison/<job dir>": str(run_dir),
        "/shared/fesrl/comparison": str(root / "slurm_sweep"),
        "<partition>": "debug",
        "<the job's overrides>": "",
        "<the overrides it printed>": overrides,
        "/dev/ttyUSB0": ptys[0], "/dev/ttyUSB1": ptys[1], "/dev/ttyUSB2": ptys[2],
        "cwd": str(root),
    }  # fmt: skip


def filled(command: str, places: dict[str, str]) -> list[str]:
    for placeholder, value in places.items():
        command = command.replace(placeholder, value)
    unknown = re.findall(r"<[^>]+>", command)
    assert not unknown, f"placeholder {unknown[0]} is not known to this test: add it to `places`"
    return shlex.split(command)[1:]


def test_the_documents_have_commands() -> None:
    where = {w.split(":")[0] for w, _ in COMMANDS}
    assert {"README.md", "sessions.md", "results.md", "clusters.md"} <= where
    assert sum(w.startswith("README.md") for w, _ in COMMANDS) >= 15  # the command table


@pytest.mark.parametrize(("where", "command"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_a_documented_command_works_as_written(
    where: str, command: str, places: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    args = filled(command, places)
    _controller, terminal = os.openpty()  # the commands are typed at a terminal: a session's go-ahead needs one
    monkeypatch.setattr(sys, "stdin", open(os.ttyname(terminal)))
    subcommand, rest = args[0], args[1:]
    cwd = Path(places["cwd"])
    if subcommand in HYDRA_COMMANDS and "--cfg" not in rest and "task.trajectory=my_targets.csv" not in rest:
        overrides, flags = split_arguments(rest)
        jobs = sweep_jobs(overrides) if {"-m", "--multirun"} & set(flags) else [overrides]
        os.chdir(cwd)  # relative paths, as from the directory the command is started in
        for job in jobs:
            precheck(subcommand, job)  # a refusal is SystemExit(2) with its one line on stderr
        return
    if subcommand == "report":  # literal output folders of the docs stand for a sweep: the tiny one
        positional = [a for a in rest if not a.startswith("-")]
        out = rest[rest.index("--out") + 1] if "--out" in rest else None
        rest = [places["<sweep dir>"] if a in positional and a != out else a for a in rest]
        rest = [str(cwd / "report_out") if a == out else a for a in rest]
    if subcommand == "emulate":
        rest = [*rest, "stimulator.emulator.duration_s=1"]
    if "task.trajectory=my_targets.csv" in rest:
        (cwd / "my_targets.csv").write_text("time_s,target\n0,20\n1,30\n")
    result = fesrl(subcommand, *rest, cwd=cwd)
    assert result.returncode == 0, f"{command}\n{result.stderr[-2000:]}"
