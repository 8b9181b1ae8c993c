"""The simulator glue: highway-env scenarios as gymnasium environments for replanning agents.

This is the only part of the package that imports highway-env (lazily, through the
registered entry points).
"""

from __future__ import annotations

#: Registered environment ids and their entry points.
ENV_IDS = {
    "esovg_drive/Highway-v0": "esovg_drive.sim.envs:EsovgHighwayEnv",
    "esovg_drive/Merge-v0": "esovg_drive.sim.envs:EsovgMergeEnv",
    "esovg_drive/Roundabout-v0": "esovg_drive.sim.envs:EsovgRoundaboutEnv",
}


def register_envs() -> None:
    """Register :data:`ENV_IDS` with gymnasium (idempotent)."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
