"""Every ENU/FLU <-> NED/FRD conversion of the project, in one place (docs/DESIGN.md, "Frames").

The project's world W is ENU (x east, y north, z up) and its body B is FLU; MAVLink and PX4 use
a local NED frame N and a body FRD frame F. With

    R_NW = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]   (ENU coordinates -> NED coordinates)
    R_BF = diag(1, -1, -1)                      (FRD coordinates -> FLU coordinates)

both self-inverse, a world vector is v_N = R_NW v_W, a body vector v_F = R_BF v_B, and an attitude
R_NF = R_NW R_WB R_BF. Quaternions are Hamilton [w, x, y, z] on both sides (MAVLink's q1..q4 are
w, x, y, z). A W frame whose heading is not east is, on the PX4 side, a local frame with the same
arbitrary heading (EKF2 fusing external-vision yaw takes its heading from it), so the same map
serves LOCAL_NED telemetry and the LOCAL_FRD external-vision ODOMETRY.

Global positions (HIL_STATE_QUATERNION's lat/lon/alt) use PX4's azimuthal equidistant projection
around a home point (PX4 `MapProjection`), so that the peer and the interface agree exactly.
"""

import dataclasses

import numpy as np

from vioquad_drake.core.rotations import quat_from_rotation_matrix, rotation_matrix

R_NW = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_BF = np.diag([1.0, -1.0, -1.0])
EARTH_RADIUS_M = 6371000.0      # PX4's CONSTANTS_RADIUS_OF_EARTH


def enu_to_ned(v) -> np.ndarray:
    """World vector(s) ENU -> NED; works on (3,) or (n, 3)."""
    return np.asarray(v, dtype=float) @ R_NW.T


def ned_to_enu(v) -> np.ndarray:
    return np.asarray(v, dtype=float) @ R_NW.T


def flu_to_frd(v) -> np.ndarray:
    """Body vector(s) (rates, specific force, body velocity) FLU -> FRD."""
    return np.asarray(v, dtype=float) @ R_BF.T


def frd_to_flu(v) -> np.ndarray:
    return np.asarray(v, dtype=float) @ R_BF.T


def quat_enu_flu_to_ned_frd(q_WB) -> np.ndarray:
    """q_WB (ENU <- FLU) -> q_NF (NED <- FRD), [w, x, y, z]."""
    return quat_from_rotation_matrix(R_NW @ rotation_matrix(q_WB).matrix() @ R_BF)


def quat_ned_frd_to_enu_flu(q_NF) -> np.ndarray:
    return quat_from_rotation_matrix(R_NW @ rotation_matrix(q_NF).matrix() @ R_BF)


@dataclasses.dataclass
class NedState:
    """A 13-state on the MAVLink side: NED position and velocity, q_NF, body rates in FRD."""
    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    rates: np.ndarray

    def velocity_body(self) -> np.ndarray:
        """The velocity in FRD body axes (ODOMETRY with child_frame_id BODY_FRD)."""
        return rotation_matrix(self.quaternion).matrix().T @ self.velocity


def state_to_ned(state) -> NedState:
    """The project's 13-state [r_W, v_W, q_WB, omega_B] -> NED/FRD."""
    state = np.asarray(state, dtype=float)
    return NedState(position=enu_to_ned(state[0:3]), velocity=enu_to_ned(state[3:6]),
                    quaternion=quat_enu_flu_to_ned_frd(state[6:10]),
                    rates=flu_to_frd(state[10:13]))


def ned_to_state(position, velocity, q_NF, rates_frd) -> np.ndarray:
    """NED position and velocity, q_NF and FRD rates -> the project's 13-state."""
    out = np.empty(13)
    out[0:3] = ned_to_enu(position)
    out[3:6] = ned_to_enu(velocity)
    out[6:10] = quat_ned_frd_to_enu_flu(q_NF)
    out[10:13] = frd_to_flu(rates_frd)
    return out


def body_velocity_frd_to_ned(q_NF, v_F) -> np.ndarray:
    """A velocity in FRD body axes -> NED (PX4's ODOMETRY reports velocity in BODY_FRD)."""
    return rotation_matrix(q_NF).matrix() @ np.asarray(v_F, dtype=float)


# ---- global positions (HIL_STATE_QUATERNION) -------------------------------------------------

@dataclasses.dataclass(frozen=True)
class GeoHome:
    """The origin of the local frame; PX4 SITL's default home (Zurich) unless told otherwise."""
    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0


def ned_to_geodetic(position_ned, home: GeoHome = GeoHome()):
    """Local NED (m) -> (lat deg, lon deg, alt m), PX4's MapProjection::reproject."""
    x, y, z = (float(c) for c in position_ned)
    lat0, lon0 = np.radians(home.lat_deg), np.radians(home.lon_deg)
    x_rad, y_rad = x / EARTH_RADIUS_M, y / EARTH_RADIUS_M
    c = np.hypot(x_rad, y_rad)
    if c > 0.0:
        sin_c, cos_c = np.sin(c), np.cos(c)
        lat = np.arcsin(cos_c * np.sin(lat0) + x_rad * sin_c * np.cos(lat0) / c)
        lon = lon0 + np.arctan2(y_rad * sin_c,
                                c * np.cos(lat0) * cos_c - x_rad * np.sin(lat0) * sin_c)
    else:
        lat, lon = lat0, lon0
    return float(np.degrees(lat)), float(np.degrees(lon)), home.alt_m - z


def geodetic_to_ned(lat_deg, lon_deg, alt_m, home: GeoHome = GeoHome()) -> np.ndarray:
    """(lat deg, lon deg, alt m) -> local NED (m), PX4's MapProjection::project."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    lat0, lon0 = np.radians(home.lat_deg), np.radians(home.lon_deg)
    cos_d_lon = np.cos(lon - lon0)
    arg = np.clip(np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * cos_d_lon, -1.0, 1.0)
    c = np.arccos(arg)
    k = c / np.sin(c) if abs(c) > 0.0 else 1.0
    x = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * cos_d_lon) * EARTH_RADIUS_M
    y = k * np.cos(lat) * np.sin(lon - lon0) * EARTH_RADIUS_M
    return np.array([x, y, home.alt_m - alt_m])


# ---- covariances of external-vision ODOMETRY -------------------------------------------------

def _upper_triangle(M) -> list:
    """A 6x6 matrix as MAVLink's 21-element row-major upper triangle."""
    return [float(M[i, j]) for i in range(6) for j in range(i, 6)]


def upper_triangle_to_matrix(values) -> np.ndarray:
    """MAVLink's 21-element upper triangle -> the symmetric 6x6 matrix."""
    M = np.zeros((6, 6))
    rows, cols = np.triu_indices(6)
    M[rows, cols] = values
    M[cols, rows] = values
    return M


def euler_rate_matrix(q_NF) -> np.ndarray:
    """d[roll, pitch, yaw] / d(omega_F) for R_NF = Rz(yaw) Ry(pitch) Rx(roll) perturbed on the
    right by a small body (FRD) rotation."""
    R = rotation_matrix(q_NF).matrix()
    roll, pitch = np.arctan2(R[2, 1], R[2, 2]), np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    sr, cr, tp, cp = np.sin(roll), np.cos(roll), np.tan(pitch), np.cos(pitch)
    return np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])


def odometry_covariances(state_enu, pose_cov_B, velocity_cov_W):
    """(pose_covariance, velocity_covariance) of ODOMETRY (21 each) from marginals of the body.

    `pose_cov_B`: 6x6 in B's tangent space [rotation, translation] (GTSAM's Pose3 order: the
    pose is T_WB Exp(xi), so a translation error is in B's axes), `velocity_cov_W`: 3x3 of v_W.
    Out: pose as LOCAL_FRD [x y z roll pitch yaw] (the frame of `state_to_ned`; Euler angles of
    q_NF, to first order), velocity as BODY_FRD [vx vy vz] (v_F = R_FN v_N: the attitude's
    uncertainty enters as [v_B]x omega), angular speeds unknown (NaN: the smoother has no rate
    marginal)."""
    state = np.asarray(state_enu, dtype=float)
    R_WB = rotation_matrix(state[6:10]).matrix()
    q_NF = quat_enu_flu_to_ned_frd(state[6:10])
    J = np.zeros((6, 6))
    J[0:3, 3:6] = R_NW @ R_WB
    # R_NF Exp(R_BF omega_B): R_BF is a rotation (pi about x) and its own inverse.
    J[3:6, 0:3] = euler_rate_matrix(q_NF) @ R_BF
    pose = J @ np.asarray(pose_cov_B, dtype=float) @ J.T
    v_B = R_WB.T @ state[3:6]
    v_cross = np.array([[0.0, -v_B[2], v_B[1]], [v_B[2], 0.0, -v_B[0]],
                        [-v_B[1], v_B[0], 0.0]])
    cov_rot = np.asarray(pose_cov_B, dtype=float)[0:3, 0:3]
    cov_vB = R_WB.T @ np.asarray(velocity_cov_W, dtype=float) @ R_WB + v_cross @ cov_rot @ v_cross.T
    velocity = np.zeros((6, 6))
    velocity[0:3, 0:3] = R_BF @ cov_vB @ R_BF
    velocity[3:6, 3:6] = np.nan
    return _upper_triangle(pose), _upper_triangle(velocity)
