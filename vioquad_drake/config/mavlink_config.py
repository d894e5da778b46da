"""The `vehicle.mavlink` section of the scenario: the link to PX4 and the hardware cameras of
`vioquad fly` (a section of its own: the simulated vehicle never reads it)."""

import dataclasses

from vioquad_drake.config.loader import field, list_default as _vec


@dataclasses.dataclass
class HardwareCamerasConfig:
    """Camera drivers of `vioquad fly` on hardware (docs/HARDWARE.md); SITL renders instead."""
    down_source: str = field("", doc="cv2.VideoCapture source: device index, file or GStreamer "
                                     "pipeline (contains '!'); empty: no down camera")
    down_camchain: str = field("", doc="Kalibr camchain YAML of the down camera (cam0)")
    stereo_left_source: str = field("", doc="source of the left stereo camera, as down_source; "
                                            "empty: no stereo pair")
    stereo_right_source: str = field("", doc="source of the right stereo camera")
    stereo_camchain: str = field("", doc="Kalibr camchain YAML of the stereo pair (cam0, cam1)")
    realsense: bool = field(False, doc="RealSense D435i IR pair + IMU (needs pyrealsense2)")

    def enabled(self) -> bool:
        return bool(self.down_source or self.stereo_left_source or self.realsense)


@dataclasses.dataclass
class MavlinkConfig:
    url: str = field("udpin:127.0.0.1:14540", doc="pymavlink connection (udpin:HOST:PORT, "
                     "/dev/ttyTHS0,921600, ...); `vioquad fly --mavlink` overrides it")
    source_system: int = field(1, min=1, max=255, doc="our MAVLink system id")
    source_component: int = field(191, min=1, max=255, doc="MAV_COMP_ID_ONBOARD_COMPUTER")
    target_system: int = field(1, min=1, max=255, doc="the autopilot's system id; others ignored")
    thrust_map: list[float] = field(
        default_factory=_vec(0.0, 0.05, -0.0015, 0.00004), length=4,
        doc="PX4 thrust in [0, 1] = c0 + c1 tau + c2 tau^2 + c3 tau^3 (tau in m/s^2)")
    setpoint_rate_hz: float = field(50.0, min=20.0, max=500.0,
                                    doc="SET_ATTITUDE_TARGET (body rates + thrust) rate, Hz")
    odometry_rate_hz: float = field(30.0, min=1.0, max=200.0,
                                    doc="our state estimate to PX4 as ODOMETRY, Hz")
    setpoint_timeout_s: float = field(0.2, min=0.01, doc="a control older than this is not "
                                      "sent (PX4's offboard-loss failsafe acts), s")
    skip_ahead_s: float = field(0.1, min=0.005, doc="real time: the diagram this far behind "
                                "the wall clock skips ahead to it (stale work dropped), s")
    stall_handover_s: float = field(0.7, min=0.05, doc="real time: no setpoint from the diagram "
                                    "this long in OFFBOARD hands over to PX4; below PX4's "
                                    "COM_OF_LOSS_T (1 s default), s")
    stall_handover_mode: str = field("hold", choices=("hold", "land"),
                                     doc="what PX4 is asked to do on that handover")
    link_timeout_s: float = field(3.0, min=0.1, doc="no heartbeat this long: link lost, s")
    low_battery_v: float = field(0.0, min=0.0, doc="LAND below this voltage (0: off)")
    land_mode: str = field("land", choices=("land", "precland"),
                           doc="a landing handed to PX4: its LAND, or its precision landing "
                               "(the PRECLAND flight mode, required) on our LANDING_TARGET")
    command_timeout_s: float = field(0.5, min=0.01, doc="resend a COMMAND_LONG without ACK after")
    command_retries: int = field(3, min=0, max=20, doc="resends of an unacknowledged command")
    command_retry_interval_s: float = field(1.0, min=0.0, doc="after a rejection, ask again after")
    timesync_rate_hz: float = field(5.0, min=0.1, max=100.0,
                                    doc="TIMESYNC requests (latency, clock offset), Hz")
    offboard_min_stream_s: float = field(1.0, min=0.0, doc="stream this long before OFFBOARD")
    preflight_stream_s: float = field(1.2, min=0.0, doc="vioquad fly streams idle setpoints first")
    motors_off_land_timeout_s: float = field(3.0, min=0.1, doc="not landed by then: NAV_LAND")
    motors_off_max_height: float = field(0.15, min=0.0, doc="motors off asked higher: NAV_LAND, m")
    heartbeat_wait_s: float = field(10.0, min=0.1, doc="vioquad fly waits this long for PX4")
    fcu_origin: list[float] = field(default_factory=list,
                                    doc="PX4's local origin in W; []: the vehicle at rest at "
                                        "initial_position (3 values when EKF2 uses our VIO)")
    sitl: bool = field(False, doc="the peer is a simulator: truth from HIL_STATE_QUATERNION, "
                                  "cameras rendered from it")
    lockstep: bool = field(False, doc="SITL: the peer's simulated clock drives the diagram")
    cameras: HardwareCamerasConfig = field(default_factory=HardwareCamerasConfig,
                                           doc="cameras and calibrations on hardware")
