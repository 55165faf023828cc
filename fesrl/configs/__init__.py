"""fesrl's Hydra configs (package data, searched as ``pkg://fesrl.configs``).

``hydra/launcher/{joblib,submitit_local,submitit_slurm}.yaml`` share their names with the launcher plugins' own
configs on purpose (``hydra/launcher=joblib`` picks fesrl's defaults). Hydra 1.3 then validates each against the
plugin's schema and warns that this matching is deprecated; the files are self-contained (``_target_`` and every
field), so they work with or without it. Importing this package (Hydra does, in every process that reads these
configs: the CLI, joblib workers, submitit jobs) silences that one warning for those files only.
"""

from __future__ import annotations

import warnings

warnings.filterwarnings(
    "ignore",
    message=r"\s*'hydra/launcher/(joblib|submitit_local|submitit_slurm)' is validated against ConfigStore schema",
    category=UserWarning,
)

from fesrl.config_schema import register  # noqa: E402  (after the filter: Hydra may warn while storing)

register()
