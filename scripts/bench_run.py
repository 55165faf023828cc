"""Benchmark ``fesrl run`` (the main job): this checkout's wall time against a git revision's, in one run.

Both jobs start together, each pinned to its own core (this machine is shared and its speed drifts from day to
day, so seconds measured on different days do not compare; a ratio measured side by side does). The reference
revision is exported with ``git archive`` into a temporary directory and imported from there (``PYTHONPATH``), so the
installed package is not touched; each job checks that it imported ``fesrl`` from its own tree.

    python scripts/bench_run.py --against d3df695 [--out bench_run.json] [override ...]

Overrides go to both jobs (default ``seed=0 progress=false``: the README's main job). Prints a table (revision,
wall s, ratio to the reference, whether the two runs' evaluation metrics agree) and writes ``{"runs": {...},
"ratio": x}``. Target (issue 24): no slower than the revision the issue was filed at, i.e. ratio <= 1 + ``--tolerance``
(default 0.02; ``--against HEAD`` measures how far two side-by-side runs of the same code differ here).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OVERRIDES = ("seed=0", "progress=false")

_CHILD = """
import sys
from pathlib import Path
import fesrl
root = Path(sys.argv[1]).resolve()
if not Path(fesrl.__file__).resolve().is_relative_to(root):
    sys.exit(f"fesrl imported from {fesrl.__file__}, not from {root}")
from fesrl.cli import main
sys.argv = ["fesrl", "run", *sys.argv[2:]]
main()
"""


def export_revision(revision: str, into: Path) -> str:
    """Extract ``revision``'s tree into ``into``; returns its full commit hash. Exits with one line if git cannot."""
    resolved = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", f"{revision}^{{commit}}"],
                              capture_output=True, text=True)  # fmt: skip
    if resolved.returncode != 0:
        sys.exit(f"bench_run: --against {revision!r} is not a commit of {REPO}")
    commit = resolved.stdout.strip()
    archive = into.with_suffix(".tar")
    subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", "-o", str(archive), commit], check=True)
    with tarfile.open(archive) as tar:
        if hasattr(tarfile, "data_filter"):  # Python >= 3.11.4: refuse links and paths outside ``into``
            tar.extractall(into, filter="data")
        else:
            tar.extractall(into)  # git's own archive of this repository
    archive.unlink()
    return commit


def start_job(tree: Path, run_dir: Path, overrides: list[str], cpu: int | None, log: Path) -> subprocess.Popen:
    """``fesrl run`` from ``tree``'s sources, pinned to ``cpu`` (None: not pinned), output to ``log``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    with log.open("w") as out:
        return subprocess.Popen([sys.executable, "-c", _CHILD, str(tree), *overrides, f"hydra.run.dir={run_dir}"],
                                cwd=tree, env=env, stdout=out, stderr=subprocess.STDOUT, preexec_fn=pin)  # fmt: skip


TABLE_METRICS = ("rmse", "max_overshoot", "stimulation_total_variation")
"""The README results table's columns, kept per controller and test (with ``final_force_percent``)."""


def eval_metrics(metrics: dict) -> dict[str, dict[str, object]]:
    """``{"<controller>/<trajectory>": {metric: value}}`` from a run's ``metrics.json`` record: the controller's
    evaluation and the baseline PID's, the README table's columns."""
    sources = {metrics["controller"]: metrics.get("eval") or {}, "baseline_pid": metrics.get("baseline_pid") or {}}
    return {f"{who}/{name}": {k: m[k] for k in (*TABLE_METRICS, "final_force_percent") if k in m}
            for who, tests in sources.items() for name, m in tests.items()}  # fmt: skip


def finish(jobs: dict[str, tuple[subprocess.Popen, float, Path, Path]]) -> dict[str, dict]:
    """Wait for every job, timing each to its own exit (polled every 10 ms); their wall seconds and evaluation
    metrics. Exits with a failed job's last log line."""
    ended: dict[str, float] = {}
    while len(ended) < len(jobs):
        for name, (job, _, _, _) in jobs.items():
            if name not in ended and job.poll() is not None:
                ended[name] = time.perf_counter()
        time.sleep(0.01)
    results = {}
    for name, (job, start, run_dir, log) in jobs.items():
        if job.returncode != 0:
            tail = log.read_text().strip().splitlines()[-1:] or ["(no output)"]
            sys.exit(f"bench_run: the {name} job exited {job.returncode}: {tail[0]}")
        record = json.loads((run_dir / "metrics.json").read_text())
        results[name] = {"wall_s": ended[name] - start, "run_wall_s": record.get("wall_s"),
                         "metrics": eval_metrics(record)}  # fmt: skip
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", required=True, help="the reference git revision (commit, tag, branch)")
    parser.add_argument("--out", type=Path, default=Path("bench_run.json"))
    parser.add_argument("--tolerance", type=float, default=0.02, help="ratio above 1 still counted as no slower")
    parser.add_argument("overrides", nargs="*", help=f"overrides for both jobs (default: {DEFAULT_OVERRIDES})")
    args = parser.parse_args(argv)
    overrides = args.overrides or list(DEFAULT_OVERRIDES)
    cpus = sorted(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="bench_run_") as tmp:
        work = Path(tmp)
        reference = export_revision(args.against, work / "reference")
        trees = {"this checkout": REPO, f"{args.against} ({reference[:7]})": work / "reference"}
        parallel = len(cpus) >= 2
        started: dict[str, tuple[subprocess.Popen, float, Path, Path]] = {}
        results = {}
        for i, (name, tree) in enumerate(trees.items()):
            run_dir, log = work / f"run{i}", work / f"run{i}.log"
            started[name] = (start_job(tree, run_dir, overrides, cpus[i] if parallel else None, log),
                             time.perf_counter(), run_dir, log)  # fmt: skip
            if not parallel:  # one core: one after the other (the ratio then also carries the drift between them)
                results.update(finish({name: started.pop(name)}))
        results.update(finish(started))
    this, ref = results["this checkout"], results[next(n for n in results if n != "this checkout")]
    ratio = this["wall_s"] / ref["wall_s"]
    same = this["metrics"] == ref["metrics"]
    print(f"{'revision':<24} {'wall s':>8} {'ratio':>7}")
    for name, row in results.items():
        print(f"{name:<24} {row['wall_s']:>8.1f} {row['wall_s'] / ref['wall_s']:>7.3f}")
    print(f"evaluation metrics {'identical' if same else 'differ'} between the two; "
          f"{'side by side, one core each' if parallel else 'one after the other (one core)'}; "
          f"target ratio <= {1 + args.tolerance:g}: {'met' if ratio <= 1 + args.tolerance else 'missed'}")  # fmt: skip
    args.out.write_text(json.dumps({"against": args.against, "reference_commit": reference, "overrides": overrides,
                                    "parallel": parallel, "runs": results, "ratio": ratio, "tolerance": args.tolerance,
                                    "metrics_identical": same}, indent=2) + "\n")  # fmt: skip
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
