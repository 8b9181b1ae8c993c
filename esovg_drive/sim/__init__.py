"""The simulator glue: highway-env scenarios as gymnasium environments for replanning agents.

This is the only part of the package that imports highway-env (lazily, through the
registered entry points).
"""

from __future__ import annotations

#: Registered environment ids and their entry points: highway, merge and roundabout
#: (``esovg_drive.sim.envs``).
ENV_IDS = {
    "esovg_drive/Highway-v0": "esovg_drive.sim.envs:EsovgHighwayEnv",
    "esovg_drive/Merge-v0": "esovg_drive.sim.envs:EsovgMergeEnv",
    "esovg_drive/Roundabout-v0": "esovg_drive.sim.envs:EsovgRoundaboutEnv",
}

#: The other registered scenarios (``esovg_drive.sim.scenarios``), and their entry points.
SCENARIO_IDS = {
    "esovg_drive/Intersection-v0": "esovg_drive.sim.scenarios:EsovgIntersectionEnv",
    "esovg_drive/Exit-v0": "esovg_drive.sim.scenarios:EsovgExitEnv",
    "esovg_drive/Racetrack-v0": "esovg_drive.sim.scenarios:EsovgRacetrackEnv",
    "esovg_drive/TwoWay-v0": "esovg_drive.sim.scenarios:EsovgTwoWayEnv",
    "esovg_drive/UTurn-v0": "esovg_drive.sim.scenarios:EsovgUTurnEnv",
}

#: The cluttered road of static obstacles (``esovg_drive.sim.obstacles``).
CLUTTER_IDS = {
    "esovg_drive/Obstacles-v0": "esovg_drive.sim.obstacles:EsovgObstaclesEnv",
}

#: Every registered id.
ALL_ENV_IDS = {**ENV_IDS, **SCENARIO_IDS, **CLUTTER_IDS}


def register_envs() -> None:
    """Register :data:`ALL_ENV_IDS` with gymnasium (idempotent)."""
    import gymnasium

    for env_id, entry_point in ALL_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
