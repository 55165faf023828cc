"""Gymnasium environments; importing this package registers ``fesrl/ArmVertical-v0`` and friends."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_IDS = {
    "vertical": "fesrl/ArmVertical-v0",
    "horizontal": "fesrl/ArmHorizontal-v0",
    "cycling": "fesrl/Cycling-v0",
}
"""Registered id of each simulated scenario."""

for _scenario, _env_id in ENV_IDS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point="fesrl.envs.scenarios:make_env", kwargs={"scenario": _scenario})
