"""Scenario files: every shipped diagram loads; bad input names the file, the key and the cause."""

import subprocess
import sys

import pytest

from vioquad_drake.config.scenario import ScenarioError, load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR


@pytest.mark.parametrize("path", sorted(DIAGRAMS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.name


def write(tmp_path, text):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, overrides, expected", [
    ("pad: {yaw: abc}", [], "key 'pad.yaw': expected a number, got 'abc'"),
    ("pad: {yawz: 1.0}", [], "key 'pad.yawz': unknown key for PadConfig"),
    ("planner: {order: 2}", [], "key 'planner.order': expected a value >= 5, got 2"),
    ("controller: {kind: pid}", [], "key 'controller.kind': expected one of"),
    ("seed: 1.5", [], "key 'seed': expected an integer, got 1.5"),
    ("pad: {position: [1, 2]}", [], "key 'pad.position': expected 3 values, got 2"),
    ("sensors: {down_camera: {fps: fast}}", [], "key 'sensors.down_camera.fps': expected a number"),
    ("sensors: {down_camera: {fpz: 3}}", [], "key 'sensors.down_camera.fpz': unknown key"),
    ("mission: {waypoints: [[1, 2]]}", [], "key 'mission.waypoints[0]': expected 3 values"),
    ("pad: [1, 2]", [], "key 'pad': expected a mapping"),
    ("name: x", ["pad.yaw=north"], "key 'pad.yaw': expected a number, got 'north'"),
    ("name: x", ["pad.yaw"], "--set 'pad.yaw': expected key=value"),
    ("search: {x_range: [4, 0]}", [], "key 'search.x_range': expected [min, max]"),
    ("pad: {yaw: [unclosed", [], "not valid YAML"),
    ("mission: {final_descent: px4_precland}", [],
     "key 'mission.final_descent': 'px4_precland' is PX4's precision landing and needs "
     "vehicle.kind 'mavlink', got 'sim'"),
])
def test_bad_input_is_named(tmp_path, text, overrides, expected):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides)
    message = str(info.value)
    assert message.startswith(str(path))
    assert expected in message
    assert "\n" not in message


def test_missing_file():
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario("diagrams/does_not_exist.yaml")


def test_overrides_reach_the_dataclasses(tmp_path):
    path = write(tmp_path, "name: x\npad: {yaw: 0.3}\n")
    s = load_scenario(path, ["pad.yaw=0.5", "vehicle.wind.turbulence.sigma=0.2",
                             "sensors.down_camera.fps=15"])
    assert s.pad.yaw == 0.5 and s.vehicle.wind.turbulence.sigma == 0.2
    assert s.sensors.down_camera.fps == 15.0
    assert s.pad.position == [4.0, 4.0, 0.0]          # defaults kept beside the override


@pytest.mark.parametrize("args, expected", [
    (["diagrams/nope.yaml"], "no such scenario file"),
    (["diagrams/hover.yaml", "--set", "mission.takeoff_height=-1"],
     "key 'mission.takeoff_height': expected a value >= 0.2"),
    (["diagrams/hover.yaml", "--set", "controller.kind=telepathy"], "key 'controller.kind'"),
])
def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, args, expected):
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "vioquad_drake", "sim", *args,
                             "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    lines = [l for l in result.stderr.splitlines() if l.startswith("error:")]
    assert len(lines) == 1 and expected in lines[0]
    assert not out.exists()
