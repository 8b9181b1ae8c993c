"""Checks made before a run writes anything: :func:`~esovg_drive.runner.run`'s arguments, the
env preset against gymnasium's registry, and the env and the agent built once (:func:`preflight`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from typing import Any

from esovg_drive.presets import AgentPreset, EnvPreset, check_env_config, unknown_env_id


def make_env(preset: EnvPreset, render_mode: str | None = None) -> Any:
    """``gymnasium.make`` the preset's environment with its config."""
    import gymnasium as gym

    import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)

    return gym.make(preset.id, config=dict(preset.config), render_mode=render_mode)


class BuildError(ValueError):
    """An env or agent preset whose environment or agent cannot be built; the message
    names the preset and the exception (one line)."""


def _scenario_class(entry_point: Any) -> Any:
    """The class (or callable) behind a gymnasium entry point, or None if it does not load."""
    if not isinstance(entry_point, str):
        return entry_point
    from gymnasium.envs.registration import load_env_creator

    try:
        return load_env_creator(entry_point)
    except Exception:  # the build in preflight() reports it
        return None


def check_env_preset(preset: EnvPreset) -> None:
    """Check the preset's ``id`` against gymnasium's registry and the top-level keys of its
    ``[config]`` against its scenario's ``default_config()`` (imports gymnasium and
    highway-env, which registers its own ids).

    Raises
    ------
    PresetError
        Naming the file and ``id`` or ``config.<key>``, with the closest valid names.
    """
    import gymnasium as gym

    import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)

    with contextlib.suppress(ImportError):
        import highway_env  # noqa: F401  (registers highway-v0 and the others)
    try:
        spec = gym.spec(preset.id)
    except gym.error.Error as exc:
        raise unknown_env_id(preset, list(gym.registry), str(exc)) from None
    cls = _scenario_class(spec.entry_point)
    defaults = getattr(cls, "default_config", None)
    if callable(defaults):
        keys = defaults()
        if isinstance(keys, Mapping):
            name = getattr(cls, "__name__", str(spec.entry_point))
            check_env_config(preset, keys, f"{name}.default_config() ({preset.id})")


def episode_limit(env: Any, max_steps: int | None) -> int | None:
    """Steps an episode of ``env`` lasts at most: ``max_steps``, or the env's ``duration``
    times its policy frequency, whichever is smaller (None when neither is known)."""
    config = getattr(env.unwrapped, "config", None) or {}
    limits = [] if max_steps is None else [int(max_steps)]
    with contextlib.suppress(KeyError, TypeError, ValueError):
        limits.append(round(float(config["duration"]) * float(config["policy_frequency"])))
    return min(limits) if limits else None


def preflight(
    env_preset: EnvPreset,
    agent_preset: AgentPreset,
    seed: int,
    max_steps: int | None = None,
    render_mode: str | None = None,
) -> int | None:
    """Check the env preset (:func:`check_env_preset`), make its env and reset it with
    ``seed`` and build the agent, here and once, then close the env; return the step
    limit of an episode (:func:`episode_limit`).

    Raises
    ------
    PresetError
        From :func:`check_env_preset`.
    BuildError
        ``env preset NAME: could not build the environment: TypeError: ...`` (or the agent).
    """
    from esovg_drive.agents import make_agent
    from esovg_drive.backends import exception_message as one_line

    check_env_preset(env_preset)
    env = None
    try:
        env = make_env(env_preset, render_mode)
        env.reset(seed=seed)
        limit = episode_limit(env, max_steps)
    except Exception as exc:
        raise BuildError(
            f"env preset {env_preset.name}: could not build the environment: {one_line(exc)}"
        ) from exc
    finally:
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
    try:
        make_agent(agent_preset)
    except Exception as exc:
        raise BuildError(
            f"agent preset {agent_preset.name}: could not build the agent: {one_line(exc)}"
        ) from exc
    return limit


def _check_run_args(
    episodes: int, seed: int, scale: tuple[int, str, str | None, float | None]
) -> None:
    """Check :func:`~esovg_drive.runner.run`'s counts and its ``scale`` (workers, backend,
    address, episode time limit), and that Ray imports when it is the backend."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes: must be at least 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: must be an integer of at least 0, got {seed!r}")
    workers, backend, address, episode_timeout_s = scale
    from esovg_drive.backends import BACKENDS, BackendError, require_ray

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: must be an integer of at least 1, got {workers!r}")
    if backend not in BACKENDS:
        choices = ", ".join(BACKENDS)
        raise BackendError(f"backend: expected one of {choices}, got {backend!r}")
    if address is not None and backend != "ray":
        raise BackendError(f"address: only the ray backend joins a cluster, got {backend!r}")
    if episode_timeout_s is not None and not (
        isinstance(episode_timeout_s, int | float)
        and not isinstance(episode_timeout_s, bool)
        and math.isfinite(episode_timeout_s)
        and episode_timeout_s > 0
    ):
        raise ValueError(
            f"episode_timeout_s: must be a positive number of seconds, got {episode_timeout_s!r}"
        )
    if backend == "ray":
        require_ray()
