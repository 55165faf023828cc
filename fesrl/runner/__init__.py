"""The runner: what every command, simulated or on a person, is made of.

- ``build``: the env and the controller a composed config describes.
- ``episodes``: one episode with every step logged to MCAP.
- ``evaluation``: the test trajectories, their metrics, figures and the results table.
- ``training``: the SAC training loop and its log.
- ``tuning``: CMA-ES over the PID gains, with the best gains' episodes logged.
- ``checks``: every check that runs before anything is written.

The run record (``metrics.json``) is ``fesrl.logging.run_record``: the runner writes it,
``fesrl.eval.run_collection`` reads it.

The commands on top (``fesrl.experiment`` for the simulated scenarios, ``fesrl.real_session`` for ``scenario=real``)
import from here; nothing here imports them.
"""
