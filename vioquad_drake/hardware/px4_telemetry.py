"""What the link keeps of PX4's altitude sensors and estimator beside the state, and how it
reads them (pure: `MavlinkLink` parses into `LinkTelemetry`; tests call these directly).

PX4's altitude sensors as it streams them: DISTANCE_SENSOR from a downward
rangefinder (orientation MAV_SENSOR_ROTATION_PITCH_270; distances in cm; a reading outside
[min_distance, max_distance] or with signal_quality 1, PX4's "invalid", is kept as invalid) and
ALTITUDE's altitude_local (m up from PX4's local origin, NaN while PX4 has no height). And
ESTIMATOR_STATUS's flags, with whether they make PX4's estimate healthy for a LAND
(`estimate_healthy`).
"""

import collections
import dataclasses

from vioquad_drake.hardware.mavlink_common import Telemetry, mavlink

DISTANCE_SENSOR_DOWN = mavlink.MAV_SENSOR_ROTATION_PITCH_270      # 25
SIGNAL_QUALITY_INVALID = 1         # DISTANCE_SENSOR: 0 unknown, 1 invalid, 100 perfect


@dataclasses.dataclass
class LinkTelemetry(Telemetry):
    """Telemetry and PX4's altitude sensors: (t stamped, value, valid, t arrived), flight
    clock."""
    distance: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=16))   # value: distance, m
    altitude: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=16))   # value: altitude_local, m
    estimator: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=8))    # value: ESTIMATOR_STATUS flags


# PX4's LAND (multicopter) holds position while it descends and needs a valid local position:
# without one it is refused, or (in flight) PX4 falls back to a blind failsafe descent. So a
# healthy estimate for LAND: attitude, horizontal and vertical velocity, relative horizontal and
# vertical position; PRED_POS_HORIZ_REL, EKF2's "horizontal aiding active", so that a position
# coasting on inertial dead reckoning (EKF2 keeps POS_HORIZ_REL for EKF2_NOAID_TOUT after its
# last aiding) does not count; and neither a GNSS glitch nor bad accelerometer data. Absolute
# horizontal position (GNSS) is not needed: LAND lands where it is.
ESTIMATE_LAND_FLAGS = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ
                       | mavlink.ESTIMATOR_VELOCITY_VERT | mavlink.ESTIMATOR_POS_HORIZ_REL
                       | mavlink.ESTIMATOR_POS_VERT_ABS | mavlink.ESTIMATOR_PRED_POS_HORIZ_REL)
ESTIMATE_FAULT_FLAGS = mavlink.ESTIMATOR_GPS_GLITCH | mavlink.ESTIMATOR_ACCEL_ERROR


def estimate_healthy(flags: int) -> bool:
    """ESTIMATOR_STATUS flags good enough for PX4 to LAND on its own estimate."""
    return (flags & ESTIMATE_LAND_FLAGS) == ESTIMATE_LAND_FLAGS and not flags & ESTIMATE_FAULT_FLAGS


def distance_reading(msg) -> tuple | None:
    """(distance m, valid) of a downward DISTANCE_SENSOR, None for another orientation."""
    if msg.orientation != DISTANCE_SENSOR_DOWN:
        return None
    valid = (msg.min_distance <= msg.current_distance <= msg.max_distance
             and msg.signal_quality != SIGNAL_QUALITY_INVALID)
    return msg.current_distance * 1e-2, valid
