"""One landing plan from a scenario, as `vioquad plan` writes it: the plan from a start state
to the pad with the scenario's planner settings, down camera and vehicle (its rest height), and
its samples at 100 Hz as the rows of plan.csv (docs/DESIGN.md's columns: position and
derivatives of the body origin, yaw, q_WB, body rates and thrust from differential flatness,
and the pad centre projected into the down camera at the planned pose)."""

import dataclasses
from pathlib import Path

import numpy as np

from vioquad_drake.config.planner_config import flight_envelope
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.vehicle.rest_height import model_mass, model_rest_height

CSV_COLUMNS = ["t", "x", "y", "z", "yaw", "vx", "vy", "vz", "ax", "ay", "az", "jx", "jy", "jz",
               "qw", "qx", "qy", "qz", "wx", "wy", "wz", "tau", "u_px", "v_px"]
SAMPLE_RATE_HZ = 100.0


def plan_for_scenario(scenario, start, yaw: float, pad_position, pad_yaw: float,
                      duration=None, fov=None, fov_method=None):
    """(LandingPlan, the down camera's CameraModel) of a landing at t = 0 from `start` (position,
    optionally velocity and acceleration: 3, 6 or 9 numbers; the rest zero) and `yaw` onto a
    pad at rest. `duration` overrides the time allocation; `fov` and `fov_method` (None: the
    scenario's) the planner's FOV constraints."""
    config = scenario.planner
    if fov is not None:
        config = dataclasses.replace(config, fov=fov)
    if fov_method is not None:
        config = dataclasses.replace(config, fov_method=fov_method)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    state = np.zeros(9)
    state[:len(start)] = start
    plan = plan_landing(0.0, state[0:3], state[3:6], state[6:9], yaw, pad_position, pad_yaw,
                        np.zeros(3), config, camera, model_rest_height(scenario.vehicle.model),
                        duration=duration, envelope=scenario_envelope(scenario))
    return plan, camera


def scenario_envelope(scenario):
    """The FlightEnvelope the scenario's PAMPC imposes (the planner's thrust and rate bounds)."""
    mass = model_mass(scenario.vehicle.model)
    return flight_envelope(scenario.controller.pampc,
                           4 * scenario.vehicle.rotors.max_thrust / mass)


def plan_table(plan, camera, pad_position, pad_velocity=(0.0, 0.0, 0.0)):
    """(N, len(CSV_COLUMNS)) samples of a successful plan at 100 Hz from its start."""
    ref = plan.reference
    n = int(np.floor(ref.duration * SAMPLE_RATE_HZ + 1e-9)) + 1
    t = ref.t0 + np.arange(n) / SAMPLE_RATE_HZ
    pos, vel, acc, jerk, yaw, _ = ref.flat_outputs(t)
    x, u = ref.sample_many(t)
    pads = np.asarray(pad_position, dtype=float) + np.outer(t - ref.t0, pad_velocity)
    uv, _ = camera.project_many(pads, x[:, 0:3], quat_to_rotation(x[:, 6:10]))
    return np.column_stack([t, pos, yaw, vel, acc, jerk, x[:, 6:10], u[:, 1:4], u[:, 0], uv])


def write_plan_csv(path, table) -> None:
    """plan.csv: the header line, then one row of `table` per line (9 significant digits)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.9g")
