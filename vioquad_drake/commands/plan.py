"""One landing plan: the FOV-constrained min-snap QP from a start state to the pad, sampled at
100 Hz into a CSV (docs/DESIGN.md's columns: position and derivatives of the body origin, q_WB, body
rates and thrust from differential flatness, and the pad centre projected into the down camera
at the planned pose). The duration comes from the time-allocation heuristic unless --duration
is given; the camera, the planner settings and the vehicle's rest height from --scenario.
Prints the build + solve time and the largest FOV violation along the plan. Exit 1 when no
plan could be made (an infeasible start is reported, not an error)."""

import argparse
import sys
from pathlib import Path

from vioquad_drake.core.paths import DEFAULT_SCENARIO

CSV_COLUMNS = ["t", "x", "y", "z", "yaw", "vx", "vy", "vz", "ax", "ay", "az", "jx", "jy", "jz",
               "qw", "qx", "qy", "qz", "wx", "wy", "wz", "tau", "u_px", "v_px"]
SAMPLE_RATE_HZ = 100.0


def add_arguments(parser: argparse.ArgumentParser):
    parser.add_argument("--start", required=True, metavar="x,y,z[,vx,vy,vz[,ax,ay,az]]",
                        help="start position, optionally velocity and acceleration (W, SI)")
    parser.add_argument("--pad", required=True, metavar="x,y,z,yaw",
                        help="pad centre (m) and yaw (rad) in W")
    parser.add_argument("--yaw", type=float, default=0.0, help="start yaw, rad (default 0)")
    parser.add_argument("--duration", type=float, help="plan duration, s (default: time allocation)")
    parser.add_argument("--fov", action=argparse.BooleanOptionalAction, default=None,
                        help="FOV constraints on or off (default: the scenario's, on)")
    parser.add_argument("--fov-method", choices=("guaranteed", "thesis"),
                        help="FOV constraint method (default: the scenario's, guaranteed)")
    parser.add_argument("--out", default="plan.csv", help="CSV to write (default plan.csv)")
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO),
                        help="scenario (YAML or packaged name) for camera, planner and "
                             "vehicle (default sim_landing)")


def parse_numbers(flag: str, text: str, counts, expected: str):
    """Comma-separated floats; ScenarioError naming the flag otherwise."""
    import numpy as np
    from vioquad_drake.config.loader import ScenarioError
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = None
    if values is None or len(values) not in counts or not np.all(np.isfinite(values)):
        raise ScenarioError(f"{flag}: expected {expected}, got {text!r}")
    return values


def model_rest_height(scenario) -> float:
    """h_r of the scenario's vehicle model: its lowest collision point below the body origin."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    from vioquad_drake.core.paths import add_project_packages
    from vioquad_drake.vehicle.sim_vehicle import lowest_collision_point
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    add_project_packages(parser)
    (model,) = parser.AddModels(url=scenario.vehicle.model)
    body = plant.GetBodyByName("base_link", model)
    plant.Finalize()
    return -lowest_collision_point(plant, scene_graph, body)


def plan_table(plan, camera, pad_position, pad_velocity=(0.0, 0.0, 0.0)):
    """(N, len(CSV_COLUMNS)) samples of a successful plan at 100 Hz from its start."""
    import numpy as np
    from vioquad_drake.core.rotations import quat_to_rotation
    ref = plan.reference
    n = int(np.floor(ref.duration * SAMPLE_RATE_HZ + 1e-9)) + 1
    t = ref.t0 + np.arange(n) / SAMPLE_RATE_HZ
    pos, vel, acc, jerk, yaw, _ = ref.flat_outputs(t)
    x, u = ref.sample_many(t)
    pads = np.asarray(pad_position, dtype=float) + np.outer(t - ref.t0, pad_velocity)
    uv, _ = camera.project_many(pads, x[:, 0:3], quat_to_rotation(x[:, 6:10]))
    return np.column_stack([t, pos, yaw, vel, acc, jerk, x[:, 6:10], u[:, 1:4], u[:, 0], uv])


def run(args) -> int:
    import numpy as np
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.planning.landing_planner import plan_landing
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.config.loader import ScenarioError

    start = parse_numbers("--start", args.start, (3, 6, 9),
                          "x,y,z[,vx,vy,vz[,ax,ay,az]] (3, 6 or 9 numbers)")
    pad = parse_numbers("--pad", args.pad, (4,), "x,y,z,yaw (4 numbers)")
    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0):
        raise ScenarioError(f"--duration: expected a time > 0 s, got {args.duration}")
    if not np.isfinite(args.yaw):
        raise ScenarioError(f"--yaw: expected a finite angle in rad, got {args.yaw}")
    out = Path(args.out)
    if out.is_dir():
        raise ScenarioError(f"--out: expected a file path, {out} is a directory")
    scenario = load_scenario(args.scenario)
    config = scenario.planner
    if args.fov is not None:
        config.fov = args.fov
    if args.fov_method is not None:
        config.fov_method = args.fov_method
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    state = np.zeros(9)
    state[:len(start)] = start
    plan = plan_landing(0.0, state[0:3], state[3:6], state[6:9], args.yaw, pad[0:3], pad[3],
                        np.zeros(3), config, camera, model_rest_height(scenario),
                        duration=args.duration)
    print(f"method: {plan.method}   duration: {plan.duration:.3f} s "
          f"(thesis t_dur {plan.t_dur:.3f} s)")
    print(f"build + solve: {plan.build_ms + plan.solve_ms:.2f} ms "
          f"({plan.solves} OSQP solve(s); whole call {plan.total_ms:.2f} ms)")
    if not plan.success:
        print(f"no plan: {plan.message}", file=sys.stderr)
        return 1
    print(f"largest FOV violation along the plan: {plan.max_fov_violation_px:.2f} px "
          f"(pad centre outside the image border; 0 = always inside)")
    print(plan.message)
    table = plan_table(plan, camera, pad[0:3])
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(out, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.9g")
    print(f"wrote {out} ({len(table)} rows at {SAMPLE_RATE_HZ:.0f} Hz)")
    return 0
