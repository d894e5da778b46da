"""`vioquad plan`: plan.csv with its columns at 100 Hz, the printed figures, and one-line
errors (exit 2) for bad input."""

import csv

import numpy as np
import pytest

from vioquad_drake import cli
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.paths import DEFAULT_SCENARIO
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.outputs.plan_table import CSV_COLUMNS

DESIGN_HEADER = ("t, x, y, z, yaw, vx, vy, vz, ax, ay, az, jx, jy, jz, qw, qx, qy, qz, wx, wy, "
                 "wz, tau, u_px, v_px").split(", ")


def read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "plan.csv"
    code = cli.main(["plan", "--start", "3.7,3.7,1.5,-1,0,0", "--pad", "4,4,0,1.2",
                     "--out", str(out)])
    return code, out


def test_csv_columns_rate_and_content(planned, capsys):
    code, out = planned
    assert code == 0
    header, data = read_csv(out)
    assert header == DESIGN_HEADER == CSV_COLUMNS
    col = {name: i for i, name in enumerate(header)}
    np.testing.assert_allclose(np.diff(data[:, col["t"]]), 0.01, atol=1e-9)
    assert data[0, col["t"]] == 0.0
    np.testing.assert_allclose(data[0, [col["x"], col["y"], col["z"]]], [3.7, 3.7, 1.5], atol=1e-9)
    np.testing.assert_allclose(data[0, [col["vx"], col["vy"], col["vz"]]], [-1, 0, 0], atol=1e-9)
    # The plan ends above the pad (h_r of the model + 0.05 m), at the pad's yaw.
    assert data[-1, col["t"]] > 3.0                # the time allocation from 1.45 m depth
    assert data[-1, col["x"]] == pytest.approx(4.0, abs=1e-4)
    assert data[-1, col["yaw"]] == pytest.approx(1.2, abs=1e-4)
    # Velocity is the derivative of position (central differences at 100 Hz).
    pos = data[:, [col["x"], col["y"], col["z"]]]
    vel = data[:, [col["vx"], col["vy"], col["vz"]]]
    np.testing.assert_allclose((pos[2:] - pos[:-2]) / 0.02, vel[1:-1], atol=2e-3)
    # u_px, v_px: the pad centre projected from the listed pose with the scenario's camera.
    scenario = load_scenario(DEFAULT_SCENARIO)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    q = data[:, [col["qw"], col["qx"], col["qy"], col["qz"]]]
    uv, _ = camera.project_many([4.0, 4.0, 0.0], pos, quat_to_rotation(q))
    np.testing.assert_allclose(uv, data[:, [col["u_px"], col["v_px"]]], atol=1e-4)
    assert np.all(camera.in_image(uv, np.ones(len(uv))))      # the guaranteed method


def test_prints_solve_time_and_violation(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert cli.main(["plan", "--start", "3.7,3.7,1.5,-1,0,0", "--pad", "4,4,0,1.2",
                     "--no-fov", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "method: none" in text and "build + solve:" in text
    violation = float(text.split("largest FOV violation along the plan:")[1].split("px")[0])
    assert violation > 0.0          # unconstrained, moving away: the pad leaves the image
    assert cli.main(["plan", "--start", "3.7,3.7,1.5,-1,0,0", "--pad", "4,4,0,1.2",
                     "--fov-method", "thesis", "--out", str(out)]) == 0
    assert "method: thesis" in capsys.readouterr().out


@pytest.mark.parametrize("argv,flag", [
    (["--start", "1,2", "--pad", "4,4,0,1.2"], "--start"),
    (["--start", "1,2,3,4", "--pad", "4,4,0,1.2"], "--start"),
    (["--start", "1,2,x", "--pad", "4,4,0,1.2"], "--start"),
    (["--start", "3.7,3.7,1.5", "--pad", "4,4,0"], "--pad"),
    (["--start", "3.7,3.7,1.5", "--pad", "4,4,0,nan"], "--pad"),
    (["--start", "3.7,3.7,1.5", "--pad", "4,4,0,1.2", "--duration", "-1"], "--duration"),
])
def test_bad_input_is_one_line_and_exit_2(argv, flag, tmp_path, capsys):
    assert cli.main(["plan", *argv, "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {flag}:") and "expected" in err[0]
    assert not (tmp_path / "x.csv").exists()


def test_infeasible_start_is_reported_not_raised(tmp_path, capsys):
    out = tmp_path / "p.csv"
    assert cli.main(["plan", "--start", "5.6,4.9,1.5,1,0,0", "--pad", "4,4,0,1.2",
                     "--out", str(out)]) == 1
    assert "infeasible" in capsys.readouterr().err
    assert not out.exists()
