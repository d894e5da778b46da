"""The scenario: every choice of a run, as dataclasses read with Drake's `yaml_load_typed`.

Defaults are the thesis's own values where it has them. Angles are radians,
except inside Drake's own schema types (`CameraConfig` poses take `!Rpy {deg: ...}`).
Each component owns one section; `load_scenario` checks keys, types and ranges and raises
`ScenarioError` with one line naming the file, the key and what was expected.
"""


import dataclasses
import math
from pathlib import Path


import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.sensors import CameraConfig

from vioquad_drake.config.imu_vibration_config import ImuVibrationConfig
from vioquad_drake.config.loader import ScenarioError, field, list_default, load_typed
from vioquad_drake.config.mavlink_config import HardwareCamerasConfig, MavlinkConfig
from vioquad_drake.config.vio_config import VioConfig
from vioquad_drake.config.measurement_config import MeasurementConfig
from vioquad_drake.config.mission_config import MissionConfig
from vioquad_drake.config.planner_config import PlannerConfig, planner_half_angles
from vioquad_drake.config.wind_config import AeroConfig, WindConfig
from vioquad_drake.core.paths import ScenarioNotFound, find_scenario
from vioquad_drake.core.port_types import IMU_SAMPLING

__all__ = ["Scenario", "load_scenario", "ScenarioError", "dump_scenario", "MavlinkConfig",
           "HardwareCamerasConfig", "PlannerConfig", "MissionConfig"]


_vec = list_default


# ---- vehicle --------------------------------------------------------------------------------

@dataclasses.dataclass
class RotorConfig:
    """The four rotors of the simulated vehicle (their positions come from the model)."""
    max_thrust: float = field(7.0, min=0.1, doc="thrust limit of each rotor, N (iris: 5.84e-6 "
                                                "* 1100^2); sets tau_max")
    moment_ratio: float = field(0.016, min=0.0, doc="reaction torque / thrust, m")
    spin: list[float] = field(default_factory=_vec(-1.0, -1.0, 1.0, 1.0), length=4,
                              doc="sign of each rotor's reaction torque about +z (CCW = -1)")
    time_constant: float = field(0.03, min=0.001, max=1.0, doc="first-order motor lag, s")
    thrust_coefficient: float = field(5.84e-6, min=1e-9, doc="thrust / rotor speed^2, "
                                      "N/(rad/s)^2 (PX4's Gazebo iris motorConstant)")


@dataclasses.dataclass
class RateControllerConfig:
    """PX4-like body-rate PID; gains act on angular acceleration (rad/s^2 per rad/s)."""
    rate_hz: float = field(500.0, min=50.0, max=2000.0, doc="loop rate of the PID and mixer, Hz")
    kp: list[float] = field(default_factory=_vec(18.0, 18.0, 8.0), length=3, min=0.0,
                            doc="proportional gain per body axis (x, y, z), 1/s")
    ki: list[float] = field(default_factory=_vec(6.0, 6.0, 2.0), length=3, min=0.0,
                            doc="integral gain per body axis, 1/s^2")
    kd: list[float] = field(default_factory=_vec(0.05, 0.05, 0.0), length=3, min=0.0,
                            doc="derivative gain per body axis, on the filtered measured rate")
    integrator_limit: float = field(1.0, min=0.0, doc="|integral of rate error|, rad")
    derivative_cutoff_hz: float = field(40.0, min=1.0, doc="low-pass of the rate derivative, Hz")


@dataclasses.dataclass
class VehicleConfig:
    kind: str = field("sim", choices=("sim", "mavlink"),
                      doc="sim: the simulated vehicle; mavlink: PX4 (vioquad fly only)")
    model: str = field("package://vioquad_models/quadrotor.sdf",
                       doc="the vehicle's SDF (package vioquad_models is models/)")
    time_step: float = field(0.002, min=1e-4, max=0.01, doc="MultibodyPlant discrete step, s")
    initial_position: list[float] = field(
        default_factory=_vec(0.0, 0.0), doc="x, y on the ground (z from the gear); or x, y, z")
    initial_yaw: float = field(0.0, doc="start yaw in W (also the VIO's initial yaw), rad")
    initial_velocity: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                                          doc="not read: every run starts at rest")
    rotors: RotorConfig = field(default_factory=RotorConfig, doc="rotor limits and motor lag")
    rate_controller: RateControllerConfig = field(default_factory=RateControllerConfig,
                                                  doc="the simulated body-rate loop")
    wind: WindConfig = field(default_factory=WindConfig, doc="the air the simulated vehicle "
                             "flies in: mean velocity and turbulence")
    aero: AeroConfig = field(default_factory=AeroConfig, doc="drag of the simulated vehicle")
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig, doc="the link to PX4")


# ---- sensors --------------------------------------------------------------------------------

def _transform(rpy_deg, xyz) -> Transform:
    return Transform(RigidTransform(RollPitchYaw(np.radians(rpy_deg)), list(xyz)))


def default_down_camera() -> CameraConfig:
    # R_BC = [[0,-1,0],[-1,0,0],[0,0,-1]]: image up = body forward, looking down.
    return CameraConfig(name="down_camera", width=640, height=480,
                        focal=CameraConfig.FocalLength(x=317.07, y=317.07), fps=30.0,
                        clipping_near=0.02, clipping_far=50.0,
                        X_PB=_transform([180.0, 0.0, -90.0], [0.0, 0.0, -0.05]),
                        rgb=True, depth=False, label=False)


def default_stereo_camera() -> CameraConfig:
    # The left camera; the right one is `baseline` along the left camera's +x.
    fx = 376.0 / math.tan(math.radians(40.0))
    return CameraConfig(name="stereo_left", width=752, height=480,
                        focal=CameraConfig.FocalLength(x=fx, y=fx), fps=20.0,
                        clipping_near=0.05, clipping_far=100.0,
                        X_PB=_transform([-90.0, 0.0, -90.0], [0.1, 0.055, 0.0]),
                        rgb=True, depth=False, label=False)


@dataclasses.dataclass
class StereoConfig:
    enabled: bool = field(True, doc="the forward stereo pair (the VIO needs it)")
    camera: CameraConfig = field(default_factory=default_stereo_camera,
                                 doc="the left camera; the right one is `baseline` along its +x")
    baseline: float = field(0.11, min=0.01, max=1.0, doc="between the optical centres, m")


@dataclasses.dataclass
class ImuConfig:
    enabled: bool = field(True, doc="the simulated IMU (the VIO needs it)")
    rate_hz: float = field(200.0, min=10.0, max=2000.0,
                           doc="sample rate; the VIO and the state-source switch run at it, Hz")
    sampling: str = field("mean", choices=list(IMU_SAMPLING),
                          doc="what a sample is, for the simulated IMU and for the VIO that "
                              "integrates it: mean: the mean over its period, as an IMU's "
                              "anti-alias filter and decimation give (an impact's velocity "
                              "change is kept whole); point: the value at the sample instant "
                              "(a real IMU's raw readings, e.g. the D435i's)")
    gyro_noise_density: float = field(1.7e-4, min=0.0, doc="rad/s/sqrt(Hz)")
    accel_noise_density: float = field(2.0e-3, min=0.0, doc="m/s^2/sqrt(Hz)")
    gyro_random_walk: float = field(1.9e-5, min=0.0, doc="gyro bias random walk, rad/s^2/sqrt(Hz)")
    accel_random_walk: float = field(3.0e-3, min=0.0, doc="accel bias random walk, m/s^3/sqrt(Hz)")
    bias_walk: bool = field(True, doc="biases random-walk (false: constant at the initial ones)")
    accel_bias_initial: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                                            doc="turn-on accelerometer bias, m/s^2")
    gyro_bias_initial: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                                           doc="turn-on gyro bias, rad/s")
    vibration: ImuVibrationConfig = field(default_factory=ImuVibrationConfig,
                                          doc="rotor vibration, filtered and aliased")


@dataclasses.dataclass
class BarometerConfig:
    """A MS5611-class barometer's pressure altitude (vehicle/barometer.py)."""
    enabled: bool = field(True, doc="the simulated barometer (port `barometer`)")
    rate_hz: float = field(50.0, min=1.0, max=1000.0, doc="sample rate, Hz")
    noise_std: float = field(0.1, min=0.0, max=10.0, doc="white noise per sample, m (MS5611 "
                             "at its finest oversampling: about 0.1 m RMS)")
    drift: float = field(0.02, min=0.0, max=1.0, doc="random walk of the offset, m/sqrt(s) "
                         "(weather and self-heating: about 1 m in an hour)")
    ground_effect: bool = field(False, doc="rotor wash near the surface reads low")
    ground_effect_height: float = field(0.5, min=0.01, max=10.0, doc="height above the surface "
                                        "below which the wash reaches the baro (~2 rotor "
                                        "diameters; PX4's EKF2_GND_MAX_HGT), m")
    ground_effect_max: float = field(0.3, min=0.0, max=10.0,
                                     doc="the error on the surface, m (altitude reads low)")


@dataclasses.dataclass
class RangefinderConfig:
    """A downward single-point lidar (TFmini-S class) on the body's -z (vehicle/rangefinder.py)."""
    enabled: bool = field(True, doc="the simulated rangefinder (port `rangefinder`)")
    rate_hz: float = field(20.0, min=1.0, max=1000.0, doc="sample rate, Hz")
    min_range: float = field(0.1, min=0.0, max=100.0, doc="shorter returns are invalid, m")
    max_range: float = field(8.0, min=0.05, max=200.0, doc="longer returns are invalid, m")
    noise_std: float = field(0.02, min=0.0, max=1.0, doc="a of the noise std a + b range, m")
    noise_per_metre: float = field(0.01, min=0.0, max=1.0, doc="b of the noise std, m/m")
    max_tilt: float = field(math.radians(30.0), min=0.0, max=math.pi / 2,
                            doc="beam angle from vertical beyond which returns are invalid, "
                                "rad (30 deg)")
    beam_half_angle: float = field(math.radians(1.0), min=0.0, max=0.5,
                                   doc="half-angle of the beam's cone, rad (1 deg: a "
                                       "TFmini-S's 2 deg field of view)")
    dropout_fraction: float = field(0.01, min=0.0, max=1.0, doc="returns lost at random")
    edge_dropout_probability: float = field(0.5, min=0.0, max=1.0,
                                            doc="a return whose footprint straddles the pad's "
                                                "edge is lost with this probability")


@dataclasses.dataclass
class SensorsConfig:
    down_camera_enabled: bool = field(True, doc="the down camera (search_and_land needs it)")
    down_camera: CameraConfig = field(default_factory=default_down_camera,
                                      doc="looking down, image up = body forward")
    stereo: StereoConfig = field(default_factory=StereoConfig, doc="the forward stereo pair")
    imu: ImuConfig = field(default_factory=ImuConfig, doc="the IMU at the body origin")
    barometer: BarometerConfig = field(default_factory=BarometerConfig,
                                       doc="pressure altitude, independent of the cameras")
    rangefinder: RangefinderConfig = field(default_factory=RangefinderConfig,
                                           doc="downward range to the ground or the pad")
    render_engine: str = field("auto", choices=("auto", "gl", "vtk"),
                               doc="auto: RenderEngineGl where an X display can be had ($DISPLAY, "
                                   "or Xvfb started for the run), else RenderEngineVtk; gl: "
                                   "RenderEngineGl or an error; vtk: RenderEngineVtk")
    model: str = field("rendered", choices=("rendered", "measurement"),
                       doc="rendered: images for the VIO and the tag detector; measurement: "
                           "no rendering, feature tracks and tag corners (campaigns; a "
                           "simulated vehicle or a SITL peer's truth)")
    measurement: MeasurementConfig = field(default_factory=MeasurementConfig,
                                           doc="the error model of sensors.model measurement")


# ---- world and pad ----------------------------------------------------------------------------

@dataclasses.dataclass
class PadMotionConfig:
    kind: str = field("still", choices=("still", "line", "circle"),
                      doc="still, back and forth on a line, or round a circle")
    speed: float = field(0.3, min=0.0, max=5.0, doc="cruise speed along the path, m/s")
    extent: float = field(1.0, min=0.0, doc="half-length of the line or radius of the circle, m")
    heading: float = field(0.0, doc="direction of the line in W (circle: start angle), rad")
    turn_accel: float = field(0.5, min=0.01, max=20.0,
                              doc="line: deceleration at the ends; circle: the start, m/s^2")
    platform_height: float = field(0.10, min=0.01, max=1.0,
                                   doc="height of a moving pad's platform, m")


@dataclasses.dataclass
class PadConfig:
    position: list[float] = field(default_factory=_vec(4.0, 4.0, 0.0), length=3,
                                  doc="centre of the pad (moving: of its path) in W, m")
    yaw: float = field(1.2, doc="yaw of the pad frame A in W, rad")
    size: float = field(1.0, min=0.05, max=10.0, doc="side of the square pad, m")
    layout: str = field("package://vioquad_models/landing_pad/pad_layout.yaml",
                        doc="the pad's tags (ids, sizes, places) and texture")
    motion: PadMotionConfig = field(default_factory=PadMotionConfig, doc="a moving pad's path")


@dataclasses.dataclass
class WorldConfig:
    textured: bool = field(True, doc="textured ground and walls (false: a plain ground)")
    obstacles: bool = field(True, doc="boxes and poles around the flight area")


@dataclasses.dataclass
class SearchConfig:
    x_range: list[float] = field(default_factory=_vec(0.0, 4.0), length=2,
                                 doc="x extent of the lawnmower's lines in W, m")
    y_lines: list[float] = field(default_factory=_vec(0.0, 1.0, 2.0, 3.0, 4.0),
                                 doc="y of each line, flown in order, alternating direction, m")
    altitude: float = field(1.5, min=0.3, max=20.0, doc="search height in W, m")
    speed: float = field(1.0, min=0.1, max=5.0, doc="cruise speed along the lines, m/s")
    repeats: int = field(1, min=0, max=10, doc="extra passes before abort if no pad is found")


# ---- planning and control -----------------------------------------------------------------------

@dataclasses.dataclass
class PampcConfig:
    """Weights are per squared residual, scaled by exp(-i/N) along the horizon."""
    horizon: int = field(20, min=2, max=200, doc="N, steps of the prediction horizon")
    dt: float = field(0.1, min=0.005, max=1.0, doc="step of the horizon, s")
    rate_hz: float = field(50.0, min=1.0, max=1000.0, doc="control rate, Hz")
    iterations: int = field(1, min=1, max=50, doc="real-time iterations per control step "
                            "from the previous solution shifted on (warm)")
    cold_start_iterations: int = field(3, min=1, max=50, doc="real-time iterations of a step "
                                       "without a previous solution (the first, after a failure)")
    w_position: float = field(500.0, min=0.0, doc="on the position error")
    w_quaternion: float = field(100.0, min=0.0, doc="on the attitude (quaternion) error")
    w_velocity: float = field(5.0, min=0.0, doc="on the velocity error")
    w_perception: float = field(100.0, min=0.0, doc="on the pad centre's normalised image "
                                "offset; landing with the pad seen only (mpc: 0)")
    w_tau: float = field(1.0, min=0.0, doc="on tau - tau_d")
    w_omega_xy: float = field(15.0, min=0.0, doc="on the roll and pitch rate errors")
    w_omega_z: float = field(1.0, min=0.0, doc="on the yaw rate error")
    tau_min: float = field(2.0, min=0.0, doc="least thrust (the most: tau_max), m/s^2")
    omega_xy_max: float = field(3.0, min=0.1, doc="|roll and pitch rate| bound, rad/s")
    omega_z_max: float = field(1.0, min=0.1, doc="|yaw rate| bound, rad/s")
    disturbance_time_constant: float = field(
        0.5, min=0.0, max=10.0, doc="s; > 0: estimate a constant acceleration disturbance "
                                    "(wind) and predict with it (offset-free MPC); 0: off")


@dataclasses.dataclass
class GeometricConfig:
    rate_hz: float = field(100.0, min=10.0, max=1000.0, doc="control rate, Hz")
    kp: list[float] = field(default_factory=_vec(10.0, 10.0, 12.0), length=3, min=0.0,
                            doc="position gain per W axis, 1/s^2")
    kv: list[float] = field(default_factory=_vec(6.0, 6.0, 7.0), length=3, min=0.0,
                            doc="velocity gain per W axis, 1/s")
    ki: list[float] = field(default_factory=_vec(3.0, 3.0, 2.0), length=3, min=0.0,
                            doc="position-integral gain per W axis, 1/s^3 (3: a steady wind "
                                "rejected within about 10 s)")
    k_attitude: list[float] = field(default_factory=_vec(9.0, 9.0, 4.0), length=3, min=0.0,
                                    doc="attitude error to body rate per body axis, 1/s")
    integrator_limit: float = field(1.0, min=0.0, doc="|integral of position error|, m s")
    integrator_radius: float = field(0.1, min=0.0, doc="the position error is clipped to "
                                     "this before it is integrated (held at the tilt limit), m")
    integrator_speed: float = field(0.1, min=0.0, doc="integrate an axis while its velocity "
                                    "error is below this (a transient does not wind up), m/s")
    max_tilt: float = field(0.8, min=0.05, max=1.5, doc="largest commanded tilt, rad")
    tau_min: float = field(2.0, min=0.0, doc="least thrust (the most: tau_max), m/s^2")
    omega_xy_max: float = field(3.0, min=0.1, doc="|roll and pitch rate| bound, rad/s")
    omega_z_max: float = field(1.0, min=0.1, doc="|yaw rate| bound, rad/s")


@dataclasses.dataclass
class ControllerConfig:
    kind: str = field("pampc", choices=("pampc", "mpc", "geometric"),
                      doc="pampc; mpc (pampc without perception); geometric (SE(3) tracking)")
    pampc: PampcConfig = field(default_factory=PampcConfig, doc="PAMPC and MPC")
    geometric: GeometricConfig = field(default_factory=GeometricConfig,
                                       doc="the geometric baseline")


# ---- estimation -------------------------------------------------------------------------------

@dataclasses.dataclass
class EstimatorConfig:
    kind: str = field("ground_truth", choices=("vio", "ground_truth", "fcu"),
                      doc="vio: GtsamVio; ground_truth: sim's true_state; fcu: PX4's estimate")
    vio: VioConfig = field(default_factory=VioConfig, doc="GtsamVio's settings")


@dataclasses.dataclass
class PadEstimatorConfig:
    backend: str = field("apriltag3", choices=("apriltag3", "opencv"),
                         doc="AprilTag 3 (pupil-apriltags) or OpenCV's aruco detector")
    filter: str = field("exponential", choices=("exponential", "kalman", "none"),
                        doc="smoothing, constant-velocity Kalman, or the newest fit")
    smoothing_alpha: float = field(0.01, min=0.0, max=1.0, doc="a of s = a x + (1 - a) s at 30 Hz")
    max_normal_angle: float = field(math.pi / 8, min=0.0, max=math.pi / 2,
                                    doc="reject a pad normal this far from world up, rad")
    max_reprojection_px: float = field(3.0, min=0.1, doc="reject a worse PnP fit (RMS), px")
    kalman_accel_std: float = field(0.5, min=0.0, doc="m/s^2, constant-velocity process noise")
    threads: int = field(2, min=1, max=16, doc="AprilTag detector threads")
    smoothing_max_gap: float = field(0.5, min=0.0, max=10.0,
                                     doc="s: the longest gap between detections the rate-aware "
                                         "smoothing weight counts")
    kalman_rotation_std: float = field(0.05, min=0.0, doc="rad/sqrt(s), pad orientation random walk")
    pixel_sigma_floor: float = field(0.3, min=0.01, max=10.0,
                                     doc="px: least corner noise assumed in the PnP covariance")
    min_decimated_tag_px: float = field(12.0, min=2.0, max=200.0,
                                        doc="decimate quad finding while the largest pad tag "
                                            "stays this wide in the decimated image")
    search_decimate: float = field(2.0, choices=(1.0, 1.5, 2.0, 3.0, 4.0),
                                   doc="quad decimation with no distance estimate")
    update_period: float = field(0.01, min=0.001, max=0.1,
                                 doc="s: state-history sampling and new-frame polling")
    history_length: float = field(0.5, min=0.05, max=5.0, doc="s of state estimates kept")
    state_position_std: float = field(0.01, min=0.0, max=10.0,
                                      doc="m: error assumed in the state estimate's position "
                                          "(added to the pad covariance in W)")
    state_attitude_std: float = field(0.005, min=0.0, max=1.0,
                                      doc="rad: error assumed in its attitude (times the range)")


# ---- mission, faults, output ------------------------------------------------------------------

@dataclasses.dataclass
class OcclusionInterval:
    start: float = field(0.0, min=0.0, doc="capture time from which the pad is hidden, s")
    end: float = field(0.0, min=0.0, doc="until this capture time, s")


@dataclasses.dataclass
class ImuBiasStep:
    time: float = field(-1.0, doc="when the biases step, s; < 0: off")
    accel: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                               doc="added accelerometer bias, m/s^2")
    gyro: list[float] = field(default_factory=_vec(0.0, 0.0, 0.0), length=3,
                              doc="added gyro bias, rad/s")


@dataclasses.dataclass
class FaultsConfig:
    dropped_frame_fraction: float = field(0.0, min=0.0, max=1.0,
                                          doc="camera frames lost (each camera, at random)")
    tag_occlusions: list[OcclusionInterval] = field(
        default_factory=list, doc="intervals in which the down camera sees nothing")
    motion_blur_px: float = field(0.0, min=0.0, max=50.0,
                                  doc="line blur in a random direction per frame, px")
    image_noise_std: float = field(0.0, min=0.0, max=100.0,
                                   doc="Gaussian pixel noise, grey levels (0-255)")
    imu_bias_step: ImuBiasStep = field(default_factory=ImuBiasStep, doc="a step in IMU biases")


@dataclasses.dataclass
class VisualizationConfig:
    publish_hz: float = field(30.0, min=1.0, max=240.0, doc="Meshcat and replay frames, Hz")
    trail_hz: float = field(10.0, min=0.5, max=100.0, doc="overlay trails and plans, Hz")
    log_hz: float = field(100.0, min=1.0, max=1000.0, doc="log.npz sample rate, Hz")
    mcap_image_decimation: int = field(3, min=1, max=1000,
                                       doc="MCAP log (--mcap): every Nth down camera frame")
    mcap_stereo_decimation: int = field(10, min=1, max=1000,
                                        doc="MCAP log: every Nth stereo pair (grey, as the VIO "
                                            "sees it)")
    mcap_jpeg_quality: int = field(70, min=10, max=100, doc="MCAP log: JPEG quality of its images")


@dataclasses.dataclass
class Scenario:
    name: str = field("unnamed", doc="the run's name (unnamed: the file's stem)")
    description: str = field("", doc="free text")
    seed: int = field(0, min=0, doc="seeds noise, wind and faults")
    duration: float = field(60.0, min=0.01, max=3600.0,
                            doc="simulated time at most, s (a run ends 2 s after landing)")
    vehicle: VehicleConfig = field(default_factory=VehicleConfig, doc="the vehicle")
    sensors: SensorsConfig = field(default_factory=SensorsConfig,
                                   doc="cameras, IMU, barometer, rangefinder (sim)")
    world: WorldConfig = field(default_factory=WorldConfig, doc="the world around the pad")
    pad: PadConfig = field(default_factory=PadConfig, doc="the landing pad")
    search: SearchConfig = field(default_factory=SearchConfig, doc="the lawnmower search")
    planner: PlannerConfig = field(default_factory=PlannerConfig, doc="FovMinSnapPlanner")
    controller: ControllerConfig = field(default_factory=ControllerConfig, doc="the controller")
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig, doc="the state estimate")
    pad_estimator: PadEstimatorConfig = field(default_factory=PadEstimatorConfig,
                                              doc="LandingPadEstimator")
    mission: MissionConfig = field(default_factory=MissionConfig, doc="what the vehicle does")
    faults: FaultsConfig = field(default_factory=FaultsConfig, doc="simulated faults")
    visualization: VisualizationConfig = field(default_factory=VisualizationConfig,
                                               doc="Meshcat, logging and MCAP rates")

    def validate(self):
        """Checks across fields; a ValueError names the key."""
        if len(self.vehicle.initial_position) not in (2, 3):
            raise ValueError("key 'vehicle.initial_position': expected 2 (x, y) or 3 values, "
                             f"got {len(self.vehicle.initial_position)}")
        for i, w in enumerate(self.mission.waypoints):
            if len(w) != 3:
                raise ValueError(f"key 'mission.waypoints[{i}]': expected 3 values, got {len(w)}")
        if self.search.x_range[1] <= self.search.x_range[0]:
            raise ValueError("key 'search.x_range': expected [min, max] with min < max")
        if self.vehicle.kind == "sim" and self.estimator.kind == "fcu":
            raise ValueError("key 'estimator.kind': 'fcu' needs vehicle.kind 'mavlink'")
        if self.vehicle.kind == "mavlink" and self.estimator.kind == "ground_truth":
            raise ValueError("key 'estimator.kind': 'ground_truth' needs vehicle.kind 'sim'")
        if self.mission.final_descent == "px4_precland" and self.vehicle.kind != "mavlink":
            raise ValueError(f"key 'mission.final_descent': 'px4_precland' is PX4's precision "
                             f"landing and needs vehicle.kind 'mavlink', got "
                             f"'{self.vehicle.kind}' (no PX4 there)")
        if self.planner.segments * (self.planner.order + 1) > 400:
            raise ValueError("key 'planner.segments': too many coefficients (segments * (order+1) > 400)")
        self.vehicle.wind.turbulence.validate()
        self.sensors.imu.vibration.validate()
        if self.sensors.down_camera_enabled:
            from vioquad_drake.core.camera_model import CameraIntrinsics
            planner_half_angles(self.planner,
                                CameraIntrinsics.from_camera_config(self.sensors.down_camera))
        for i, occ in enumerate(self.faults.tag_occlusions):
            if occ.end < occ.start:
                raise ValueError(f"key 'faults.tag_occlusions[{i}]': end before start")


def load_scenario(path, overrides=()) -> Scenario:
    """Read and check a scenario file, or the packaged scenario of that name (`find_scenario`);
    `overrides` are `key=value` strings."""
    try:
        path = find_scenario(path)
    except ScenarioNotFound as e:
        raise ScenarioError(str(e)) from None
    scenario = load_typed(Scenario, path=path, overrides=overrides)
    if scenario.name == "unnamed":
        scenario.name = Path(path).stem
    return scenario


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)


def scenario_from_text(text: str, overrides=()) -> Scenario:
    return load_typed(Scenario, text=text, overrides=overrides)
