"""scripts/population_eval.py's job list: the oracle's and the across-persons sessions' overrides, and ``--only``
refusing an unknown job or one whose session is left out (the jobs themselves run in
tests/system/test_population_eval.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.scripts import SCRIPTS, load_script

SCRIPT = SCRIPTS / "population_eval.py"


def test_the_oracle_trains_on_the_person_itself_and_the_long_sessions_come_first(tmp_path: Path) -> None:
    script = load_script("population_eval")
    extra = ["controller.tune.evaluations=4", "controller.target_lead_s=0.3"]
    jobs = script.jobs_for("1003", tmp_path, across=True, extra=extra, oracle=True)
    by_name = {j.name: j for j in jobs}
    assert [j.name for j in jobs][:2] == ["sac_gru_across", "sac_gru_oracle"]
    oracle = by_name["sac_gru_oracle"].args
    assert "controller.train.person=self" in oracle and "person.seed=1003" in oracle
    assert "controller.tune.evaluations=4" not in oracle  # a PID-only override stays with the PID's jobs
    assert "controller.tune.evaluations=4" in by_name["pid_fit"].args
    assert "controller.target_lead_s=0.3" in by_name["pid_fit"].args and "controller.target_lead_s=0.3" not in oracle
    assert by_name["sac_gru_across_pretrained"].after == "sac_gru_across"
    kept = script.keep_only(jobs, ["sac_gru_oracle", "pid_fit"])
    assert [j.name for j in kept] == ["sac_gru_oracle", "pid_fit"]


def test_only_refuses_an_unknown_job_and_an_evaluation_without_its_session(tmp_path: Path) -> None:
    for only, message in (("sac_gru,nope", "--only nope: no such job"),
                          ("sac_gru_pretrained", "keeps sac_gru_pretrained without the session")):  # fmt: skip
        proc = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path / "out"), "--persons", "1000",
                               "--only", only], capture_output=True, text=True, timeout=120)  # fmt: skip
        assert proc.returncode != 0 and message in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # refused before anything ran
