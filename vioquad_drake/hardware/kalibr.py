"""Camera calibration from a Kalibr camchain YAML, and the remapping of raw hardware images to
the ideal pinhole cameras of the scenario (docs/DESIGN.md: the down camera and the stereo pair have
no distortion downstream).

Kalibr's `pinhole` model with `equidistant` distortion is OpenCV's fisheye model (the thesis's
160 deg IMX219-160 down camera); `radtan` is OpenCV's plumb-bob; `none` is undistorted. A stereo
pair (cam0 left, cam1 right with T_cn_cnm1 = T_cam1_cam0) is rectified with the target
intrinsics, so the output pair is the scenario's: identical intrinsics, the right camera along
the left one's +x.
"""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import yaml

from vioquad_drake.config.loader import ScenarioError

DISTORTIONS = ("equidistant", "radtan", "none")


@dataclasses.dataclass
class KalibrCamera:
    name: str
    K: np.ndarray                 # 3x3
    D: np.ndarray                 # distortion coefficients
    distortion: str               # one of DISTORTIONS
    resolution: tuple             # (width, height)
    T_cn_cnm1: np.ndarray | None  # 4x4: previous camera -> this one
    T_cam_imu: np.ndarray | None  # 4x4: IMU -> this camera
    timeshift_cam_imu: float = 0.0  # s: t_imu = t_cam + timeshift (Kalibr's convention)


def load_camchain(path) -> dict:
    """name (cam0, cam1, ...) -> KalibrCamera; a clear error naming the file and the key."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ScenarioError(f"{path}: cannot read the Kalibr camchain ({e})")
    if not isinstance(raw, dict) or not any(k.startswith("cam") for k in raw):
        raise ScenarioError(f"{path}: not a Kalibr camchain (no cam0, cam1, ... keys)")
    cameras = {}
    for name, entry in sorted(raw.items()):
        if not name.startswith("cam"):
            continue
        where = f"{path}: key '{name}"
        model = entry.get("camera_model")
        if model != "pinhole":
            raise ScenarioError(f"{where}.camera_model': expected 'pinhole' (with equidistant, "
                                f"radtan or none distortion), got {model!r}")
        distortion = entry.get("distortion_model", "none")
        if distortion not in DISTORTIONS:
            raise ScenarioError(f"{where}.distortion_model': expected one of {DISTORTIONS}, "
                                f"got {distortion!r}")
        fu, fv, pu, pv = (float(v) for v in entry["intrinsics"])
        D = np.asarray(entry.get("distortion_coeffs", []), dtype=float)
        if distortion == "equidistant" and D.shape != (4,):
            raise ScenarioError(f"{where}.distortion_coeffs': equidistant needs 4, got {len(D)}")

        def matrix(key):
            return None if key not in entry else np.asarray(entry[key], dtype=float).reshape(4, 4)
        cameras[name] = KalibrCamera(
            name=name, K=np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1.0]]), D=D,
            distortion=distortion, resolution=tuple(int(v) for v in entry["resolution"]),
            T_cn_cnm1=matrix("T_cn_cnm1"), T_cam_imu=matrix("T_cam_imu"),
            timeshift_cam_imu=float(entry.get("timeshift_cam_imu", 0.0)))
    return cameras


def target_matrix(camera_config) -> np.ndarray:
    """The scenario's ideal intrinsics (top-left pixel centre at (0, 0)) as a 3x3 K."""
    from vioquad_drake.core.camera_model import CameraIntrinsics
    return CameraIntrinsics.from_camera_config(camera_config).K


def _maps(camera: KalibrCamera, R, K_new, size):
    if camera.distortion == "equidistant":
        return cv2.fisheye.initUndistortRectifyMap(camera.K, camera.D, R, K_new, size,
                                                   cv2.CV_32FC1)
    D = camera.D if camera.distortion == "radtan" else np.zeros(4)
    return cv2.initUndistortRectifyMap(camera.K, D, R, K_new, size, cv2.CV_32FC1)


class Undistorter:
    """Raw image -> the scenario camera's ideal pinhole image (one precomputed remap)."""

    def __init__(self, camera: KalibrCamera, K_target: np.ndarray, size, R=np.eye(3)):
        self.camera, self.size, self.R = camera, tuple(size), np.asarray(R, float)
        self.map_x, self.map_y = _maps(camera, np.asarray(R, float), K_target, self.size)

    def __call__(self, image):
        if (image.shape[1], image.shape[0]) != self.camera.resolution:
            raise ValueError(f"{self.camera.name}: image is {image.shape[1]}x{image.shape[0]}, "
                             f"the calibration {self.camera.resolution[0]}x"
                             f"{self.camera.resolution[1]}")
        return cv2.remap(image, self.map_x, self.map_y, cv2.INTER_LINEAR)


def stereo_rectifiers(left: KalibrCamera, right: KalibrCamera, K_target, size):
    """(left Undistorter, right Undistorter, baseline m): both into one rectified frame with the
    target intrinsics, the right camera `baseline` along the left's +x."""
    if right.T_cn_cnm1 is None:
        raise ScenarioError(f"Kalibr {right.name}: needs T_cn_cnm1 (pose from {left.name})")
    R = np.ascontiguousarray(right.T_cn_cnm1[:3, :3])
    T = np.ascontiguousarray(right.T_cn_cnm1[:3, 3]).reshape(3, 1)
    if left.distortion == "equidistant":
        R1, R2, _, _, _ = cv2.fisheye.stereoRectify(
            left.K, left.D, right.K, right.D, left.resolution, R, T, flags=0)
    else:
        D0 = left.D if left.distortion == "radtan" else np.zeros(4)
        D1 = right.D if right.distortion == "radtan" else np.zeros(4)
        R1, R2, _, _, _, _, _ = cv2.stereoRectify(left.K, D0, right.K, D1, left.resolution,
                                                  R, T, alpha=0)
    baseline = float(np.linalg.norm(T))
    return (Undistorter(left, K_target, size, R1), Undistorter(right, K_target, size, R2),
            baseline)


# ---- the camchain against the scenario -----------------------------------------------------
# The camchain's IMU frame is the body frame B (FLU, the `imu` port's axes); differences beyond
# these are a mismatch, reported with both values, never resolved silently.
BASELINE_TOL_M, TRANSLATION_TOL_M, ROTATION_TOL_DEG = 0.001, 0.01, 1.0


def _angle_deg(R) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def _pose_text(T) -> str:
    from vioquad_drake.core.rotations import rotation_to_quat
    p = T[:3, 3]
    q = rotation_to_quat(T[:3, :3])[0]
    return (f"position [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m, quaternion "
            f"[{q[0]:.4f}, {q[1]:.4f}, {q[2]:.4f}, {q[3]:.4f}]")


def T_body_camera(camera: KalibrCamera, R_rect=np.eye(3)) -> np.ndarray | None:
    """The (rectified) camera's pose in the body: inv(R_rect T_cam_imu), None without T_cam_imu."""
    if camera.T_cam_imu is None:
        return None
    T = np.eye(4)
    T[:3, :3] = np.asarray(R_rect, float)
    return np.linalg.inv(T @ camera.T_cam_imu)


def check_mount(T_BC_chain, T_BC_scenario, key: str, what: str):
    """A ScenarioError naming both poses when the camchain's mount is not the scenario's."""
    if T_BC_chain is None:
        return
    dp = float(np.linalg.norm(T_BC_chain[:3, 3] - T_BC_scenario[:3, 3]))
    da = _angle_deg(T_BC_chain[:3, :3].T @ T_BC_scenario[:3, :3])
    if dp > TRANSLATION_TOL_M or da > ROTATION_TOL_DEG:
        raise ScenarioError(f"key '{key}': {what} in the body is at {_pose_text(T_BC_chain)} "
                            f"per the Kalibr camchain (T_cam_imu), at {_pose_text(T_BC_scenario)} "
                            f"per the scenario ({dp * 1e3:.1f} mm, {da:.2f} deg apart)")


def check_baseline(baseline_chain: float, baseline_scenario: float, source: str):
    if abs(baseline_chain - baseline_scenario) > BASELINE_TOL_M:
        raise ScenarioError(f"key 'sensors.stereo.baseline': {source} says {baseline_chain:.4f} "
                            f"m, the scenario {baseline_scenario:.4f} m (a wrong baseline is a "
                            "scale error of the VIO)")


def check_stereo_chain(left: KalibrCamera, right: KalibrCamera, R_left, R_right, baseline,
                       stereo_config, source: str):
    """The rectified pair of a camchain against `sensors.stereo`: baseline, the left camera's
    mount and the right camera's (from its own T_cam_imu: it must sit `baseline` along the
    rectified left camera's +x, as the scenario's right camera does). Returns the camchain's
    left-camera mount in the body (None without T_cam_imu)."""
    from vioquad_drake.core.camera_model import CameraModel
    check_baseline(baseline, stereo_config.baseline, source)
    T_BL = CameraModel.from_camera_config(stereo_config.camera).X_BC.GetAsMatrix4()
    check_mount(T_body_camera(left, R_left), T_BL, "sensors.stereo.camera.X_PB",
                f"the left camera ({source} {left.name}, rectified)")
    T_LR = np.eye(4)
    T_LR[0, 3] = stereo_config.baseline
    check_mount(T_body_camera(right, R_right), T_BL @ T_LR, "sensors.stereo.baseline",
                f"the right camera ({source} {right.name}, rectified)")
    return T_body_camera(left, R_left)


def calibrated_stereo(stereo_config, baseline: float, T_BL=None):
    """`sensors.stereo` with the calibration's baseline and left-camera mount (when known): the
    VIO's rig is built from it, so the camchain's numbers are the ones used."""
    import copy

    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform
    out = copy.deepcopy(stereo_config)
    out.baseline = float(baseline)
    if T_BL is not None:
        out.camera.X_PB = Transform(RigidTransform(np.asarray(T_BL, float)))
        out.camera.X_BC = Transform()
    return out
