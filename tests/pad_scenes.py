"""Helpers of the pad-estimator tests: camera poses over the rendered pad and small diagrams
that drive the rendered world with scripted motion."""

import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.pose_renderer import add_camera_world, body_state, camera_only_sensors

R_DOWN = RotationMatrix(RollPitchYaw(math.pi, 0.0, 0.0))   # optical axis straight down


def make_scenario(**pad_estimator):
    scenario = Scenario()
    scenario.sensors = camera_only_sensors(scenario.sensors)
    for key, value in pad_estimator.items():
        setattr(scenario.pad_estimator, key, value)
    return scenario


def camera_over_pad(X_WA, K, height, tilt=0.0, azimuth=0.0, yaw=0.0, pixel=None):
    """X_WC with the camera `height` above the pad plane, its optical axis `tilt` from straight
    down (tilted about the horizontal axis at `azimuth`), turned `yaw` about the vertical, and
    placed so that the pad centre appears at `pixel` (default: the principal point)."""
    axis = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    R = (RotationMatrix(AngleAxis(tilt, axis)) @ RotationMatrix.MakeZRotation(yaw) @ R_DOWN)
    u, v = pixel if pixel is not None else (K[0, 2], K[1, 2])
    ray_W = R.matrix() @ np.linalg.solve(K, [u, v, 1.0])
    if ray_W[2] >= 0.0:
        raise ValueError("the pixel's ray does not reach the pad plane")
    s = height / -ray_W[2]
    return RigidTransform(R, X_WA.translation() - s * ray_W)


def yaw_error(R_est, R_true) -> float:
    """Rotation about the pad normal between two pad orientations, rad."""
    E = (R_true.inverse() @ R_est).matrix()
    return math.atan2(E[1, 0], E[0, 0])


class Motion(LeafSystem):
    """A 13-state output from a function of time."""

    def __init__(self, f):
        super().__init__()
        self._f = f
        self.DeclareVectorOutputPort(
            "state", 13, lambda c, o: o.SetFromVector(self._f(c.get_time())))


def estimator_diagram(scenario, render_body_state, estimate_state, estimators):
    """World rendered from `render_body_state(t)` (13), each estimator (from a factory
    f(scenario, camera_model)) fed its images and `estimate_state(t)` (or None: unconnected).
    Returns (diagram, world, [estimators])."""
    from vioquad_drake.estimation.pad.landing_pad_estimator import LandingPadEstimator
    builder = DiagramBuilder()
    world = add_camera_world(builder, scenario.vehicle, scenario.world, scenario.pad,
                             scenario.sensors, faults=scenario.faults, seed=scenario.seed)
    camera = world.camera_models["down"]
    render = builder.AddSystem(Motion(render_body_state))
    builder.Connect(render.get_output_port(), world.GetInputPort("state"))
    state = builder.AddSystem(Motion(estimate_state)) if estimate_state is not None else None
    systems = []
    for make in estimators:
        est = builder.AddSystem(make(scenario, camera) if make is not None
                                else LandingPadEstimator.from_configs(scenario.pad_estimator, scenario.pad, camera))
        builder.Connect(world.GetOutputPort("down_image"), est.GetInputPort("down_image"))
        builder.Connect(world.GetOutputPort("down_image_time"), est.GetInputPort("down_image_time"))
        if state is not None:
            builder.Connect(state.get_output_port(), est.GetInputPort("state_estimate"))
        systems.append(est)
    return builder.Build(), world, systems


def hover_state(X_WB):
    x = body_state(X_WB)
    return lambda t: x
