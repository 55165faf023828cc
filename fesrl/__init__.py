"""fesrl: learning to control Functional Electrical Stimulation, in simulation and on a person."""

from __future__ import annotations

import fesrl.envs  # noqa: F401  (registers the gymnasium environments)

__version__ = "0.1.0"
