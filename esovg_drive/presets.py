"""Experiment presets: ``envs/*.toml`` (an env id and its config) and ``agents/*.toml``.

An env preset gives a gymnasium id, highway-env config overrides and an optional step cap.
An agent preset names its class as ``"module:attr"``, may inherit a base preset and holds
one table of settings per driving stage. Both become frozen dataclasses; an unknown key or a bad
value raises :class:`PresetError` naming the file and the dotted key. A preset is given by
name (a shipped preset, see :func:`list_presets`) or by path (any ``.toml`` file).

It imports neither gymnasium nor highway-env (the stages' settings come from
:mod:`esovg_drive.driving.settings`, standard library only). An env preset's ``id`` and
``[config]`` keys are checked against the scenario when the run starts
(:func:`esovg_drive.runner.check_env_preset`, with :func:`check_env_config` and
:func:`unknown_env_id` from here), since that needs the simulator.

Examples
--------
>>> agent = load_agent_preset("vg")
>>> agent.settings.planning.method, agent.inherits, agent.agent_class
('vg', ('esovg',), 'esovg_drive.driving:PlanningAgent')
>>> load_env_preset("highway").config["lanes_count"]
4
"""

from __future__ import annotations

import copy
import datetime
import difflib
import importlib
import math
import os
import tomllib
import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from esovg_drive.driving.settings import STAGES, AgentSettings, SettingError

Kind = Literal["envs", "agents"]

#: Folder of the ``esovg_drive`` package; shipped presets are found from here.
_PACKAGE_DIR = Path(__file__).resolve().parent

_LABELS = {"envs": "env", "agents": "agent"}
_ENV_KEYS = ("description", "id", "max_steps", "config")
_AGENT_KEYS = ("description", "class", "inherits", *STAGES)
#: Dataclass field names that are spelled differently in the TOML files.
_TOML_KEYS = {"agent_class": "class"}


class PresetError(ValueError):
    """A preset that cannot be found, read or accepted; the message names the file and key.

    Example: ``"agents/esovg.toml: planning.rho_deg: must lie in (0, 90), got 95"``.
    """


class _FieldError(SettingError, PresetError):
    """A bad field of a preset dataclass: ``key`` is the field, ``reason`` what is wrong."""


# ---------------------------------------------------------------------------------------------
# Field checks, shared by the dataclasses' __post_init__.


def _number(obj: object, name: str) -> tuple[float, Any]:
    """Store field ``name`` of ``obj`` as a finite float; return it and the value given."""
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _FieldError(name, f"expected a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise _FieldError(name, f"must be finite, got {value!r}")
    object.__setattr__(obj, name, number)
    return number, value


def _positive(obj: object, name: str) -> float:
    number, value = _number(obj, name)
    if not number > 0.0:
        raise _FieldError(name, f"must be > 0, got {value!r}")
    return number


def _non_negative(obj: object, name: str) -> float:
    number, value = _number(obj, name)
    if not number >= 0.0:
        raise _FieldError(name, f"must be >= 0, got {value!r}")
    return number


def _string(obj: object, name: str, *, empty: bool = True) -> str:
    value = getattr(obj, name)
    if not isinstance(value, str):
        raise _FieldError(name, f"expected a string, got {value!r}")
    if not empty and not value.strip():
        raise _FieldError(name, "must not be empty")
    return value


def _plain(value: Any) -> Any:
    """A deep, mutable copy of ``value``: mappings become dicts, lists stay lists."""
    if isinstance(value, Mapping):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_plain(item) for item in value)
    return copy.deepcopy(value)


def _is_class_spec(spec: str) -> bool:
    module, sep, attr = spec.partition(":")
    parts = [*module.split("."), *attr.split(".")]
    return bool(sep) and all(part.isidentifier() for part in parts)


# ---------------------------------------------------------------------------------------------
# The presets.


@dataclass(frozen=True)
class EnvPreset:
    """An environment preset: a gymnasium id, its config overrides and a step cap."""

    name: str
    """File stem, e.g. ``"highway"``."""
    path: Path
    """Absolute path of the preset file."""
    id: str
    """Gymnasium id, e.g. ``"esovg_drive/Highway-v0"``."""
    config: Mapping[str, Any] = field(hash=False)
    """The ``[config]`` table: highway-env config overrides, passed through as given (its
    keys are checked against the scenario's ``default_config()`` when a run starts, see
    :func:`check_env_config`). Read-only; :meth:`config_dict` gives a mutable copy to hand
    to ``gym.make``."""
    max_steps: int | None = None
    """Episode step cap applied by the runner, or ``None`` for the env's own end."""
    description: str = ""

    def __post_init__(self) -> None:
        _string(self, "name", empty=False)
        if not isinstance(self.path, Path):
            raise _FieldError("path", f"expected a pathlib.Path, got {self.path!r}")
        _string(self, "id", empty=False)
        if not isinstance(self.config, Mapping):
            raise _FieldError("config", f"expected a table, got {self.config!r}")
        object.__setattr__(self, "config", types.MappingProxyType(_plain(self.config)))
        steps = self.max_steps
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int)):
            raise _FieldError("max_steps", f"expected a positive integer, got {steps!r}")
        if steps is not None and steps <= 0:
            raise _FieldError("max_steps", f"must be a positive integer, got {steps!r}")
        _string(self, "description")

    def config_dict(self) -> dict[str, Any]:
        """A fresh deep, mutable copy of :attr:`config` (e.g. for ``gym.make(id, config=...)``)."""
        return _plain(self.config)

    def __reduce__(self) -> tuple[Any, ...]:
        # A mappingproxy cannot be pickled or deep-copied: rebuild from a plain dict.
        args = (self.name, self.path, self.id, self.config_dict(), self.max_steps)
        return (type(self), (*args, self.description))


@dataclass(frozen=True)
class AgentPreset:
    """An agent preset: the agent's class and its stages' settings."""

    name: str
    """File stem, e.g. ``"esovg"``."""
    path: Path
    """Absolute path of the preset file."""
    agent_class: str
    """The TOML key ``class``: ``"module:attr"``, imported by :func:`resolve_class`."""
    settings: AgentSettings
    """Every driving stage's settings (one table per stage in the TOML file)."""
    description: str = ""
    inherits: tuple[str, ...] = ()
    """Names (file stems) of the inherited presets, nearest first."""

    def __post_init__(self) -> None:
        _string(self, "name", empty=False)
        if not isinstance(self.path, Path):
            raise _FieldError("path", f"expected a pathlib.Path, got {self.path!r}")
        spec = self.agent_class
        if not isinstance(spec, str) or not _is_class_spec(spec):
            raise _FieldError("agent_class", f"expected 'module:attr', got {spec!r}")
        if not isinstance(self.settings, AgentSettings):
            raise _FieldError("settings", f"expected AgentSettings, got {self.settings!r}")
        _string(self, "description")
        chain = self.inherits
        if not isinstance(chain, list | tuple) or not all(isinstance(n, str) for n in chain):
            raise _FieldError("inherits", f"expected a tuple of names, got {chain!r}")
        object.__setattr__(self, "inherits", tuple(chain))


# ---------------------------------------------------------------------------------------------
# Finding preset files.


def _check_kind(kind: str) -> str:
    if kind not in _LABELS:
        raise PresetError(f"kind: expected 'envs' or 'agents', got {kind!r}")
    return _LABELS[kind]


def preset_dir(kind: Kind) -> Path:
    """The folder of the shipped presets of ``kind`` (``"envs"`` or ``"agents"``).

    An installed wheel holds them in ``esovg_drive/_presets/<kind>``; the source tree in
    ``<repo>/<kind>``, next to the package folder. The first that exists wins.

    Raises
    ------
    PresetError
        When ``kind`` is neither, or neither folder exists.
    """
    label = _check_kind(kind)
    installed = _PACKAGE_DIR / "_presets" / kind
    if installed.is_dir():
        return installed
    source = _PACKAGE_DIR.parent / kind
    if source.is_dir():
        return source
    raise PresetError(f"no shipped {label} presets: neither {installed} nor {source} exists")


def list_presets(kind: Kind) -> list[str]:
    """Names (file stems) of the shipped presets of ``kind``, sorted.

    >>> list_presets("agents")
    ['esovg', 'idm', 'vg']
    """
    return sorted(p.stem for p in preset_dir(kind).glob("*.toml") if p.is_file())


def _shown(path: Path, kind: Kind) -> str:
    """How messages name a preset file: ``kind/name.toml`` when shipped, else its path."""
    try:
        if path.parent == preset_dir(kind):
            return f"{kind}/{path.name}"
    except PresetError:
        pass
    return str(path)


def _expand(text: str) -> Path:
    try:
        return Path(text).expanduser()
    except RuntimeError:  # "~user" of an unknown user: keep it as written
        return Path(text)


def _is_path(text: str, base_dir: Path) -> bool:
    separators = {sep for sep in ("/", os.sep, os.altsep) if sep}
    return (
        text.endswith(".toml")
        or any(sep in text for sep in separators)
        or (bool(text) and (base_dir / _expand(text)).is_file())
    )


def _resolve(kind: Kind, name_or_path: str | Path, base_dir: Path) -> Path:
    label = _check_kind(kind)
    text = os.fspath(name_or_path)
    if _is_path(text, base_dir):
        path = Path(os.path.abspath(base_dir / _expand(text)))
        if not path.exists():
            raise PresetError(f"{path}: no such {label} preset file")
        if not path.is_file():
            raise PresetError(f"{path}: not a file")
        return path
    names = list_presets(kind)
    if text not in names:
        raise PresetError(f"unknown {label} preset {text!r}; choose from: {', '.join(names)}")
    return preset_dir(kind) / f"{text}.toml"


def resolve_preset_path(kind: Kind, name_or_path: str | Path) -> Path:
    """The absolute path of the preset ``name_or_path`` of ``kind``.

    ``name_or_path`` is a path when it ends in ``.toml``, contains a path separator or
    names an existing file (relative paths are taken from the working directory);
    otherwise it is the name of a shipped preset.

    Raises
    ------
    PresetError
        For a missing file, or an unknown name (the message lists the valid ones).
    """
    return _resolve(kind, name_or_path, Path.cwd())


# ---------------------------------------------------------------------------------------------
# Reading and checking TOML.


def _read_toml(path: Path, kind: Kind) -> dict[str, Any]:
    shown = _shown(path, kind)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise PresetError(f"{shown}: invalid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise PresetError(f"{shown}: invalid TOML: not UTF-8 text ({exc})") from exc
    except OSError as exc:
        raise PresetError(f"{shown}: cannot read: {exc.strerror or exc}") from exc


def _check_keys(table: Mapping[str, Any], valid: tuple[str, ...], section: str, shown: str) -> None:
    unknown = [key for key in table if key not in valid]
    if not unknown:
        return
    prefix = f"{section}." if section else ""
    where = f"[{section}]" if section else "top-level"
    keys = ", ".join(f"{prefix}{key}" for key in unknown)
    plural = "s" if len(unknown) > 1 else ""
    raise PresetError(
        f"{shown}: {keys}: unknown key{plural}; valid {where} keys: {', '.join(valid)}"
    )


def _check_table(data: Mapping[str, Any], key: str, shown: str) -> dict[str, Any]:
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise PresetError(f"{shown}: {key}: expected a table, got {table!r}")
    return table


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


def load_env_preset(name_or_path: str | Path) -> EnvPreset:
    """Load an env preset by name (e.g. ``"highway"``) or by path.

    Raises
    ------
    PresetError
        Naming the file and the key: unknown keys, a missing ``id``, bad values, bad TOML.
    """
    path = resolve_preset_path("envs", name_or_path)
    shown = _shown(path, "envs")
    data = _read_toml(path, "envs")
    _check_keys(data, _ENV_KEYS, "", shown)
    config = _check_table(data, "config", shown)
    if "id" not in data:
        raise PresetError(f"{shown}: id: missing (a gymnasium id, e.g. 'esovg_drive/Highway-v0')")
    try:
        return EnvPreset(
            name=path.stem,
            path=path,
            id=data["id"],
            config=config,
            max_steps=data.get("max_steps"),
            description=data.get("description", ""),
        )
    except _FieldError as exc:
        raise PresetError(f"{shown}: {exc}") from None


def _closest(word: str, choices: Iterable[str]) -> list[str]:
    """Up to three of ``choices`` that look like ``word`` (difflib), best first."""
    return difflib.get_close_matches(word, list(choices), n=3, cutoff=0.6)


def check_env_config(preset: EnvPreset, valid_keys: Iterable[str], scenario: str) -> None:
    """Check the top-level keys of ``preset.config`` against ``valid_keys``, the keys of
    the ``default_config()`` of ``scenario`` (named in the message, e.g. the env class).

    Nested tables (``observation``, ``action``) are not looked into: their keys depend on
    the type they choose.

    Raises
    ------
    PresetError
        Naming the file, each unknown ``config.<key>`` and the closest valid keys.
    """
    valid = sorted(valid_keys)
    unknown = [key for key in preset.config if key not in valid]
    if not unknown:
        return
    parts = []
    for key in unknown:
        close = _closest(key, valid)
        hint = f"closest valid keys: {', '.join(close)}" if close else f"valid: {', '.join(valid)}"
        parts.append(f"config.{key}: unknown key of {scenario}; {hint}")
    raise PresetError(f"{_shown(preset.path, 'envs')}: " + "; ".join(parts))


def unknown_env_id(preset: EnvPreset, registered: Iterable[str], reason: str = "") -> PresetError:
    """The error of a preset whose ``id`` is not among the ``registered`` gymnasium ids:
    it names the file, ``id`` and the closest registered ids."""
    close = _closest(preset.id, registered)
    hint = f"; closest registered ids: {', '.join(close)}" if close else ""
    why = f" ({reason})" if reason else ""
    return PresetError(
        f"{_shown(preset.path, 'envs')}: id: {preset.id!r} is not a registered gymnasium "
        f"id{why}{hint}"
    )


def _agent_layers(path: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The preset at ``path`` and those it inherits, nearest first, each file checked."""
    layers: list[tuple[Path, dict[str, Any]]] = []
    seen: list[Path] = []
    current = path
    while True:
        if current.resolve() in seen:
            cycle = [_shown(p, "agents") for p, _ in layers] + [_shown(current, "agents")]
            raise PresetError(f"inheritance cycle: {' -> '.join(cycle)}")
        seen.append(current.resolve())
        shown = _shown(current, "agents")
        data = _read_toml(current, "agents")
        _check_keys(data, _AGENT_KEYS, "", shown)
        for section, cls in STAGES.items():
            _check_keys(_check_table(data, section, shown), _field_names(cls), section, shown)
        layers.append((current, data))
        base = data.get("inherits")
        if base is None:
            return layers
        if not isinstance(base, str) or not base.strip():
            raise PresetError(
                f"{shown}: inherits: expected a preset name or a path to a .toml file, got {base!r}"
            )
        try:
            current = _resolve("agents", base, current.parent)
        except PresetError as exc:
            raise PresetError(f"{shown}: inherits: {exc}") from None


def _merge(
    into: dict[str, Any],
    table: Mapping[str, Any],
    origins: dict[str, Path],
    path: Path,
    prefix: str = "",
) -> None:
    """Deep-merge ``table`` into ``into`` (``table`` wins); note where each leaf came from."""
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            if not isinstance(into.get(key), dict):
                into[key] = {}
            _merge(into[key], value, origins, path, f"{dotted}.")
        else:
            into[key] = value
            origins[dotted] = path


def load_agent_preset(name_or_path: str | Path) -> AgentPreset:
    """Load an agent preset by name (e.g. ``"esovg"``) or by path, inheritance resolved.

    ``inherits`` names a shipped preset or a path relative to the inheriting file; the
    base is loaded first and the tables are deep-merged, the inheriting file winning. The
    class is checked for its ``"module:attr"`` form only, not imported.

    Raises
    ------
    PresetError
        Naming the file and the dotted key: unknown keys, bad values, a missing ``class``,
        an inheritance cycle, bad TOML.
    """
    path = resolve_preset_path("agents", name_or_path)
    shown = _shown(path, "agents")
    layers = _agent_layers(path)
    merged: dict[str, Any] = {}
    origins: dict[str, Path] = {}
    for layer_path, data in reversed(layers):
        _merge(merged, {k: v for k, v in data.items() if k != "inherits"}, origins, layer_path)

    def fail(exc: _FieldError | SettingError, section: str = "") -> PresetError:
        dotted = f"{section}{_TOML_KEYS.get(exc.key, exc.key)}"
        origin = origins.get(dotted, path)
        where = _shown(origin, "agents")
        via = f" (inherited by {shown})" if origin != path else ""
        return PresetError(f"{where}: {dotted}: {exc.reason}{via}")

    if "class" not in merged:
        raise PresetError(
            f'{shown}: class: missing; give it as "module:attr" here or in an inherited preset'
        )
    stages = {}
    for section, cls in STAGES.items():
        try:
            stages[section] = cls(**merged.get(section, {}))
        except SettingError as exc:
            raise fail(exc, f"{section}.") from None
    try:
        return AgentPreset(
            name=path.stem,
            path=path,
            agent_class=merged["class"],
            settings=AgentSettings(**stages),
            description=merged.get("description", ""),
            inherits=tuple(p.stem for p, _ in layers[1:]),
        )
    except _FieldError as exc:
        raise fail(exc) from None


# ---------------------------------------------------------------------------------------------
# Using presets.


def resolve_class(spec: str) -> type:
    """Import the class named by ``spec``, ``"module:attr"`` (``attr`` may be dotted).

    >>> resolve_class("esovg_drive.planner:PlanResult").__name__
    'PlanResult'

    Raises
    ------
    PresetError
        Naming ``class``: a malformed spec, a module that does not import, a missing
        attribute, or an attribute that is not a class.
    """
    if not isinstance(spec, str) or not _is_class_spec(spec):
        raise PresetError(f"class: expected 'module:attr', got {spec!r}")
    module_name, _, attr = spec.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise PresetError(
            f"class: cannot import module {module_name!r} of {spec!r}: {exc}"
        ) from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PresetError(f"class: {spec!r}: no attribute {part!r}") from None
    if not isinstance(obj, type):
        raise PresetError(f"class: {spec!r} is not a class, got {obj!r}")
    return obj


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(key): _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    if isinstance(value, datetime.date | datetime.time):  # TOML dates and times
        return value.isoformat()
    if isinstance(value, Path):
        return str(value)
    return value


def preset_record(preset: EnvPreset | AgentPreset) -> dict[str, Any]:
    """A JSON-ready dict of the resolved ``preset`` (paths as strings) for a run's record.

    >>> record = preset_record(load_agent_preset("vg"))
    >>> record["kind"], record["class"], record["settings"]["planning"]["method"]
    ('agent', 'esovg_drive.driving:PlanningAgent', 'vg')
    """
    if isinstance(preset, EnvPreset):
        return {
            "kind": "env",
            "name": preset.name,
            "path": str(preset.path),
            "description": preset.description,
            "id": preset.id,
            "max_steps": preset.max_steps,
            "config": _jsonable(preset.config),
        }
    if isinstance(preset, AgentPreset):
        return {
            "kind": "agent",
            "name": preset.name,
            "path": str(preset.path),
            "description": preset.description,
            "class": preset.agent_class,
            "inherits": list(preset.inherits),
            "settings": preset.settings.as_dict(),
        }
    raise TypeError(f"preset: expected an EnvPreset or an AgentPreset, got {preset!r}")
