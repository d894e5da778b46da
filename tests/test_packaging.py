"""Installable: the wheel carries every module and what `vioquad` reads at run time (the models,
the scenarios, the PX4 peer), the installed layout finds them with importlib.resources from any
directory, and a scenario is found by path, then among the packaged ones by name.

The wheel is built from a copy of the checkout with setuptools' build API (no network, a few
seconds); installing it with its dependencies into a fresh venv is checked by hand, since that
downloads Drake."""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from vioquad_drake.config.scenario import Scenario, ScenarioError, load_scenario
from vioquad_drake.core.paths import (MODELS_DIR, ScenarioNotFound, find_scenario, resolve,
                                      scenario_names)

CHECKOUT = Path(__file__).resolve().parents[1]     # tests run from the checkout, never installed
SOURCES = ("pyproject.toml", "README.md", "vioquad_drake", "models", "diagrams", "tools")
DATA = "vioquad_drake/_data"
_BUILD = "import sys; from setuptools import build_meta; print(build_meta.build_wheel(sys.argv[1]))"


def checkout_files(folder: str, pattern: str = "*") -> set:
    """The checkout's files under `folder`, relative to it (no caches)."""
    root = CHECKOUT / folder
    return {p.relative_to(root).as_posix() for p in root.rglob(pattern)
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        path = CHECKOUT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            (src / name).write_bytes(path.read_bytes())
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run([sys.executable, "-c", _BUILD, str(out)], cwd=src,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    return out / result.stdout.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def wheel_names(wheel) -> set:
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_wheel_holds_every_module_of_the_package(wheel_names):
    """A subpackage left out of pyproject's explicit package list would be missing here."""
    missing = {f"vioquad_drake/{m}" for m in checkout_files("vioquad_drake", "*.py")} - wheel_names
    assert not missing, f"modules not in the wheel (add their package to pyproject): {missing}"


def test_wheel_holds_the_models_the_scenarios_and_the_tools(wheel_names):
    models = {f"{DATA}/models/{m}" for m in checkout_files("models")}
    # The files the vehicle, the pad and the textured world load, named so that an empty
    # models/ could not pass.
    for name in ("package.xml", "quadrotor.sdf", "ground.sdf", "landing_pad/pad.obj",
                 "landing_pad/pad.mtl", "landing_pad/pad.png", "landing_pad/pad_layout.yaml",
                 "world/world.sdf", "world/obstacles.sdf", "world/ground.png", "world/walls.png",
                 "world/obstacles.png", "world/walls.obj", "world/walls.mtl"):
        assert f"{DATA}/models/{name}" in models, name
    assert models <= wheel_names, sorted(models - wheel_names)

    scenarios = {f"{DATA}/diagrams/{s}" for s in checkout_files("diagrams", "*.yaml")}
    assert f"{DATA}/diagrams/sim_landing.yaml" in scenarios and len(scenarios) >= 10
    assert scenarios <= wheel_names, sorted(scenarios - wheel_names)

    tools = {f"{DATA}/tools/{t}" for t in checkout_files("tools", "*.py")}
    assert {f"{DATA}/tools/fake_px4.py", f"{DATA}/tools/px4_commander.py"} <= tools
    assert tools <= wheel_names, sorted(tools - wheel_names)


def test_wheel_metadata_has_the_version_and_the_command(wheel, wheel_names):
    version = tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]["version"]
    assert wheel.name.startswith(f"vioquad_drake-{version}-")
    with zipfile.ZipFile(wheel) as z:
        entry_points = z.read(f"vioquad_drake-{version}.dist-info/entry_points.txt").decode()
    assert "vioquad = vioquad_drake.cli:main" in entry_points


def test_installed_layout_finds_its_files_from_any_directory(wheel, tmp_path):
    """The unpacked wheel first on sys.path, run from an unrelated directory: the paths are the
    wheel's copies, a packaged scenario is found by name and its pad layout by package URL."""
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = ("from vioquad_drake.core import paths; "
             "print(paths.MODELS_DIR); print(paths.find_scenario('hover').resolve()); "
             "print(paths.resolve('package://vioquad_models/landing_pad/pad_layout.yaml'))")
    result = subprocess.run([sys.executable, "-c", probe], cwd=elsewhere, capture_output=True,
                            text=True, timeout=60, env={"PYTHONPATH": str(site), "PATH": ""})
    assert result.returncode == 0, result.stderr
    models, hover, layout = (Path(line) for line in result.stdout.splitlines())
    assert models == site / DATA / "models"
    assert hover == site / DATA / "diagrams" / "hover.yaml"
    assert hover.read_text() == (CHECKOUT / "diagrams" / "hover.yaml").read_text()
    assert layout.is_file() and layout.is_relative_to(site)


def test_version_flag_prints_the_project_version():
    version = tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]["version"]
    result = subprocess.run([sys.executable, "-m", "vioquad_drake", "--version"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and result.stdout.strip() == f"vioquad {version}"


# ---- finding a scenario -------------------------------------------------------------------

def test_scenario_by_name_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for text in ("sim_landing", "hover", "hover.yaml"):
        found = find_scenario(text)
        name = text.removesuffix(".yaml")
        assert found.samefile(CHECKOUT / "diagrams" / f"{name}.yaml")
        assert load_scenario(text).name == name
    assert set(scenario_names()) == {p.stem for p in (CHECKOUT / "diagrams").glob("*.yaml")}


def test_a_file_is_found_before_a_packaged_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hover.yaml").write_text("name: mine\nduration: 3\n")
    assert find_scenario("hover.yaml") == Path("hover.yaml")
    assert load_scenario("hover.yaml").name == "mine"
    assert load_scenario("hover").name == "hover"          # the bare name is still the package's


def test_unknown_scenario_names_the_path_and_the_packaged_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for text in ("no_such_scenario", "diagrams/hover.yaml"):   # a path is not looked up by name
        with pytest.raises(ScenarioNotFound) as info:
            find_scenario(text)
        message = str(info.value)
        assert message.startswith(f"{text}: no such scenario file")
        assert str(tmp_path / text) in message
        assert all(name in message for name in ("sim_landing", "hover", "hardware_hover"))
    with pytest.raises(ScenarioError, match="no_such_scenario: no such scenario file.*sim_landing"):
        load_scenario("no_such_scenario")


def test_default_pad_layout_is_the_packaged_one_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    layout = resolve(Scenario().pad.layout)
    assert layout == MODELS_DIR / "landing_pad" / "pad_layout.yaml" and layout.is_file()
    assert resolve("calibration/camchain.yaml") == Path("calibration/camchain.yaml")  # the cwd's
