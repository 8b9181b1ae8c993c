"""The built wheel: what it ships, and that an installed copy finds its presets by name."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENV_PRESETS = ("highway", "highway-dense", "merge", "roundabout", "roundabout-empty")
AGENT_PRESETS = ("esovg", "idm", "vg")
#: Left out of the copy the wheel is built from: build leftovers (a stale build/lib would
#: leak into the wheel) and everything that is not part of the package.
IGNORE = shutil.ignore_patterns(
    ".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis",
    ".ruff_cache", "results", "notebooks", "tests",
)  # fmt: skip


def pip(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pip", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel built from a clean copy of the source tree (the tree itself is untouched)."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=IGNORE)
    dist = root / "dist"
    errors = []
    # with build isolation (the build requirements come from the configured, local index),
    # then without (the current environment's setuptools)
    for extra in ((), ("--no-build-isolation",)):
        proc = pip("wheel", "--no-deps", *extra, "-w", str(dist), str(src), cwd=root)
        wheels = sorted(dist.glob("esovg_drive-*.whl"))
        if proc.returncode == 0 and wheels:
            return wheels[0]
        errors.append(proc.stderr.strip().splitlines()[-5:])
    pytest.skip(f"cannot build the wheel here (offline, no usable setuptools): {errors}")


def names(wheel: Path) -> list[str]:
    with zipfile.ZipFile(wheel) as z:
        return z.namelist()


def test_wheel_ships_py_typed(wheel: Path) -> None:
    assert "esovg_drive/py.typed" in names(wheel)


def test_wheel_ships_every_preset_inside_the_package(wheel: Path) -> None:
    shipped = set(names(wheel))
    for kind, presets in (("envs", ENV_PRESETS), ("agents", AGENT_PRESETS)):
        in_repo = {p.stem for p in (REPO / kind).glob("*.toml")}
        assert set(presets) <= in_repo
        for name in sorted(in_repo):
            member = f"esovg_drive/_presets/{kind}/{name}.toml"
            assert member in shipped, member
            with zipfile.ZipFile(wheel) as z:
                assert z.read(member) == (REPO / kind / f"{name}.toml").read_bytes()


def test_wheel_has_no_top_level_envs_or_agents_packages(wheel: Path) -> None:
    top = {name.split("/", 1)[0] for name in names(wheel)}
    assert "envs" not in top
    assert "agents" not in top
    dist_info = {t for t in top if t.endswith(".dist-info")}
    assert len(dist_info) == 1
    assert top - dist_info == {"esovg_drive"}


def test_installed_wheel_loads_presets_by_name_from_anywhere(wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
        check=True,
        timeout=120,
    )
    python = venv / "bin" / "python"
    assert python.exists()
    if sys.prefix != sys.base_prefix:
        # These tests run in a venv: its packages (numpy, shapely, ...) play the part of the
        # system site. Add its site directories to the new venv as plain path entries; the
        # .pth files in them (such as the editable install of esovg_drive) are not read.
        purelib = sysconfig.get_paths(vars={"base": str(venv), "platbase": str(venv)})["purelib"]
        ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
        Path(purelib).mkdir(parents=True, exist_ok=True)
        (Path(purelib) / "_outer_site.pth").write_text("".join(f"{p}\n" for p in sorted(ours)))
    proc = pip(
        "--python",
        str(python),
        "install",
        "--no-deps",
        "--no-index",
        "--ignore-installed",
        str(wheel),
        cwd=venv,
    )
    assert proc.returncode == 0, proc.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = (
        "import esovg_drive\n"
        "from esovg_drive.presets import load_env_preset, load_agent_preset, preset_dir\n"
        "print(load_env_preset('highway').id)\n"
        "print(load_agent_preset('vg').settings.planning.method)\n"
        "print(esovg_drive.__file__)\n"
        "print(preset_dir('envs'))\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    run = subprocess.run(
        [str(python), "-c", code], cwd=work, capture_output=True, text=True, env=env, timeout=120
    )
    assert run.returncode == 0, run.stderr
    preset_id, method, module_file, envs_dir = run.stdout.split("\n")[:4]
    assert preset_id == "esovg_drive/Highway-v0"
    assert method == "vg"
    # the installed copy answered, not the source tree
    assert Path(module_file).resolve().is_relative_to(venv.resolve())
    assert Path(envs_dir).resolve() == Path(module_file).resolve().parent / "_presets" / "envs"
