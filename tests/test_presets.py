"""Experiment presets: the shipped ones load, names and paths agree, bad files are refused
with a message that names the file and the key."""

from __future__ import annotations

import ast
import copy
import dataclasses
import doctest
import json
import pickle
import re
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from esovg_drive import presets
from esovg_drive.driving.settings import (
    AgentSettings,
    PlanningSettings,
    SettingError,
    SpeedSettings,
    TargetSettings,
)
from esovg_drive.planner import PlanResult
from esovg_drive.presets import (
    AgentPreset,
    EnvPreset,
    PresetError,
    check_env_config,
    list_presets,
    load_agent_preset,
    load_env_preset,
    preset_dir,
    preset_record,
    resolve_class,
    resolve_preset_path,
    unknown_env_id,
)

REPO = Path(__file__).resolve().parent.parent
ENVS = sorted(path.stem for path in (REPO / "envs").glob("*.toml"))  # every shipped file
AGENTS = ["esovg", "idm", "vg"]
CLASS = 'class = "esovg_drive.agents:PlanningAgent"\n'


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error(match: str) -> Any:
    """``pytest.raises(PresetError)`` with ``match`` taken literally."""
    return pytest.raises(PresetError, match=re.escape(match))


# ---------------------------------------------------------------------------------------------
# The shipped presets.


def test_list_presets() -> None:
    assert list_presets("envs") == ENVS
    assert list_presets("agents") == AGENTS


@pytest.mark.parametrize("name", ENVS)
def test_every_env_preset_loads(name: str) -> None:
    preset = load_env_preset(name)
    assert isinstance(preset, EnvPreset)
    assert preset.name == name
    assert preset.path == preset_dir("envs") / f"{name}.toml"
    assert preset.path.is_absolute()
    assert preset.id.startswith("esovg_drive/")
    assert preset.description
    assert preset.max_steps is None


@pytest.mark.parametrize("name", AGENTS)
def test_every_agent_preset_loads(name: str) -> None:
    preset = load_agent_preset(name)
    assert isinstance(preset, AgentPreset)
    assert preset.name == name
    assert preset.path == preset_dir("agents") / f"{name}.toml"
    assert re.fullmatch(r"esovg_drive\.(driving|sim\.baseline):\w+", preset.agent_class)
    assert preset.description
    assert isinstance(preset.settings, AgentSettings)


def test_env_preset_contents() -> None:
    highway = load_env_preset("highway")
    assert highway.id == "esovg_drive/Highway-v0"
    assert dict(highway.config) == {"lanes_count": 4, "vehicles_count": 50, "duration": 40}
    dense = load_env_preset("highway-dense")
    assert dense.id == "esovg_drive/Highway-v0"
    assert dict(dense.config) == {
        "lanes_count": 4,
        "vehicles_count": 100,
        "vehicles_density": 2.0,
        "duration": 40,
    }
    merge = load_env_preset("merge")
    assert (merge.id, dict(merge.config)) == ("esovg_drive/Merge-v0", {"duration": 20})
    roundabout = load_env_preset("roundabout")
    assert (roundabout.id, dict(roundabout.config)) == (
        "esovg_drive/Roundabout-v0",
        {"duration": 20},
    )
    empty = load_env_preset("roundabout-empty")
    assert (empty.id, dict(empty.config)) == (
        "esovg_drive/Roundabout-v0",
        {"other_vehicles": False, "duration": 20},
    )


def test_agent_preset_contents() -> None:
    esovg = load_agent_preset("esovg")
    assert esovg.agent_class == "esovg_drive.driving:PlanningAgent"
    assert esovg.settings == AgentSettings()
    assert esovg.inherits == ()
    idm = load_agent_preset("idm")
    assert idm.agent_class == "esovg_drive.sim.baseline:IdmAgent"
    assert "IDM/MOBIL" in idm.description
    assert idm.settings.speed.target_speed_mps == 25.0


def test_vg_inherits_esovg_except_method() -> None:
    esovg, vg = load_agent_preset("esovg"), load_agent_preset("vg")
    assert vg.inherits == ("esovg",)
    assert vg.settings.planning.method == "vg"
    planning = dataclasses.replace(esovg.settings.planning, method="vg")
    assert vg.settings == dataclasses.replace(esovg.settings, planning=planning)
    assert vg.agent_class == esovg.agent_class
    assert vg.description != esovg.description


def test_settings_are_floats(tmp_path: Path) -> None:
    # The TOML files may write float settings as integers; the dataclasses hold floats.
    path = write(tmp_path / "a.toml", CLASS + "[planning]\nrho_deg = 30\nclip_min_vertices = 12\n")
    planning = load_agent_preset(path).settings.planning
    assert type(planning.rho_deg) is float
    assert type(planning.clip_min_vertices) is int


# ---------------------------------------------------------------------------------------------
# Names and paths.


@pytest.mark.parametrize(("kind", "name"), [("envs", n) for n in ENVS] + [("agents", "vg")])
def test_by_path_equals_by_name(kind: str, name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    load = load_env_preset if kind == "envs" else load_agent_preset
    by_name = load(name)
    path = REPO / kind / f"{name}.toml"
    assert load(path) == by_name
    assert load(str(path)) == by_name
    monkeypatch.chdir(REPO)
    assert load(f"{kind}/{name}.toml") == by_name
    assert load(f"./{kind}/{name}.toml") == by_name
    assert load(Path(kind) / f"{name}.toml") == by_name
    monkeypatch.chdir(REPO / kind)
    assert load(f"{name}.toml") == by_name


def test_loading_from_another_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert load_env_preset("highway").path == REPO / "envs" / "highway.toml"
    assert load_agent_preset("vg").settings.planning.method == "vg"
    write(tmp_path / "my.toml", 'id = "esovg_drive/Highway-v0"\n')
    mine = load_env_preset("my.toml")
    assert (mine.name, mine.path) == ("my", tmp_path / "my.toml")
    assert load_env_preset("./my.toml") == mine


def test_an_existing_file_is_a_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # No ".toml" and no separator, but a file of that name: it is read as a path.
    write(tmp_path / "highway", 'id = "custom/Env-v0"\n')
    monkeypatch.chdir(tmp_path)
    assert resolve_preset_path("envs", "highway") == tmp_path / "highway"
    assert load_env_preset("highway").id == "custom/Env-v0"


def test_resolve_preset_path() -> None:
    assert resolve_preset_path("envs", "merge") == preset_dir("envs") / "merge.toml"
    assert resolve_preset_path("agents", REPO / "agents" / "vg.toml") == REPO / "agents/vg.toml"


def test_unknown_name_lists_the_choices() -> None:
    assert {"highway", "merge", "roundabout", "intersection", "two-way"} <= set(ENVS)
    with error(f"unknown env preset 'hiway'; choose from: {', '.join(ENVS)}"):
        load_env_preset("hiway")
    with error("unknown agent preset 'esvog'; choose from: esovg, idm, vg"):
        load_agent_preset("esvog")
    with error("unknown env preset ''"):
        resolve_preset_path("envs", "")


def test_missing_file(tmp_path: Path) -> None:
    with error(f"{tmp_path / 'nope.toml'}: no such env preset file"):
        load_env_preset(tmp_path / "nope.toml")
    with error(f"{tmp_path}: not a file"):
        load_agent_preset(str(tmp_path) + "/")


def test_bad_kind() -> None:
    with error("kind: expected 'envs' or 'agents', got 'env'"):
        list_presets("env")  # type: ignore[arg-type]


def test_preset_dir_prefers_the_installed_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = tmp_path / "site" / "esovg_drive"
    (tmp_path / "site" / "agents").mkdir(parents=True)
    (package / "_presets" / "envs").mkdir(parents=True)
    monkeypatch.setattr(presets, "_PACKAGE_DIR", package)
    assert preset_dir("envs") == package / "_presets" / "envs"
    assert preset_dir("agents") == tmp_path / "site" / "agents"  # the source-tree fallback
    write(package / "_presets" / "envs" / "x.toml", 'id = "a/B-v0"\n')
    assert list_presets("envs") == ["x"]
    assert load_env_preset("x").path == package / "_presets" / "envs" / "x.toml"


def test_preset_dir_missing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(presets, "_PACKAGE_DIR", tmp_path / "esovg_drive")
    with error("no shipped env presets: neither"):
        preset_dir("envs")


def test_shipped_files_are_named_by_kind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "esovg_drive"
    write(package / "_presets" / "agents" / "esovg.toml", CLASS + "[planning]\nrho_deg = 95\n")
    write(package / "_presets" / "agents" / "vg.toml", 'inherits = "esovg"\n')
    monkeypatch.setattr(presets, "_PACKAGE_DIR", package)
    message = "agents/esovg.toml: planning.rho_deg: must lie in (0, 90), got 95"
    with pytest.raises(PresetError, match=f"^{re.escape(message)}$"):
        load_agent_preset("esovg")
    with error(f"{message} (inherited by agents/vg.toml)"):
        load_agent_preset("vg")


def test_other_files_are_named_by_path(tmp_path: Path) -> None:
    bad = write(tmp_path / "bad.toml", CLASS + "[planning]\nrho_deg = 95\n")
    with error(f"{bad}: planning.rho_deg"):
        load_agent_preset(bad)
    assert presets._shown(preset_dir("agents") / "esovg.toml", "agents") == "agents/esovg.toml"


# ---------------------------------------------------------------------------------------------
# Unknown keys, bad types, bad values.


def test_unknown_top_level_key(tmp_path: Path) -> None:
    env = write(tmp_path / "env.toml", 'id = "a/B-v0"\nmax_step = 3\n')
    with error(f"{env}: max_step: unknown key; valid top-level keys: description, id, max_steps"):
        load_env_preset(env)
    agent = write(tmp_path / "agent.toml", CLASS + "colour = 1\nshape = 2\n")
    with error(f"{agent}: colour, shape: unknown keys; valid top-level keys: description, class"):
        load_agent_preset(agent)


def test_unknown_planning_key(tmp_path: Path) -> None:
    path = write(tmp_path / "a.toml", CLASS + "[planning]\nrho = 30\n")
    with error(f"{path}: planning.rho: unknown key; valid [planning] keys: method, rho_deg, "):
        load_agent_preset(path)


def test_unknown_speed_key(tmp_path: Path) -> None:
    path = write(tmp_path / "a.toml", CLASS + "[speed]\ntarget_speed = 30\n")
    with error(f"{path}: speed.target_speed: unknown key; valid [speed] keys: "):
        load_agent_preset(path)


def test_unknown_key_in_a_base_names_the_base(tmp_path: Path) -> None:
    base = write(tmp_path / "base.toml", CLASS + "[planning]\nrho = 30\n")
    child = write(tmp_path / "child.toml", 'inherits = "base.toml"\n')
    with error(f"{base}: planning.rho: unknown key"):
        load_agent_preset(child)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ('[planning]\nrho_deg = "20"', "planning.rho_deg: expected a number, got '20'"),
        ("[planning]\nrho_deg = true", "planning.rho_deg: expected a number, got True"),
        ("[targets]\nhorizon_m = [60]", "targets.horizon_m: expected a number, got [60]"),
        ("[planning]\nmethod = 3", "planning.method: expected one of 'esovg', 'esovg-add', 'vg'"),
        ('[planning]\nmethod = "astar"', "planning.method: expected one of"),
        ("[planning.rho_deg]\nx = 1", "planning.rho_deg: expected a number, got {'x': 1}"),
        ('[speed]\nmin_gap_m = "5"', "speed.min_gap_m: expected a number"),
        ("[speed]\ntime_headway_s = false", "speed.time_headway_s: expected a number"),
        ("[prediction]\nlane_steps = 2.5", "prediction.lane_steps: expected an integer, got 2.5"),
        ('[perception]\nfootprint = "round"', "perception.footprint: expected one of 'exact'"),
        ("planning = 3", "planning: expected a table, got 3"),
        ('speed = "x"', "speed: expected a table, got 'x'"),
        ("description = 3", "description: expected a string, got 3"),
        ("inherits = 3", "inherits: expected a preset name or a path"),
    ],
)
def test_bad_agent_types_name_the_key(tmp_path: Path, body: str, key: str) -> None:
    path = write(tmp_path / "a.toml", CLASS + body + "\n")
    with error(f"{path}: {key}"):
        load_agent_preset(path)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ("class = 3", "class: expected 'module:attr', got 3"),
        ('class = "esovg_drive.agents.PlanningAgent"', "class: expected 'module:attr'"),
        ('class = "esovg_drive:agents:X"', "class: expected 'module:attr'"),
        ('class = ":X"', "class: expected 'module:attr'"),
    ],
)
def test_bad_class_form(tmp_path: Path, body: str, key: str) -> None:
    path = write(tmp_path / "a.toml", body + "\n")
    with error(f"{path}: {key}"):
        load_agent_preset(path)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ("id = 3", "id: expected a string, got 3"),
        ('id = ""', "id: must not be empty"),
        ('id = "a/B-v0"\nmax_steps = 2.5', "max_steps: expected a positive integer, got 2.5"),
        ('id = "a/B-v0"\nmax_steps = true', "max_steps: expected a positive integer, got True"),
        ('id = "a/B-v0"\nmax_steps = 0', "max_steps: must be a positive integer, got 0"),
        ('id = "a/B-v0"\ndescription = ["x"]', "description: expected a string"),
        ('id = "a/B-v0"\nconfig = 3', "config: expected a table, got 3"),
        ("description = 'no id'", "id: missing"),
    ],
)
def test_bad_env_values_name_the_key(tmp_path: Path, body: str, key: str) -> None:
    path = write(tmp_path / "e.toml", body + "\n")
    with error(f"{path}: {key}"):
        load_env_preset(path)


def test_env_max_steps_and_nested_config(tmp_path: Path) -> None:
    path = write(
        tmp_path / "e.toml",
        """\
        id = "a/B-v0"
        max_steps = 200
        [config]
        lanes_count = 3
        [config.observation]
        type = "Kinematics"
        features = ["x", "y"]
        """,
    )
    preset = load_env_preset(path)
    assert preset.max_steps == 200
    assert preset.config["observation"] == {"type": "Kinematics", "features": ["x", "y"]}
    assert load_env_preset(write(tmp_path / "f.toml", 'id = "a/B-v0"\n')).config == {}


def test_ints_are_accepted_for_floats(tmp_path: Path) -> None:
    path = write(
        tmp_path / "a.toml", CLASS + "[planning]\nrho_deg = 30\n[speed]\nmin_gap_m = 0\n"
    )
    preset = load_agent_preset(path)
    assert preset.settings.planning.rho_deg == 30.0
    assert type(preset.settings.planning.rho_deg) is float
    assert type(preset.settings.speed.min_gap_m) is float


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[planning]\nrho_deg = 95", "planning.rho_deg: must lie in (0, 90), got 95"),
        ("[planning]\nrho_deg = 0", "planning.rho_deg: must lie in (0, 90), got 0"),
        ("[planning]\nrho_deg = 90.0", "planning.rho_deg: must lie in (0, 90), got 90.0"),
        ("[planning]\nrho_deg = nan", "planning.rho_deg: must be finite, got nan"),
        ("[planning]\nrho_step_deg = 0", "planning.rho_step_deg: must lie in (0, inf), got 0"),
        ("[targets]\nhorizon_m = -1", "targets.horizon_m: must lie in (0, inf), got -1"),
        ("[targets]\nhorizon_m = inf", "targets.horizon_m: must be finite, got inf"),
        ("[targets]\nmin_horizon_m = 0", "targets.min_horizon_m: must lie in (0, inf)"),
        ("[targets]\nhorizon_m = 10", "targets.min_horizon_m: must be <= horizon_m (10.0)"),
        ("[perception]\nsafety_margin_m = -0.1", "perception.safety_margin_m: must lie in [0,"),
        ("[prediction]\nsweep_horizon_s = -1", "prediction.sweep_horizon_s: must lie in [0, inf)"),
        ("[targets]\nlane_change_cost_m = -2", "targets.lane_change_cost_m: must lie in [0,"),
        ("[tracking]\nlookahead_gain_s = -0.1", "tracking.lookahead_gain_s: must lie in [0, inf)"),
        ("[tracking]\nlookahead_min_m = 0", "tracking.lookahead_min_m: must lie in (0, inf)"),
        ("[speed]\ntarget_speed_mps = 0", "speed.target_speed_mps: must lie in (0, inf)"),
        ("[speed]\nmax_accel_mps2 = -3", "speed.max_accel_mps2: must lie in (0, inf)"),
        ("[speed]\ncomfortable_decel_mps2 = 0", "speed.comfortable_decel_mps2: must"),
        ("[speed]\ntime_headway_s = -1", "speed.time_headway_s: must lie in [0, inf)"),
        ("[speed]\nmin_gap_m = -inf", "speed.min_gap_m: must be finite, got -inf"),
    ],
)
def test_out_of_range_values_name_the_key(tmp_path: Path, body: str, message: str) -> None:
    path = write(tmp_path / "a.toml", CLASS + body + "\n")
    with error(f"{path}: {message}"):
        load_agent_preset(path)


def test_edges_of_the_ranges_are_accepted(tmp_path: Path) -> None:
    path = write(
        tmp_path / "a.toml",
        CLASS
        + """\
        [planning]
        rho_deg = 89.9
        [targets]
        horizon_m = 15
        min_horizon_m = 15
        lane_change_cost_m = 0
        [perception]
        safety_margin_m = 0
        [prediction]
        sweep_horizon_s = 0
        [tracking]
        lookahead_gain_s = 0
        [speed]
        time_headway_s = 0
        min_gap_m = 0
        """,
    )
    preset = load_agent_preset(path)
    assert preset.settings.targets.min_horizon_m == preset.settings.targets.horizon_m == 15.0


def test_the_dataclasses_check_their_fields() -> None:
    with pytest.raises(SettingError, match=re.escape("rho_deg: must lie in (0, 90), got 95")):
        PlanningSettings(rho_deg=95)
    with pytest.raises(SettingError, match="target_speed_mps: expected a number, got '25'"):
        SpeedSettings(target_speed_mps="25")  # type: ignore[arg-type]
    with error("max_steps: must be a positive integer, got -1"):
        EnvPreset("e", Path("/e.toml"), "a/B-v0", {}, max_steps=-1)
    with error("agent_class: expected 'module:attr', got 'x'"):
        AgentPreset("a", Path("/a.toml"), "x", AgentSettings())
    assert issubclass(PresetError, ValueError)


# ---------------------------------------------------------------------------------------------
# Inheritance.


def test_inherit_from_a_path_relative_to_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write(
        tmp_path / "base" / "base.toml",
        CLASS + 'description = "base"\n[planning]\nrho_deg = 30\n[targets]\nhorizon_m = 80\n',
    )
    write(
        tmp_path / "mid" / "mid.toml",
        'inherits = "../base/base.toml"\n[targets]\nhorizon_m = 70\n[speed]\nmin_gap_m = 3\n',
    )
    leaf = write(
        tmp_path / "leaf" / "leaf.toml",
        'inherits = "../mid/mid.toml"\n[planning]\nmethod = "esovg-add"\n',
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # relative to the file, not to the working directory
    preset = load_agent_preset(leaf)
    assert preset.inherits == ("mid", "base")
    assert preset.name == "leaf"
    assert preset.description == "base"
    assert preset.agent_class == "esovg_drive.agents:PlanningAgent"
    assert preset.settings == AgentSettings(
        planning=PlanningSettings(method="esovg-add", rho_deg=30),
        targets=TargetSettings(horizon_m=70),
        speed=SpeedSettings(min_gap_m=3),
    )


def test_inherit_a_shipped_preset_from_a_user_file(tmp_path: Path) -> None:
    path = write(tmp_path / "wide.toml", 'inherits = "vg"\n[planning]\nrho_deg = 40\n')
    preset = load_agent_preset(path)
    assert preset.inherits == ("vg", "esovg")
    assert (preset.settings.planning.method, preset.settings.planning.rho_deg) == ("vg", 40.0)
    assert preset.agent_class == load_agent_preset("esovg").agent_class


def test_inherit_an_absolute_path(tmp_path: Path) -> None:
    base = write(tmp_path / "b" / "base.toml", CLASS)
    child = write(tmp_path / "child.toml", f'inherits = "{base.as_posix()}"\n')
    assert load_agent_preset(child).inherits == ("base",)


def test_bad_inherits_names_the_file(tmp_path: Path) -> None:
    path = write(tmp_path / "a.toml", 'inherits = "esvog"\n')
    with error(f"{path}: inherits: unknown agent preset 'esvog'; choose from: esovg, idm, vg"):
        load_agent_preset(path)
    path = write(tmp_path / "b.toml", 'inherits = "./missing.toml"\n')
    with error(f"{path}: inherits: {tmp_path / 'missing.toml'}: no such agent preset file"):
        load_agent_preset(path)


def test_bad_inherited_value_names_the_file_it_is_in(tmp_path: Path) -> None:
    base = write(tmp_path / "base.toml", CLASS + "[planning]\nrho_deg = 95\n")
    child = write(tmp_path / "child.toml", 'inherits = "base.toml"\n')
    with error(f"{base}: planning.rho_deg: must lie in (0, 90), got 95 (inherited by {child})"):
        load_agent_preset(child)
    # The child can fix it.
    fixed = write(tmp_path / "fixed.toml", 'inherits = "base.toml"\n[planning]\nrho_deg = 25\n')
    assert load_agent_preset(fixed).settings.planning.rho_deg == 25.0


def test_inheritance_cycle(tmp_path: Path) -> None:
    a = write(tmp_path / "a.toml", CLASS + 'inherits = "b.toml"\n')
    b = write(tmp_path / "b.toml", 'inherits = "./a.toml"\n')
    with error(f"inheritance cycle: {a} -> {b} -> {a}"):
        load_agent_preset(a)
    with error(f"inheritance cycle: {b} -> {a} -> {b}"):
        load_agent_preset(b)
    selfish = write(tmp_path / "self.toml", CLASS + 'inherits = "self.toml"\n')
    with error(f"inheritance cycle: {selfish} -> {selfish}"):
        load_agent_preset(selfish)


def test_class_missing_after_inheritance(tmp_path: Path) -> None:
    write(tmp_path / "base.toml", "[planning]\nrho_deg = 30\n")
    child = write(tmp_path / "child.toml", 'inherits = "base.toml"\n')
    with error(f"{child}: class: missing"):
        load_agent_preset(child)
    with error("class: missing"):
        load_agent_preset(write(tmp_path / "none.toml", 'description = "no class"\n'))
    # Given in the child only: fine.
    ok = write(tmp_path / "ok.toml", CLASS + 'inherits = "base.toml"\n')
    assert load_agent_preset(ok).settings.planning.rho_deg == 30.0


# ---------------------------------------------------------------------------------------------
# Unreadable files.


def test_invalid_toml(tmp_path: Path) -> None:
    env = write(tmp_path / "e.toml", 'id = "a/B-v0"\nconfig = {lanes_count = }\n')
    with pytest.raises(PresetError, match=rf"^{re.escape(str(env))}: invalid TOML: .*line 2"):
        load_env_preset(env)
    agent = write(tmp_path / "a.toml", "[planner\n")
    with error(f"{agent}: invalid TOML: "):
        load_agent_preset(agent)
    base = write(tmp_path / "base.toml", "class = \n")
    child = write(tmp_path / "child.toml", 'inherits = "base.toml"\n')
    with error(f"{base}: invalid TOML: "):
        load_agent_preset(child)


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin.toml"
    path.write_bytes('description = "caf\xe9"\n'.encode("latin-1"))
    with error(f"{path}: invalid TOML: "):
        load_agent_preset(path)


# ---------------------------------------------------------------------------------------------
# Classes and records.


def test_resolve_class() -> None:
    assert resolve_class("esovg_drive.planner:PlanResult") is PlanResult
    assert resolve_class("pathlib:Path") is Path
    assert resolve_class("esovg_drive:planner.PlanResult") is PlanResult  # a dotted attribute


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("esovg_drive.no_such_module:Agent", "class: cannot import module 'esovg_drive.no_such_"),
        ("esovg_drive.planner:NoSuchClass", "class: 'esovg_drive.planner:NoSuchClass': no attr"),
        ("esovg_drive.planner:PlanResult.nope", "class: 'esovg_drive.planner:PlanResult.nope'"),
        ("esovg_drive.planner:plan", "class: 'esovg_drive.planner:plan' is not a class"),
        ("esovg_drive.planner", "class: expected 'module:attr', got 'esovg_drive.planner'"),
        ("a b:C", "class: expected 'module:attr'"),
    ],
)
def test_resolve_class_errors(spec: str, message: str) -> None:
    with error(message):
        resolve_class(spec)


@pytest.mark.parametrize(
    ("kind", "name"), [("envs", n) for n in ENVS] + [("agents", n) for n in AGENTS]
)
def test_preset_record_is_json(kind: str, name: str) -> None:
    preset = load_env_preset(name) if kind == "envs" else load_agent_preset(name)
    record = preset_record(preset)
    assert json.loads(json.dumps(record)) == record
    assert record["name"] == name
    assert record["path"] == str(preset.path)
    assert record["kind"] == kind[:-1]


def test_preset_record_contents(tmp_path: Path) -> None:
    vg = preset_record(load_agent_preset("vg"))
    assert vg["class"] == "esovg_drive.driving:PlanningAgent"
    assert vg["inherits"] == ["esovg"]
    assert vg["settings"] == dataclasses.asdict(load_agent_preset("vg").settings)
    assert vg["settings"]["speed"]["target_speed_mps"] == 25.0
    highway = preset_record(load_env_preset("highway"))
    assert highway["id"] == "esovg_drive/Highway-v0"
    assert highway["config"] == {"lanes_count": 4, "vehicles_count": 50, "duration": 40}
    assert highway["max_steps"] is None
    # TOML dates and times become ISO strings.
    path = write(tmp_path / "e.toml", 'id = "a/B-v0"\n[config]\nwhen = 2024-05-01T12:00:00\n')
    record = preset_record(load_env_preset(path))
    assert json.loads(json.dumps(record))["config"] == {"when": "2024-05-01T12:00:00"}
    with pytest.raises(TypeError, match="preset: expected"):
        preset_record(PlanningSettings())  # type: ignore[arg-type]


def test_presets_are_frozen_and_config_is_read_only() -> None:
    env, agent = load_env_preset("highway"), load_agent_preset("esovg")
    for obj, name in [
        (env, "id"),
        (env, "config"),
        (agent, "agent_class"),
        (agent, "settings"),
        (agent.settings.planning, "rho_deg"),
        (agent.settings.speed, "target_speed_mps"),
    ]:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, None)
    with pytest.raises(TypeError):
        env.config["lanes_count"] = 3  # type: ignore[index]
    with pytest.raises(TypeError):
        del env.config["lanes_count"]  # type: ignore[attr-defined]
    # A fresh, mutable copy for gym.make; changing it leaves the preset alone.
    config = env.config_dict()
    config["lanes_count"] = 3
    assert env.config["lanes_count"] == 4
    assert load_env_preset("highway") == env


def test_config_is_a_deep_copy() -> None:
    given = {"observation": {"features": ["x"]}}
    preset = EnvPreset("e", Path("/e.toml"), "a/B-v0", given)
    given["observation"]["features"].append("y")
    given["lanes_count"] = 2
    assert dict(preset.config) == {"observation": {"features": ["x"]}}
    assert dataclasses.replace(preset, max_steps=5).config == preset.config


def test_presets_hash_pickle_and_copy() -> None:
    for preset in (load_env_preset("highway-dense"), load_agent_preset("vg")):
        assert hash(preset) == hash(copy.copy(preset))
        assert pickle.loads(pickle.dumps(preset)) == preset
        assert copy.deepcopy(preset) == preset
    error_ = PresetError("x")
    assert str(pickle.loads(pickle.dumps(error_))) == "x"
    with pytest.raises(SettingError) as info:
        PlanningSettings(rho_deg=95)
    assert str(pickle.loads(pickle.dumps(info.value))) == str(info.value)


# ---------------------------------------------------------------------------------------------
# The module itself.


# --- checks against the scenario (their keys given: no simulator here) --------------------------


def test_an_unknown_config_key_names_the_file_the_key_and_the_closest(tmp_path: Path) -> None:
    path = write(tmp_path / "typo.toml", 'id = "x/Y-v0"\n[config]\nvehicle_count = 20\n')
    preset = load_env_preset(path)  # loading does not know the scenario's keys
    valid = ["vehicles_count", "vehicles_density", "lanes_count", "duration"]
    with pytest.raises(PresetError) as caught:
        check_env_config(preset, valid, "HighwayEnv.default_config()")
    message = str(caught.value)
    assert message.startswith(f"{path}: config.vehicle_count: unknown key of HighwayEnv")
    assert "closest valid keys: vehicles_count" in message
    assert "\n" not in message
    check_env_config(load_env_preset("highway"), valid, "HighwayEnv")  # known keys pass


def test_unknown_config_keys_without_a_close_one_list_the_valid_ones(tmp_path: Path) -> None:
    path = write(tmp_path / "odd.toml", 'id = "x/Y-v0"\n[config]\nzzz = 1\nqqq = 2\n')
    with error("config.zzz: unknown key of S; valid: a, b; config.qqq: unknown key of S"):
        check_env_config(load_env_preset(path), ["b", "a"], "S")


def test_an_unregistered_id_names_the_file_and_the_closest_ids(tmp_path: Path) -> None:
    path = write(tmp_path / "id.toml", 'id = "esovg_drive/Highwy-v0"\n')
    exc = unknown_env_id(load_env_preset(path), ["esovg_drive/Highway-v0", "CartPole-v1"], "gone")
    assert isinstance(exc, PresetError)
    assert str(exc) == (
        f"{path}: id: 'esovg_drive/Highwy-v0' is not a registered gymnasium id (gone); "
        "closest registered ids: esovg_drive/Highway-v0"
    )


def test_presets_import_only_the_standard_library() -> None:
    tree = ast.parse(Path(presets.__file__).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    foreign = imported - {"esovg_drive", "__future__"} - set(sys.stdlib_module_names)
    assert not foreign, f"esovg_drive.presets imports {sorted(foreign)}"


def test_loading_presets_imports_no_simulator() -> None:
    # Importing the package may register its gymnasium ids; loading presets adds nothing.
    code = (
        "import sys, esovg_drive; before = set(sys.modules); "
        "import esovg_drive.presets as p; "
        "[p.load_env_preset(n) for n in p.list_presets('envs')]; "
        "[p.load_agent_preset(n) for n in p.list_presets('agents')]; "
        "new = {m.split('.')[0] for m in set(sys.modules) - before}; "
        "bad = sorted(new & {'gymnasium', 'highway_env', 'pygame'}) "
        "+ (['highway_env'] if 'highway_env' in sys.modules else []); "
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO.parent
    )
    assert proc.returncode == 0, f"loading presets imported {proc.stdout.strip()} {proc.stderr}"


def test_doctests() -> None:
    failures, tried = doctest.testmod(presets, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0
    assert failures == 0
