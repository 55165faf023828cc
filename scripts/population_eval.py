"""Sim-to-real over the 10 held-out simulated persons: every session and evaluation, then ``fesrl report``.

For each person (``person=nominal`` as the reference, then ``person=population person.seed=K`` for the held-out
seeds ``fesrl.plants.population.HELD_OUT_SEEDS``), runs the ``scenario=real`` recipe against the simulated person
(``stimulator=sim``) with default settings:

- ``sac_gru``: a SAC-GRU session (staircase, identification, pre-training on the fitted model alone,
  ``controller.train.person=null``, fine-tuning on the person, the vertical tests);
- ``sac_gru_pretrained``: the tests with that session's pre-trained weights (no fine-tuning);
- ``pid_fit``: a PID session (the same identification, the PID tuned by CMA-ES on the fitted model, the tests);
- ``pid_shipped``: the tests with the shipped PID;
- ``sac_gru_across`` and ``sac_gru_across_pretrained`` (``--across``): the same as the first two, pre-trained
  across persons (``controller.train.person=population``, each pre-training episode on a freshly drawn person:
  the default of ``scenario=real``);
- ``sac_gru_oracle`` (``--oracle``): a SAC-GRU session pre-trained on the simulated person itself
  (``controller.train.person=self``), same budget and device model: what sim-to-real could reach at best.

``--only`` keeps some of these jobs (by name; a kept job's dependency must be kept too). The hardware's default
device model (RehaStim 1, ``charge``, the person's 10-40 mA at 300 us, slew 2 /s) is the simulated stimulator's
default with ``scenario=real`` but for the slew, so the issue-24 evaluation adds ``stimulator.max_slew_per_s=2.0``.

Run directories go to ``<out>/<person>/<job>`` (a finished one is kept, so running the script again continues; an
unfinished one is started again), each job's output to ``<job>.log`` beside it, and the jobs with their wall times
to ``<out>/population_eval.json``. Then ``fesrl report <out> --out <out>/report`` writes the comparison.

    python scripts/population_eval.py --out outputs/population --jobs 2 --across
    python scripts/population_eval.py --out outputs/population_device --across --oracle \
        --only sac_gru_across,pid_fit,pid_shipped,sac_gru_across_pretrained,sac_gru_oracle \
        --persons 1000,1001,1002,1003,1004,1005,1006,1007,1008,1009 stimulator.max_slew_per_s=2.0
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from fesrl.plants.population import HELD_OUT_SEEDS

SAC_ONLY = ("controller.train.", "controller.agent.")
PID_ONLY = ("controller.tune.", "controller.gains", "controller.derivative_filter_s", "controller.shipped_gains",
            "controller.target_lead_s")
"""Extra overrides of one controller's settings, passed to that controller's jobs only."""


@dataclass
class Job:
    """One ``fesrl`` command of the evaluation."""

    person: str
    name: str
    args: list[str]
    after: str | None = None
    """The job (same person) whose run directory this one reads (its checkpoint)."""
    wall_s: float | None = None
    returncode: int | None = None
    process: subprocess.Popen[bytes] | None = field(default=None, repr=False)
    started_s: float = 0.0

    def run_dir(self, out: Path) -> Path:
        return out / self.person / self.name


def fesrl_executable() -> str:
    """The ``fesrl`` entry point of this interpreter's environment."""
    beside = Path(sys.executable).parent / "fesrl"
    found = str(beside) if beside.exists() else shutil.which("fesrl")
    if found is None:
        raise SystemExit("population_eval: no `fesrl` command; install the project (pip install -e .)")
    return found


def person_overrides(person: str) -> list[str]:
    return ["person=nominal"] if person == "nominal" else ["person=population", f"person.seed={person}"]


def jobs_for(person: str, out: Path, across: bool, extra: list[str], oracle: bool = False) -> list[Job]:
    """The jobs of one person, in an order that respects their dependencies (the SAC sessions trained other than
    by the recipe first, when asked for: they are the longest)."""
    base = ["scenario=real", "stimulator=sim", *person_overrides(person)]
    sac = [o for o in extra if not o.startswith(PID_ONLY)]
    pid = [o for o in extra if not o.startswith(SAC_ONLY)]
    label = "nominal" if person == "nominal" else f"population-{person}"

    def pretrained(of: str) -> str:
        return str(out / label / of / "checkpoints" / "pretrained.pt")

    jobs: list[Job] = []
    if across:
        across_args = ["controller=sac_gru", "controller.train.person=population", *sac]
        jobs.append(Job(label, "sac_gru_across", ["run", *base, *across_args]))
    if oracle:
        jobs.append(Job(label, "sac_gru_oracle", ["run", *base, "controller=sac_gru", "controller.train.person=self",
                                                   *sac]))  # fmt: skip
    fitted = ["controller=sac_gru", "controller.train.person=null", *sac]  # not the default: the fitted model alone
    jobs += [
        Job(label, "sac_gru", ["run", *base, *fitted]),
        Job(label, "pid_fit", ["run", *base, "controller=pid", *pid]),
        Job(label, "pid_shipped", ["eval", *base, "controller=pid", *pid]),
        Job(label, "sac_gru_pretrained",
            ["eval", *base, *fitted, f"controller.checkpoint={pretrained('sac_gru')}"],
            after="sac_gru"),
    ]  # fmt: skip
    if across:
        jobs.append(Job(label, "sac_gru_across_pretrained",
                        ["eval", *base, *across_args, f"controller.checkpoint={pretrained('sac_gru_across')}"],
                        after="sac_gru_across"))  # fmt: skip
    return jobs


def keep_only(jobs: list[Job], names: list[str]) -> list[Job]:
    """The jobs named in ``names``; SystemExit naming an unknown name or a kept job whose dependency is not kept."""
    known = {j.name for j in jobs}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SystemExit(f"population_eval: --only {','.join(unknown)}: no such job (jobs: {', '.join(sorted(known))})")
    kept = [j for j in jobs if j.name in names]
    orphans = sorted({j.name for j in kept if j.after is not None and j.after not in names})
    if orphans:
        raise SystemExit(f"population_eval: --only keeps {', '.join(orphans)} without the session it evaluates")
    return kept


def finished(run_dir: Path) -> bool:
    """Whether the run directory holds an evaluated run."""
    try:
        return bool(json.loads((run_dir / "metrics.json").read_text()).get("eval"))
    except (OSError, ValueError, AttributeError):
        return False


def run_all(jobs: list[Job], out: Path, parallel: int) -> None:
    """Run the jobs, ``parallel`` at a time, each after the job it depends on; say each one's end."""
    executable = fesrl_executable()
    pending = [j for j in jobs if not finished(j.run_dir(out))]
    done = {(j.person, j.name) for j in jobs if j not in pending}
    failed: set[tuple[str, str]] = set()
    running: list[Job] = []
    print(f"{len(pending)} of {len(jobs)} jobs to run ({len(done)} finished before), {parallel} at a time", flush=True)
    while pending or running:
        for job in list(running):
            if job.process is not None and job.process.poll() is not None:
                running.remove(job)
                job.returncode, job.wall_s = job.process.returncode, time.monotonic() - job.started_s
                (done if job.returncode == 0 else failed).add((job.person, job.name))
                state = "done" if job.returncode == 0 else f"FAILED (exit {job.returncode}, see its log)"
                print(f"{job.person}/{job.name}: {state} in {job.wall_s:.0f} s", flush=True)
        for job in list(pending):
            if len(running) >= parallel:
                break
            if job.after is not None and (job.person, job.after) in failed:
                pending.remove(job)
                failed.add((job.person, job.name))
                print(f"{job.person}/{job.name}: skipped ({job.after} failed)", flush=True)
                continue
            if job.after is not None and (job.person, job.after) not in done:
                continue
            pending.remove(job)
            run_dir = job.run_dir(out)
            shutil.rmtree(run_dir, ignore_errors=True)  # an unfinished run starts again
            run_dir.parent.mkdir(parents=True, exist_ok=True)
            command = [executable, *job.args, f"hydra.run.dir={run_dir.resolve()}"]
            log = open(run_dir.parent / f"{job.name}.log", "wb")  # the child keeps its own handle
            log.write((" ".join(command) + "\n").encode())
            log.flush()
            job.started_s = time.monotonic()
            job.process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
            log.close()
            running.append(job)
        time.sleep(0.5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/population"), help="output folder")
    parser.add_argument("--jobs", type=int, default=2, help="jobs at a time (default 2)")
    parser.add_argument("--persons", default=None,
                        help="comma-separated: nominal and/or population seeds (default: nominal and the held-out "
                             f"seeds {HELD_OUT_SEEDS[0]}-{HELD_OUT_SEEDS[-1]})")  # fmt: skip
    parser.add_argument("--across", action="store_true", help="also train across persons")
    parser.add_argument("--oracle", action="store_true", help="also train on the person itself (the oracle)")
    parser.add_argument("--only", default=None, help="comma-separated job names to run (default: all)")
    parser.add_argument("--no-report", action="store_true", help="skip `fesrl report`")
    parser.add_argument(
        "overrides",
        nargs="*",
        help="extra Hydra overrides for every job (e.g. a smaller budget; "
        "controller.train/agent.* go to the SAC jobs only, controller.tune.* to the PID's)",
    )
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs {args.jobs} must be >= 1")
    persons = ["nominal", *map(str, HELD_OUT_SEEDS)] if args.persons is None else args.persons.split(",")
    bad = [p for p in persons if p != "nominal" and not p.isdigit()]
    if bad:
        parser.error(f"--persons: {', '.join(bad)} is neither nominal nor a population seed")
    jobs = [job for person in persons for job in jobs_for(person, args.out, args.across, args.overrides, args.oracle)]
    if args.only is not None:
        jobs = keep_only(jobs, args.only.split(","))
    started = time.monotonic()
    run_all(jobs, args.out, args.jobs)
    summary = {
        "command": " ".join([Path(sys.argv[0]).as_posix(), *(argv if argv is not None else sys.argv[1:])]),
        "wall_s": time.monotonic() - started,
        "jobs": [
            {"person": j.person, "job": j.name, "args": j.args, "returncode": j.returncode, "wall_s": j.wall_s}
            for j in jobs
        ],
    }
    (args.out / "population_eval.json").write_text(json.dumps(summary, indent=2) + "\n")
    failures = [f"{j.person}/{j.name}" for j in jobs if j.returncode not in (None, 0)]
    if not args.no_report:
        report = [fesrl_executable(), "report", str(args.out), "--out", str(args.out / "report")]
        print(" ".join(report), flush=True)
        subprocess.run(report, check=False)
    if failures:
        print(f"population_eval: {len(failures)} job(s) failed: {', '.join(failures)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
