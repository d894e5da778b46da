"""The `mavlink` vehicle of a scenario: `MavlinkVehicle` plus a render-only world, wired as one
Diagram with SimVehicle's port names, and its diagram_builder factories.

Outputs: `imu`, `fcu_state`, `vehicle_status`, `true_state`, `gear_contact`, `rotor_thrusts`,
`query_object` (the render world, posed from `true_state`), `true_pad_state` (the scenario's
pad), and the camera images: rendered from the render world in SITL, from the camera drivers
(vehicle.mavlink.cameras) on hardware. Inputs: `control`, `vehicle_command`, `state_estimate`.

The link is opened by `vioquad fly` and handed to the factory through `link_session`; building a
`mavlink` scenario anywhere else (e.g. `vioquad sim`) is refused, so that nothing ever talks to a
flight controller by accident.
"""

import contextlib
import contextvars

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from vioquad_drake.hardware.mavlink_vehicle import LatchConfig, MavlinkVehicle
from vioquad_drake.vehicle.render_world import RenderWorld
from vioquad_drake.config.loader import ScenarioError

_ACTIVE_LINK = contextvars.ContextVar("vioquad_mavlink_link", default=None)
_CORE_OUTPUTS = ("imu", "imu_time", "fcu_state", "vehicle_status", "true_state", "gear_contact",
                 "rotor_thrusts")


@contextlib.contextmanager
def link_session(link):
    """Within this block, building a `mavlink` scenario uses `link`."""
    token = _ACTIVE_LINK.set(link)
    try:
        yield link
    finally:
        _ACTIVE_LINK.reset(token)


def fcu_origin(scenario, rest_height: float) -> np.ndarray:
    """PX4's local origin in W: the configured one, or the vehicle's resting CoM at
    vehicle.initial_position (where PX4 booted and initialised its EKF)."""
    configured = scenario.vehicle.mavlink.fcu_origin
    if configured:
        if len(configured) != 3:
            raise ScenarioError(f"key 'vehicle.mavlink.fcu_origin': expected [] or 3 values, "
                                f"got {len(configured)}")
        return np.asarray(configured, dtype=float)
    p = scenario.vehicle.initial_position
    return np.array([p[0], p[1], p[2] if len(p) == 3 else rest_height])


class HardwareVehicle(Diagram):
    def __init__(self, scenario, link, add_sensors=None):
        super().__init__()
        mc = scenario.vehicle.mavlink
        builder = DiagramBuilder()
        render = builder.AddNamedSystem("render_world", RenderWorld(
            scenario, add_sensors=add_sensors if mc.sitl else None))
        self.params = render.params
        self.render_world = render
        self.camera_models = getattr(render, "camera_models", {})
        latch = LatchConfig(fcu_origin_W=fcu_origin(scenario, render.params.rest_height),
                            max_rotor_thrust=render.params.max_rotor_thrust,
                            rest_height=render.params.rest_height,
                            ground_height=render.ground_height,
                            highest_surface=render.highest_surface())
        imu_rate = scenario.sensors.imu.rate_hz
        core = builder.AddNamedSystem("mavlink", MavlinkVehicle(mc, link, latch, imu_rate))
        self.core = core
        builder.Connect(core.GetOutputPort("true_state"), render.GetInputPort("state"))
        for name in ("control", "vehicle_command", "state_estimate"):
            builder.ExportInput(core.GetInputPort(name), name)
        drivers = {}
        if not mc.sitl and mc.cameras.enabled():
            from vioquad_drake.hardware.camera_drivers import add_camera_drivers
            clock = lambda: link.now() - core.epoch  # noqa: E731  (the diagram's clock)
            drivers = add_camera_drivers(builder, scenario, clock)
        for name in _CORE_OUTPUTS:
            # A camera with its own IMU (the D435i) feeds `imu`; PX4's is then `fcu_imu`.
            builder.ExportOutput(core.GetOutputPort(name),
                                 f"fcu_{name}" if name in drivers else name)
        for name, port in drivers.items():
            builder.ExportOutput(port, name)
        exported = set(_CORE_OUTPUTS) | set(drivers)
        for i in range(render.num_output_ports()):     # query_object, true_pad_state, images
            port = render.get_output_port(i)
            if port.get_name() not in exported:
                builder.ExportOutput(port, port.get_name())
        builder.BuildInto(self)


def make_mavlink_vehicle(w):
    link = _ACTIVE_LINK.get()
    if link is None:
        raise ScenarioError("key 'vehicle.kind': 'mavlink' talks to a flight controller and "
                            "runs only under `vioquad fly`; use kind 'sim' for `vioquad sim`")
    vehicle = w.builder.AddNamedSystem("vehicle", HardwareVehicle(
        w.scenario, link, add_sensors=_sensor_factory()))
    w.vehicle, w.params = vehicle, vehicle.params
    w.true_state = vehicle.GetOutputPort("true_state")
    w.systems["mavlink"] = vehicle.core

    def connect_estimate(w):
        # PX4 gets our estimate as external vision, unless the estimate is PX4's own.
        if w.state_estimate is not None and w.scenario.estimator.kind != "fcu":
            w.builder.Connect(w.state_estimate, vehicle.GetInputPort("state_estimate"))
    w.after_build.append(connect_estimate)


def make_fcu_estimator(w):
    if w.vehicle is None or not w.vehicle.HasOutputPort("fcu_state"):
        raise ScenarioError("key 'estimator.kind': 'fcu' needs vehicle.kind 'mavlink'")
    w.state_estimate = w.vehicle.GetOutputPort("fcu_state")


def _sensor_factory():
    """The rendered cameras of the sensors component (not its IMU: in SITL the IMU is the
    peer's HIGHRES_IMU), posed on the render world's body."""
    try:
        from vioquad_drake.vehicle import sensors
    except ImportError:
        return None

    def add_cameras(builder, render_world, scenario):
        render_world.camera_models = sensors.add_cameras(builder, render_world, scenario)
    return add_cameras
