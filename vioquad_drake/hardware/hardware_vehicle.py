"""`HardwareVehicle`: `MavlinkVehicle` plus a render-only world, wired as one Diagram with
SimVehicle's port names, so that a scenario swaps one for the other.

Outputs: `imu`, `fcu_state`, `vehicle_status`, `true_state`, `gear_contact`, `rotor_thrusts`,
`barometer` and `rangefinder` (PX4's ALTITUDE and DISTANCE_SENSOR, always: valid 0 while PX4
sends none, whatever `sensors.barometer` and `sensors.rangefinder` say),
`query_object` (the render world, posed from `true_state`), `true_pad_state` (the scenario's
pad), and the camera images: rendered from the render world in SITL, from the camera drivers
(vehicle.mavlink.cameras) on hardware. Inputs: `control`, `vehicle_command`, `state_estimate`,
`vio_status`.

The link is opened by `vioquad fly` and handed to the assembly (`stack.build.build_diagram(...,
link=...)`); building a `mavlink` scenario without one is refused, so that nothing ever talks to
a flight controller by accident.
"""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.hardware.mavlink_vehicle import LatchConfig, MavlinkVehicle
from vioquad_drake.vehicle.render_world import RenderWorld

_CORE_OUTPUTS = ("imu", "imu_time", "fcu_state", "vehicle_status", "true_state", "gear_contact",
                 "rotor_thrusts", "barometer", "rangefinder")


def fcu_origin(vehicle, rest_height: float) -> np.ndarray:
    """PX4's local origin in W: the configured one (`vehicle`: VehicleConfig), or the vehicle's
    resting CoM at vehicle.initial_position (where PX4 booted and initialised its EKF)."""
    configured = vehicle.mavlink.fcu_origin
    if configured:
        if len(configured) != 3:
            raise ScenarioError(f"key 'vehicle.mavlink.fcu_origin': expected [] or 3 values, "
                                f"got {len(configured)}")
        return np.asarray(configured, dtype=float)
    p = vehicle.initial_position
    return np.array([p[0], p[1], p[2] if len(p) == 3 else rest_height])


class HardwareVehicle(Diagram):
    """Sections as SimVehicle's (`vehicle`, `world`, `pad`, `sensors`, `faults`, `seed`) and the
    open `link` (MavlinkLink). In SITL the cameras of `sensors` are rendered from the peer's
    truth; on hardware the drivers of vehicle.mavlink.cameras give them."""

    def __init__(self, vehicle, world, pad, sensors, link, faults=None, seed: int = 0,
                 diagnostics=None):
        super().__init__()
        mc = vehicle.mavlink
        builder = DiagramBuilder()
        # The cameras only (in SITL the IMU is the peer's HIGHRES_IMU).
        render = builder.AddNamedSystem("render_world", RenderWorld(
            vehicle, world, pad, sensors=sensors if mc.sitl else None, faults=faults, seed=seed))
        self.params = render.params
        self.render_world = render
        self.camera_models = render.camera_models
        latch = LatchConfig(fcu_origin_W=fcu_origin(vehicle, render.params.rest_height),
                            max_rotor_thrust=render.params.max_rotor_thrust,
                            rest_height=render.params.rest_height,
                            ground_height=render.ground_height,
                            highest_surface=render.highest_surface())
        imu_rate = sensors.imu.rate_hz
        core = builder.AddNamedSystem("mavlink", MavlinkVehicle(mc, link, latch, imu_rate,
                                                                diagnostics=diagnostics))
        self.core = core
        builder.Connect(core.GetOutputPort("true_state"), render.GetInputPort("state"))
        for name in ("control", "vehicle_command", "state_estimate", "vio_status", "pad_estimate"):
            builder.ExportInput(core.GetInputPort(name), name)
        drivers = {}
        # The stereo pair as calibrated (Kalibr or the D435i): the VIO's rig (build.py).
        self.calibrated_stereo = None
        if not mc.sitl and mc.cameras.enabled():
            from vioquad_drake.hardware.camera_drivers import add_camera_drivers
            clock = lambda: link.now() - core.epoch  # noqa: E731  (the diagram's clock)
            drivers, self.calibrated_stereo = add_camera_drivers(builder, mc.cameras, sensors,
                                                                 clock)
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
