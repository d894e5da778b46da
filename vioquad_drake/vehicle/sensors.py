"""The simulated vehicle's sensors, wired inside `SimVehicle`: the down camera, the forward
stereo pair, the IMU, the barometer and the downward rangefinder (`add_sensors`, from the
scenario's `sensors` and `faults` sections).

Cameras are Drake `RgbdSensor`s on the body, rendered by one engine with the world's lights
(`sensors.render_engine`: RenderEngineGl where a display can be had, else RenderEngineVtk;
vehicle/render_engine.py); only the colour image is rendered (a `ZeroOrderHold` samples it at
the camera's fps from `capture_offset`; depth and label images are never evaluated, nothing
goes to LCM). A camera whose CameraConfig has `output_delay` > 0 is an `RgbdSensorAsync`
instead (rendered on a C++ worker thread without the GIL; its image appears output_delay
after capture, its `_image_time` is the capture time); VTK's EGL contexts crash when two such
workers render at once, so with VTK at most one camera may be async.

Exported ports (SimVehicle):
- `down_image`, `stereo_left_image`, `stereo_right_image`: `ImageRgba8U`;
- `down_image_time`, `stereo_left_image_time`, `stereo_right_image_time` (1): the capture time
  of the image now on the port, s (before the first frame: -1, and the image is empty, 0 x 0);
- `imu` (6): [specific force a_B, omega_B] with noise, `imu_time` (1): its sample time,
  `imu_bias` (6): the true bias in that sample (truth, for logs and EuRoC ground truth);
- `barometer` (2): [altitude m, valid] (vehicle/barometer.py), `rangefinder` (2): [range m along
  the body's -z to the ground or the pad, valid] (vehicle/rangefinder.py), both from
  `true_state` and the pad's true state, with noise from their own RandomSources.
A disabled sensor has no ports. `add_sensors` and `add_cameras` return the `CameraModel` of each
enabled camera by "down", "stereo_left", "stereo_right" (SimVehicle keeps it as
`camera_models`). Camera faults (dropped frames, blur, noise, and tag occlusions of the down
camera) are applied here, in the sensor path, so every consumer sees the same faulty frames.
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.geometry import ColorRenderCamera, RenderCameraCore
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import RandomSource, ZeroOrderHold
from pydrake.systems.sensors import (Accelerometer, Gyroscope, ImageRgba8U, RgbdSensor,
                                     RgbdSensorAsync)

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.sample_times import capture_stamp, sample_period
from vioquad_drake.vehicle import barometer, rangefinder
from vioquad_drake.vehicle.camera_configs import enabled_cameras, right_camera_config
from vioquad_drake.vehicle.image_faults import FaultyFrameSampler, faults_active
from vioquad_drake.vehicle.imu_integrator import ImuIntegrator
from vioquad_drake.vehicle.imu_noise import NOISE_SIZE, ImuNoise
from vioquad_drake.vehicle.measurement_sensors import add_measurement_cameras
from vioquad_drake.vehicle.render_engine import SKY, make_render_engine, resolve_engine

__all__ = ["SKY", "add_altitude_sensors", "add_cameras", "add_imu", "add_sensors",
           "enabled_cameras", "right_camera_config"]


class CaptureTime(LeafSystem):
    """RgbdSensorAsync's image_time (NaN before its first frame) as -1 before the first frame,
    like the synchronous cameras'."""

    def __init__(self):
        super().__init__()
        self._in = self.DeclareVectorInputPort("image_time", 1)
        self.DeclareVectorOutputPort("capture_time", 1, self._calc)

    def _calc(self, context, output):
        t = float(self._in.Eval(context)[0])
        output.SetFromVector([t if np.isfinite(t) else -1.0])


class FrameClock(LeafSystem):
    """The capture time of a sampled camera: the time of its last periodic sample."""

    def __init__(self, period: float, offset: float):
        super().__init__()
        self.DeclareDiscreteState(BasicVector([-1.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period, offset_sec=offset,
            update=lambda context, state: state.set_value([capture_stamp(context.get_time())]))
        self.DeclareVectorOutputPort("image_time", 1, lambda context, out: out.SetFromVector(
            context.get_discrete_state_vector().value()), prerequisites_of_calc={self.xd_ticket()})


def _check_camera(key: str, config):
    if not config.rgb:
        raise ScenarioError(f"key '{key}.rgb': the vehicle's cameras render colour (rgb: true)")
    if config.depth or config.label:
        raise ScenarioError(f"key '{key}': depth and label images are not rendered "
                            "(set depth: false, label: false)")
    if config.fps <= 0:
        raise ScenarioError(f"key '{key}.fps': expected > 0, got {config.fps}")
    if config.output_delay < 0 or config.output_delay >= 1.0 / config.fps:
        raise ScenarioError(f"key '{key}.output_delay': expected 0 (synchronous) or in "
                            f"(0, 1/fps), got {config.output_delay}")


CAMERA_INDEX = {"down": 0, "stereo_left": 1, "stereo_right": 2}


def _add_camera(builder, vehicle, prefix: str, config, async_renderer: str | None,
                faults=None, seed: int = 0):
    occlusions = camera_occlusions(faults, prefix)
    scene_graph = vehicle.scene_graph
    frame_id = vehicle.plant.GetBodyFrameIdOrThrow(vehicle.body.index())
    X_PB = config.X_PB.GetDeterministicValue()
    color, depth = config.MakeCameras()
    if async_renderer is not None:
        core = color.core()
        color = ColorRenderCamera(RenderCameraCore(
            async_renderer, core.intrinsics(), core.clipping(), core.sensor_pose_in_camera_body()),
            False)
        sensor = builder.AddNamedSystem(f"{prefix}_camera", RgbdSensorAsync(
            scene_graph, frame_id, X_PB, config.fps, config.capture_offset, config.output_delay,
            color, None, False))
        builder.Connect(scene_graph.get_query_output_port(), sensor.get_input_port())
        builder.ExportOutput(sensor.GetOutputPort("color_image"), f"{prefix}_image")
        capture = builder.AddNamedSystem(f"{prefix}_capture_time", CaptureTime())
        builder.Connect(sensor.GetOutputPort("image_time"), capture.get_input_port())
        builder.ExportOutput(capture.get_output_port(), f"{prefix}_image_time")
        return
    sensor = builder.AddNamedSystem(f"{prefix}_camera", RgbdSensor(frame_id, X_PB, color, depth))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    period = sample_period(config.fps)      # core/sample_times.py: never just after a step
    if faults is not None and (faults_active(faults) or occlusions):
        sampler = builder.AddNamedSystem(f"{prefix}_frames", FaultyFrameSampler(
            period, config.capture_offset, faults, seed, CAMERA_INDEX[prefix], occlusions))
        builder.Connect(sensor.color_image_output_port(), sampler.get_input_port())
        builder.ExportOutput(sampler.GetOutputPort("image"), f"{prefix}_image")
        builder.ExportOutput(sampler.GetOutputPort("image_time"), f"{prefix}_image_time")
        return
    # Before the first capture the port holds an empty (0 x 0) image, as RgbdSensorAsync's.
    hold = builder.AddNamedSystem(f"{prefix}_frames", ZeroOrderHold(
        period, AbstractValue.Make(ImageRgba8U()), offset_sec=config.capture_offset))
    builder.Connect(sensor.color_image_output_port(), hold.get_input_port())
    clock = builder.AddNamedSystem(f"{prefix}_clock", FrameClock(period, config.capture_offset))
    builder.ExportOutput(hold.get_output_port(), f"{prefix}_image")
    builder.ExportOutput(clock.get_output_port(), f"{prefix}_image_time")


def camera_occlusions(faults, prefix: str) -> list:
    """(start, end) capture-time intervals in which the camera sees nothing of the pad: the
    `faults.tag_occlusions` of the down camera (the one that sees the pad)."""
    if faults is None or prefix != "down":
        return []
    return [(float(o.start), float(o.end)) for o in faults.tag_occlusions]


def add_cameras(builder, vehicle, sensors, faults=None, seed: int = 0) -> dict:
    """The cameras `sensors` (SensorsConfig) enables, with `faults` (FaultsConfig) applied;
    returns their CameraModels by port prefix."""
    cameras = enabled_cameras(sensors)
    keys = {"down": "sensors.down_camera", "stereo_left": "sensors.stereo.camera",
            "stereo_right": "sensors.stereo.camera"}
    for prefix, config in cameras.items():
        _check_camera(keys[prefix], config)
    asynchronous = [p for p, c in cameras.items() if c.output_delay > 0]
    engine = resolve_engine(sensors.render_engine) if cameras else None
    if engine == "vtk" and len(asynchronous) > 1:
        raise ScenarioError(f"key '{keys[asynchronous[1]]}.output_delay': with VTK only one "
                            "camera may render asynchronously (its EGL contexts crash with two "
                            f"workers); asynchronous now: {asynchronous}")
    scene_graph = vehicle.scene_graph
    for prefix, config in cameras.items():
        renderer = None
        if prefix in asynchronous:
            renderer = f"{config.renderer_name}_{prefix}_async"
        for name in [config.renderer_name] if renderer is None else [renderer]:
            if not scene_graph.HasRenderer(name):
                scene_graph.AddRenderer(name, make_render_engine(engine))
        if renderer is not None and faults is not None and (
                faults_active(faults) or camera_occlusions(faults, prefix)):
            raise ScenarioError(f"key '{keys[prefix]}.output_delay': camera faults need "
                                "synchronous cameras (output_delay 0)")
        _add_camera(builder, vehicle, prefix, config, renderer, faults, seed)
    return {prefix: CameraModel.from_camera_config(config) for prefix, config in cameras.items()}


def add_imu(builder, vehicle, config, bias_step=None):
    """The IMU (`config`: ImuConfig) on the vehicle's body, with `bias_step` (the faults'
    ImuBiasStep, or None) applied; its vibration model reads SimVehicle's motors (connected
    always: a diagram's wiring does not depend on `vibration.enabled`)."""
    plant, body = vehicle.plant, vehicle.body
    gravity = plant.gravity_field().gravity_vector()
    accel = builder.AddNamedSystem("accelerometer", Accelerometer(body, RigidTransform(), gravity))
    gyro = builder.AddNamedSystem("gyroscope", Gyroscope(body, RigidTransform()))
    for sensor in (accel, gyro):
        builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        builder.Connect(plant.get_body_spatial_velocities_output_port(),
                        sensor.get_body_velocities_input_port())
    builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                    accel.get_body_accelerations_input_port())
    random = builder.AddNamedSystem("imu_random", RandomSource(
        RandomDistribution.kGaussian, NOISE_SIZE, 1.0 / config.rate_hz))
    noise = builder.AddNamedSystem("imu_noise", ImuNoise(
        config, bias_step, thrust_coefficient=vehicle.params.thrust_coefficient,
        hover_thrust=vehicle.params.hover_rotor_thrust))
    builder.Connect(accel.get_measurement_output_port(), noise.GetInputPort("accel"))
    builder.Connect(gyro.get_measurement_output_port(), noise.GetInputPort("gyro"))
    builder.Connect(random.get_output_port(), noise.GetInputPort("noise"))
    builder.Connect(vehicle.motors.get_output_port(), noise.GetInputPort("rotor_thrusts"))
    if config.sampling == "mean":
        # the running integrals at the plant's step, whose means ImuNoise samples
        integrator = builder.AddNamedSystem("imu_integrator", ImuIntegrator(plant.time_step()))
        builder.Connect(accel.get_measurement_output_port(), integrator.GetInputPort("accel"))
        builder.Connect(gyro.get_measurement_output_port(), integrator.GetInputPort("gyro"))
        builder.Connect(integrator.GetOutputPort("integral"), noise.GetInputPort("integral"))
    for name in ("imu", "imu_time", "imu_bias"):
        builder.ExportOutput(noise.GetOutputPort(name), name)


def add_altitude_sensors(builder, vehicle, sensors):
    """The barometer and the rangefinder `sensors` (SensorsConfig) enables, on SimVehicle's
    `true_state` and `true_pad_state` systems (the pad's pose and top height, moving or not)."""
    kinds = (("barometer", sensors.barometer, barometer.Barometer, barometer.NOISE_SIZE),
             ("rangefinder", sensors.rangefinder, rangefinder.Rangefinder, rangefinder.NOISE_SIZE))
    kinds = [k for k in kinds if k[1].enabled]
    if not kinds:
        return
    true_state = builder.GetSubsystemByName("true_state").GetOutputPort("true_state")
    pad_state = builder.GetSubsystemByName("true_pad_state").get_output_port()
    for name, config, system, noise_size in kinds:
        # Added after the IMU's: SetRandomContext seeds the IMU's noise as before.
        random = builder.AddNamedSystem(f"{name}_random", RandomSource(
            RandomDistribution.kGaussian, noise_size, 1.0 / config.rate_hz))
        sensor = builder.AddNamedSystem(name, system(config, vehicle.world.pad_config.size))
        builder.Connect(true_state, sensor.GetInputPort("true_state"))
        builder.Connect(pad_state, sensor.GetInputPort("pad_state"))
        builder.Connect(random.get_output_port(), sensor.GetInputPort("noise"))
        builder.ExportOutput(sensor.GetOutputPort(name), name)


def add_sensors(builder, vehicle, sensors, faults=None, seed: int = 0,
                world_config=None) -> dict:
    """SimVehicle's cameras, IMU, barometer and rangefinder as `sensors` (SensorsConfig)
    enables them, with `faults`
    (FaultsConfig or None); returns the cameras' CameraModels by port prefix. With
    `sensors.model` measurement the cameras are measurement_sensors' (nothing rendered; they
    need the `world_config`, WorldConfig)."""
    if sensors.model == "measurement":
        models = add_measurement_cameras(builder, vehicle, sensors, world_config, faults, seed)
    else:
        models = add_cameras(builder, vehicle, sensors, faults, seed)
    if sensors.imu.enabled:
        add_imu(builder, vehicle, sensors.imu, faults.imu_bias_step if faults is not None else None)
    add_altitude_sensors(builder, vehicle, sensors)
    return models
