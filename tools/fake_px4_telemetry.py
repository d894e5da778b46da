"""The PX4 peer's sensor-derived telemetry (tools/fake_px4.py): HIGHRES_IMU's specific force,
DISTANCE_SENSOR and ALTITUDE from the scenario's simulated rangefinder and barometer, and
ESTIMATOR_STATUS from its own estimate's health, each filled as PX4 fills it. Functions of the
`FakePx4` peer (its vehicle, context and connection); they send nothing the peer has not got.
"""

import copy

import numpy as np

from vioquad_drake.core.port_types import GRAVITY_W
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.hardware import frames_ned
from vioquad_drake.hardware.mavlink_link import mavlink

R = mavlink
# EKF2's solution flags with a good local estimate aided horizontally (what PX4 reports in flight
# with GNSS, optical flow or external vision fused): the peer's estimate is the truth.
ESTIMATOR_FLAGS_HEALTHY = (R.ESTIMATOR_ATTITUDE | R.ESTIMATOR_VELOCITY_HORIZ
                           | R.ESTIMATOR_VELOCITY_VERT | R.ESTIMATOR_POS_HORIZ_REL
                           | R.ESTIMATOR_POS_VERT_ABS | R.ESTIMATOR_PRED_POS_HORIZ_REL)
# ... and once its horizontal aiding is gone (dead reckoning beyond EKF2_NOAID_TOUT): attitude
# and the baro-aided height only, as EKF2 reports it then.
ESTIMATOR_FLAGS_NO_HORIZONTAL = (R.ESTIMATOR_ATTITUDE | R.ESTIMATOR_VELOCITY_VERT
                                 | R.ESTIMATOR_POS_VERT_ABS)


def peer_sensors(sensors):
    """The peer's sensors: the scenario's IMU, barometer and rangefinder (those enabled), no
    cameras (the fly diagram renders those from HIL_STATE_QUATERNION); None without any."""
    if not (sensors.imu.enabled or sensors.barometer.enabled or sensors.rangefinder.enabled):
        return None
    sensors = copy.deepcopy(sensors)
    sensors.down_camera_enabled = False
    sensors.stereo.enabled = False
    return sensors


def imu_frd(peer, state):
    """Specific force and rates in FRD: the sensors' noisy IMU where the scenario enables it
    (sensors.imu), else exact from the plant's accelerations. Keeps `peer.last_accel` (NED)."""
    vdot = peer.vehicle.plant.get_generalized_acceleration_output_port().Eval(peer.plant_context)
    peer.last_accel = frames_ned.enu_to_ned(vdot[3:6])
    if peer.has_imu:
        imu = peer.vehicle.GetOutputPort("imu").Eval(peer.context)
        return frames_ned.flu_to_frd(imu[0:3]), frames_ned.flu_to_frd(imu[3:6])
    R_WB = quat_to_rotation(state[6:10] / np.linalg.norm(state[6:10]))
    specific_force_B = R_WB.T @ (vdot[3:6] - GRAVITY_W)
    return frames_ned.flu_to_frd(specific_force_B), frames_ned.flu_to_frd(state[10:13])


def send_distance_sensor(peer, t_ms: int):
    """DISTANCE_SENSOR as PX4 forwards its distance_sensor topic: cm, downward, variance in
    cm^2 (at most 255), signal_quality 100 or 1 (invalid, with distance 0)."""
    if not peer.vehicle.HasOutputPort("rangefinder"):
        return                         # PX4 without a rangefinder sends none
    distance, valid = peer.vehicle.GetOutputPort("rangefinder").Eval(peer.context)
    c = peer.rangefinder_config
    sigma_cm = (c.noise_std + c.noise_per_metre * distance) * 100.0
    fov = 2.0 * c.beam_half_angle
    peer._send_msg(peer.conn.mav.distance_sensor_send, t_ms, int(round(c.min_range * 100)),
                   int(round(c.max_range * 100)), int(round(distance * 100)) if valid else 0,
                   R.MAV_DISTANCE_SENSOR_LASER, 0, R.MAV_SENSOR_ROTATION_PITCH_270,
                   int(min(sigma_cm ** 2, 255)), fov, fov, [0.0, 0.0, 0.0, 0.0],
                   100 if valid else 1)


def send_altitude(peer, t_us: int, state):
    """ALTITUDE as PX4 fills it: altitude_monotonic the baro's (AMSL), altitude_local up from
    the local origin (here the baro's), bottom_clearance the rangefinder's vertical range;
    NaN what is unknown."""
    if not peer.vehicle.HasOutputPort("barometer"):
        return
    nan = float("nan")
    baro, baro_valid = peer.vehicle.GetOutputPort("barometer").Eval(peer.context)
    home_alt = frames_ned.GeoHome().alt_m
    local = baro - peer.spawn[2] if baro_valid else nan
    monotonic = home_alt + baro if baro_valid else nan
    bottom = nan
    if peer.vehicle.HasOutputPort("rangefinder"):
        distance, valid = peer.vehicle.GetOutputPort("rangefinder").Eval(peer.context)
        if valid:
            q = state[6:10] / np.linalg.norm(state[6:10])
            bottom = float(distance * quat_to_rotation(q)[2, 2])    # cos(tilt)
    peer._send_msg(peer.conn.mav.altitude_send, t_us, monotonic, monotonic, local, local,
                   local - bottom, bottom)


def send_estimator_status(peer, t_us: int):
    """ESTIMATOR_STATUS as PX4 streams its primary EKF2 instance's estimator_status: the
    solution flags (healthy, or without horizontal aiding once `peer.estimate_healthy` is
    False), innovation test ratios (0: all measurements consistent, the estimate being exact)
    and 1-sigma accuracies."""
    healthy = peer.estimate_healthy
    flags = ESTIMATOR_FLAGS_HEALTHY if healthy else ESTIMATOR_FLAGS_NO_HORIZONTAL
    peer._send_msg(peer.conn.mav.estimator_status_send, t_us, flags, 0.0, 0.0, 0.0, 0.0, 0.0,
                   0.0, 0.01 if healthy else 10.0, 0.01)

