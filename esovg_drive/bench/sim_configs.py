"""What ``bench sim`` runs: its settings and the configurations they expand to.

:class:`SimSettings` are the env variants, planners, horizons and seeds of a sweep;
:func:`configurations` expands them into one :class:`SimConfig` per env variant, planner and
horizon (the ``highway`` preset at each traffic density, the ``obstacles`` preset at each
obstacle count with its clutter moved close to the start, the other env presets at their
defaults, ESOVG at each opening angle and the full visibility graph). Re-exported by
:mod:`esovg_drive.bench.sim`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any, Literal, NamedTuple

from esovg_drive.presets import (
    AgentPreset,
    EnvPreset,
    PresetError,
    load_agent_preset,
    load_env_preset,
)

FULL_VEHICLES = (10, 25, 50, 100, 150)
QUICK_VEHICLES = (10, 50, 150)
FULL_OBSTACLES = (50, 100, 200, 400)
QUICK_OBSTACLES = (100, 400)
FULL_ENVS = (
    "merge", "roundabout", "highway-dense", "intersection", "exit", "racetrack", "two-way",
    "u-turn",
)  # fmt: skip
FULL_RHOS = (20.0, 30.0, 40.0)
QUICK_RHOS = (20.0,)
FULL_HORIZONS = (60.0, 120.0)
QUICK_HORIZONS = (60.0,)
"""One horizon in ``--quick``: every scenario preset runs there, and a second horizon would
about double its two to three minutes on a 2-core VM."""
FULL_SEEDS = 3
QUICK_SEEDS = 1
FULL_MAX_STEPS = 150
QUICK_MAX_STEPS = 30
CLUTTER_START_M = 30.0
"""[m] ``obstacles_start_m`` of the obstacle-count variants: the clutter starts this far ahead
of the ego, inside the plan's reach (the 60 m target horizon plus the agent's 30 m window
margin) from the first step. The preset's 100 m run-up suits a 120 s drive, not a benchmark
episode of 30-150 steps (2-10 s at 15 Hz, the ego starting at 15 m/s): a 30-step episode would
end on the clear run-up and a 150-step one spend many of its steps there, where the free
straight segment decides the steps and no graph is built among the obstacles."""


@dataclass(frozen=True)
class SimSettings:
    """What ``bench sim`` runs: env variants x planners x horizons, on the same seeds.

    ``vehicles`` are ``vehicles_count`` values of the ``density_env`` preset; ``obstacles``
    are ``obstacles_count`` values of the ``clutter_env`` preset, its clutter starting
    ``clutter_start_m`` ahead of the ego (see :data:`CLUTTER_START_M`); ``envs`` are further
    env presets run at their defaults. Episodes use seeds ``first_seed`` to
    ``first_seed + n_seeds - 1`` and stop after ``max_steps`` steps (or at their own end).
    ESOVG runs at each of ``rhos_deg`` (initial opening angles); ``vg`` adds the full
    visibility graph, the baseline that the trajectory check compares ESOVG with, to within
    ``position_tol_m`` metres per step.
    """

    vehicles: tuple[int, ...] = FULL_VEHICLES
    envs: tuple[str, ...] = FULL_ENVS
    density_env: str = "highway"
    obstacles: tuple[int, ...] = FULL_OBSTACLES
    clutter_env: str = "obstacles"
    clutter_start_m: float = CLUTTER_START_M
    """[m] ``obstacles_start_m`` of the ``obstacles`` variants (:data:`CLUTTER_START_M`)."""
    rhos_deg: tuple[float, ...] = FULL_RHOS
    vg: bool = True
    horizons_m: tuple[float, ...] = FULL_HORIZONS
    n_seeds: int = FULL_SEEDS
    first_seed: int = 0
    max_steps: int = FULL_MAX_STEPS
    esovg_agent: str = "esovg"
    vg_agent: str = "vg"
    position_tol_m: float = 1e-6
    workers: int = 1
    """Episodes run at once by :func:`esovg_drive.runner.run`; 1 for honest latencies."""

    def __post_init__(self) -> None:
        for name in ("vehicles", "obstacles", "envs", "rhos_deg", "horizons_m"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, Iterable):
                raise ValueError(f"{name}: expected a sequence, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        if any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in self.vehicles):
            raise ValueError(f"vehicles: need positive vehicle counts, got {self.vehicles}")
        if len(set(self.vehicles)) != len(self.vehicles):
            raise ValueError(f"vehicles: counts repeat, got {self.vehicles}")
        if any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in self.obstacles):
            raise ValueError(f"obstacles: need positive obstacle counts, got {self.obstacles}")
        if len(set(self.obstacles)) != len(self.obstacles):
            raise ValueError(f"obstacles: counts repeat, got {self.obstacles}")
        if not self.vehicles and not self.obstacles and not self.envs:
            raise ValueError(
                "vehicles: no env variant to run (vehicles, obstacles and envs are all empty)"
            )
        if len(set(self.envs)) != len(self.envs):
            raise ValueError(f"envs: names repeat, got {self.envs}")
        if not _is_number(self.clutter_start_m) or not self.clutter_start_m >= 0:
            raise ValueError(f"clutter_start_m: must be >= 0, got {self.clutter_start_m!r}")
        checked = [("density_env", self.density_env)] if self.vehicles else []
        checked += [("clutter_env", self.clutter_env)] if self.obstacles else []
        for field_name, env_name in [*checked, *(("envs", e) for e in self.envs)]:
            try:
                load_env_preset(env_name)
            except PresetError as exc:
                raise ValueError(f"{field_name}: {exc}") from None
        if not all(_is_number(r) and 0.0 < r < 90.0 for r in self.rhos_deg):
            raise ValueError(f"rhos_deg: opening angles must lie in (0, 90), got {self.rhos_deg}")
        if len(set(self.rhos_deg)) != len(self.rhos_deg):
            raise ValueError(f"rhos_deg: angles repeat, got {self.rhos_deg}")
        if not isinstance(self.vg, bool):
            raise ValueError(f"vg: expected True or False, got {self.vg!r}")
        if not self.rhos_deg and not self.vg:
            raise ValueError("rhos_deg: no planner to run (no opening angle and vg is False)")
        if not self.horizons_m or not all(_is_number(h) and h > 0 for h in self.horizons_m):
            raise ValueError(f"horizons_m: need positive distances, got {self.horizons_m}")
        if len(set(self.horizons_m)) != len(self.horizons_m):
            raise ValueError(f"horizons_m: distances repeat, got {self.horizons_m}")
        for name in ("n_seeds", "max_steps", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
        if isinstance(self.first_seed, bool) or not isinstance(self.first_seed, int):
            raise ValueError(f"first_seed: expected an integer, got {self.first_seed!r}")
        if not _is_number(self.position_tol_m) or not self.position_tol_m >= 0:
            raise ValueError(f"position_tol_m: must be >= 0, got {self.position_tol_m!r}")
        for name in ("esovg_agent", "vg_agent"):
            try:
                load_agent_preset(getattr(self, name))
            except PresetError as exc:
                raise ValueError(f"{name}: {exc}") from None

    @classmethod
    def quick(cls, **overrides: Any) -> SimSettings:
        """The small sweep of ``bench sim --quick``: every scenario preset once (``envs`` at
        their defaults, three densities, two obstacle counts), ESOVG at one angle and VG, one
        horizon, one seed, 30 steps (a few minutes on one core)."""
        base: dict[str, Any] = {
            "vehicles": QUICK_VEHICLES,
            "obstacles": QUICK_OBSTACLES,
            "rhos_deg": QUICK_RHOS,
            "horizons_m": QUICK_HORIZONS,
            "n_seeds": QUICK_SEEDS,
            "max_steps": QUICK_MAX_STEPS,
        }
        return cls(**{**base, **overrides})

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(range(self.first_seed, self.first_seed + self.n_seeds))

    def run_kwargs(self) -> dict[str, Any]:
        """Keyword arguments passed on to :func:`esovg_drive.runner.run` beyond its defaults."""
        return {"workers": self.workers} if self.workers != 1 else {}


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x)


# ---------------------------------------------------------------------------------------------
# The configurations.


@dataclass(frozen=True)
class SimConfig:
    """One configuration: an env variant, a planner and a horizon."""

    name: str
    """Folder name under ``runs/``, e.g. ``"highway-v50--esovg-r20--h60"``."""
    env: EnvPreset
    agent: AgentPreset
    env_name: str
    """The env variant, e.g. ``"highway-v50"`` or ``"merge"``."""
    env_preset: str
    """The preset file it was derived from (its stem), e.g. ``"highway"``."""
    vehicles: int | None
    """``vehicles_count`` of the env's config, if it sets one."""
    planner: str
    """``"esovg-r20"`` or ``"vg"``."""
    horizon_m: float
    is_density: bool = False
    """Whether this is a traffic-density variant of ``SimSettings.density_env``."""
    obstacles: int | None = None
    """``obstacles_count`` of the env's config, if it sets one."""
    is_clutter: bool = False
    """Whether this is an obstacle-count variant of ``SimSettings.clutter_env``."""

    @property
    def method(self) -> str:
        return self.agent.settings.planning.method

    @property
    def rho_deg(self) -> float | None:
        return self.agent.settings.planning.rho_deg if self.method != "vg" else None

    @property
    def pair_key(self) -> tuple[str, float]:
        """Configurations with the same key drive the same seeds in the same world."""
        return (self.env_name, self.horizon_m)


VariantKind = Literal["density", "clutter", "preset"]


class EnvVariant(NamedTuple):
    """One env variant of a sweep: the preset to run and what it varies."""

    name: str
    """E.g. ``"highway-v50"``, ``"obstacles-o100"`` or ``"merge"``."""
    env: EnvPreset
    vehicles: int | None
    """``vehicles_count`` of its config, if it sets one."""
    obstacles: int | None
    """``obstacles_count`` of its config, if it sets one."""
    kind: VariantKind
    """``"density"`` (a ``vehicles`` value), ``"clutter"`` (an ``obstacles`` value) or
    ``"preset"`` (an ``envs`` preset at its defaults)."""


def _config_int(preset: EnvPreset, key: str) -> int | None:
    value = preset.config.get(key)
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def env_variants(settings: SimSettings) -> list[EnvVariant]:
    """Every env variant: the densities, then the obstacle counts, then the other presets.

    A clutter variant ``<clutter_env>-o<n>`` is the preset with ``obstacles_count = n`` and
    ``obstacles_start_m = settings.clutter_start_m`` (m), the rest of its config kept.
    """
    out: list[EnvVariant] = []
    if settings.vehicles:
        base = load_env_preset(settings.density_env)
        for n in settings.vehicles:
            name = f"{base.name}-v{n}"
            config = {**base.config_dict(), "vehicles_count": n}
            env = replace(base, name=name, config=config)
            out.append(EnvVariant(name, env, n, _config_int(env, "obstacles_count"), "density"))
    if settings.obstacles:
        base = load_env_preset(settings.clutter_env)
        start = float(settings.clutter_start_m)
        for n in settings.obstacles:
            name = f"{base.name}-o{n}"
            config = {**base.config_dict(), "obstacles_count": n, "obstacles_start_m": start}
            description = f"The {base.name} preset with {n} obstacles from {start:g} m ahead"
            env = replace(base, name=name, config=config, description=description)
            out.append(EnvVariant(name, env, _config_int(env, "vehicles_count"), n, "clutter"))
    for env_name in settings.envs:
        preset = load_env_preset(env_name)
        out.append(
            EnvVariant(
                preset.name,
                preset,
                _config_int(preset, "vehicles_count"),
                _config_int(preset, "obstacles_count"),
                "preset",
            )
        )
    return out


def _fmt_num(x: float) -> str:
    return f"{x:g}"


def configurations(settings: SimSettings) -> list[SimConfig]:
    """Every configuration, grouped so that ESOVG and VG of one world run back to back."""
    esovg = load_agent_preset(settings.esovg_agent)
    vg = load_agent_preset(settings.vg_agent)
    planners: list[tuple[str, AgentPreset, dict[str, Any]]] = [
        (f"esovg-r{_fmt_num(r)}", esovg, {"method": "esovg", "rho_deg": float(r)})
        for r in settings.rhos_deg
    ]
    if settings.vg:
        planners.append(("vg", vg, {"method": "vg"}))
    configs = []
    for env_name, env, vehicles, obstacles, kind in env_variants(settings):
        for h in settings.horizons_m:
            for label, base, changes in planners:
                stages = base.settings
                targets = replace(
                    stages.targets,
                    horizon_m=float(h),
                    min_horizon_m=min(stages.targets.min_horizon_m, float(h)),
                )
                planning = replace(stages.planning, **changes)
                agent_name = f"{label}-h{_fmt_num(h)}"
                agent = replace(
                    base,
                    name=agent_name,
                    settings=replace(stages, targets=targets, planning=planning),
                )
                configs.append(
                    SimConfig(
                        name=f"{env_name}--{label}--h{_fmt_num(h)}",
                        env=env,
                        agent=agent,
                        env_name=env_name,
                        env_preset=env.path.stem,
                        vehicles=vehicles,
                        is_density=kind == "density",
                        obstacles=obstacles,
                        is_clutter=kind == "clutter",
                        planner=label,
                        horizon_m=float(h),
                    )
                )
    return configs
