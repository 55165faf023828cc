"""While a stimulator's stop is unproven (``fesrl.stim.unconfirmed``), every way a CLI job ends gives the emergency
line and exit code 3, never "stimulation stopped" (review finding 2)."""

from __future__ import annotations

import pytest

from fesrl import cli
from fesrl.stim import unconfirmed
from fesrl.stim.errors import EMERGENCY_SWITCH
from fesrl.termination import EXIT_STOP_UNCONFIRMED, EXIT_TERMINATED, Terminated

MESSAGE = f"RehaStim1 on /dev/pts/9: no ack to the stop; stimulation may still be on: {EMERGENCY_SWITCH}"


@pytest.mark.parametrize("ending", [Terminated(), KeyboardInterrupt(), RuntimeError("cleanup\nfailed"),
                                    SystemExit(EXIT_TERMINATED), SystemExit(130), None])  # fmt: skip
def test_any_ending_of_a_job_with_an_unproven_stop_exits_3(ending, capsys):
    unconfirmed.mark("/dev/pts/9", MESSAGE)
    with pytest.raises(SystemExit) as caught, cli.unproven_stop_decides():
        if ending is not None:
            raise ending
    err = capsys.readouterr().err
    assert caught.value.code == EXIT_STOP_UNCONFIRMED and err.strip().endswith(EMERGENCY_SWITCH)
    assert "stopped" not in err and err.count("\n") == 1


def test_sigterm_never_says_stopped_while_a_stop_is_unproven(capsys):
    with pytest.raises(SystemExit) as caught:
        cli.terminated()
    assert caught.value.code == EXIT_TERMINATED and "stimulation stopped" in capsys.readouterr().err
    unconfirmed.mark("/dev/pts/9", MESSAGE)
    with pytest.raises(SystemExit) as caught:
        cli.terminated()
    err = capsys.readouterr().err
    assert caught.value.code == EXIT_STOP_UNCONFIRMED and "stopped" not in err and EMERGENCY_SWITCH in err


def test_an_acknowledged_stop_on_the_same_port_clears_it():
    unconfirmed.mark("/dev/pts/9", MESSAGE)
    unconfirmed.clear("/dev/pts/8")
    assert unconfirmed.message() == MESSAGE
    unconfirmed.clear("/dev/pts/9")
    assert unconfirmed.message() is None
    with cli.unproven_stop_decides():  # nothing unproven: the job's own ending stands
        pass
