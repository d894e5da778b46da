"""Reading a EuRoC ASL dataset folder (ours from `vioquad sim --record-euroc`, or the real
EuRoC MAV sequences): cameras with `sensor.yaml` calibration (pinhole, radial-tangential
distortion, T_BS), the IMU on its own axes (T_BS), and the ground truth where present.

Layout: ROOT[/mav0]/{cam0,cam1,imu0,state_groundtruth_estimate0}/data.csv (+ sensor.yaml,
cam*/data/<ns>.png). Timestamps are integer nanoseconds; times here are seconds from the
first IMU sample, so the IMU may start before and end after the images.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import yaml

from vioquad_drake.core.errors import DatasetError
from vioquad_drake.core.port_types import IMU_SAMPLING


class EurocError(DatasetError):
    """A dataset that cannot be read; the message names the file and what was wrong."""


def read_sensor_yaml(path: Path) -> dict:
    """EuRoC's sensor.yaml (OpenCV's `%YAML:1.0` header is not YAML 1.1: drop it)."""
    text = Path(path).read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("%YAML")]
    try:
        data = yaml.safe_load("\n".join(lines)) or {}
    except yaml.YAMLError as e:
        raise EurocError(f"{path}: not readable as YAML ({e})") from None
    if not isinstance(data, dict):
        raise EurocError(f"{path}: expected a mapping of calibration keys")
    return data


def _matrix(entry, path, key) -> np.ndarray:
    try:
        if isinstance(entry, dict):
            return np.asarray(entry["data"], float).reshape(int(entry["rows"]), int(entry["cols"]))
        return np.asarray(entry, float).reshape(4, 4)
    except (KeyError, ValueError, TypeError):
        raise EurocError(f"{path}: key '{key}' is not a 4x4 matrix "
                         "({rows: 4, cols: 4, data: [16 values]})") from None


def _read_csv(path: Path, columns: int, keep_all: bool = False) -> np.ndarray:
    """Rows of at least `columns` comma-separated values (the first `columns`, or all)."""
    if not path.exists():
        raise EurocError(f"{path}: missing")
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split(",")
            if len(parts) < columns:
                raise EurocError(f"{path}:{n}: expected {columns} comma-separated values, "
                                 f"got {len(parts)}")
            rows.append(parts if keep_all else parts[:columns])
    if not rows:
        raise EurocError(f"{path}: no data rows")
    return np.array(rows, dtype=object)


@dataclasses.dataclass
class EurocCamera:
    name: str
    width: int
    height: int
    K: np.ndarray            # 3x3
    D: np.ndarray            # radtan k1, k2, p1, p2 (zeros: none)
    T_BS: np.ndarray         # 4x4 pose of the camera in the body frame B
    rate_hz: float
    stamps_ns: np.ndarray    # (n,) int64
    files: list


@dataclasses.dataclass
class EurocImu:
    T_BS: np.ndarray         # 4x4 pose of the IMU in B
    stamps_ns: np.ndarray
    gyro: np.ndarray         # (n, 3) rad/s, IMU axes
    accel: np.ndarray        # (n, 3) m/s^2, IMU axes
    noise: dict              # gyroscope_noise_density, ... when the yaml gives them
    sampling: str = "point"  # sensor.yaml's `sampling` (ours; EuRoC's own files: point)


@dataclasses.dataclass
class EurocGroundTruth:
    stamps_ns: np.ndarray
    position: np.ndarray     # (n, 3) of the estimated frame S in R
    quaternion: np.ndarray   # (n, 4) q_RS [w, x, y, z]
    velocity: np.ndarray     # (n, 3)
    T_BS: np.ndarray         # the frame S in B (identity in EuRoC: S is the body)


class EurocDataset:
    def __init__(self, root):
        root = Path(root)
        if not root.is_dir():
            raise EurocError(f"{root}: not a directory")
        self.root = root / "mav0" if (root / "mav0").is_dir() else root
        for sub in ("cam0", "cam1", "imu0"):
            if not (self.root / sub).is_dir():
                raise EurocError(f"{self.root}: no '{sub}' folder (expected the EuRoC ASL layout "
                                 "mav0/{cam0,cam1,imu0}/data.csv)")
        self.cameras = [self._camera(f"cam{i}") for i in (0, 1)]
        self.imu = self._imu()
        self.ground_truth = self._ground_truth()
        self.t0_ns = int(self.imu.stamps_ns[0])

    def _camera(self, name) -> EurocCamera:
        d = self.root / name
        cal = read_sensor_yaml(d / "sensor.yaml")
        path = d / "sensor.yaml"
        model = cal.get("camera_model", "pinhole")
        if model != "pinhole":
            raise EurocError(f"{path}: camera_model '{model}' is not supported (pinhole)")
        dist_model = cal.get("distortion_model", "radial-tangential")
        if dist_model not in ("radial-tangential", "radtan", "plumb_bob", "none"):
            raise EurocError(f"{path}: distortion_model '{dist_model}' is not supported "
                             "(radial-tangential)")
        try:
            fu, fv, cu, cv = (float(v) for v in cal["intrinsics"])
            width, height = (int(v) for v in cal["resolution"])
        except (KeyError, ValueError, TypeError):
            raise EurocError(f"{path}: needs 'intrinsics: [fu, fv, cu, cv]' and "
                             "'resolution: [width, height]'") from None
        D = np.asarray(cal.get("distortion_coefficients") or [0, 0, 0, 0], float)
        if dist_model == "none":
            D = np.zeros(4)
        rows = _read_csv(d / "data.csv", 2)
        stamps = rows[:, 0].astype(np.int64)
        files = [str(d / "data" / f.strip()) for f in rows[:, 1]]
        order = np.argsort(stamps, kind="stable")
        return EurocCamera(name=name, width=width, height=height,
                           K=np.array([[fu, 0, cu], [0, fv, cv], [0, 0, 1.0]]), D=D,
                           T_BS=_matrix(cal.get("T_BS", np.eye(4).ravel().tolist()), path, "T_BS"),
                           rate_hz=float(cal.get("rate_hz", 0.0) or 0.0),
                           stamps_ns=stamps[order], files=[files[i] for i in order])

    def _imu(self) -> EurocImu:
        d = self.root / "imu0"
        cal = read_sensor_yaml(d / "sensor.yaml") if (d / "sensor.yaml").exists() else {}
        rows = _read_csv(d / "data.csv", 7)
        stamps = rows[:, 0].astype(np.int64)
        values = rows[:, 1:7].astype(float)
        order = np.argsort(stamps, kind="stable")
        sampling = str(cal.get("sampling", "point"))
        if sampling not in IMU_SAMPLING:
            raise EurocError(f"{d / 'sensor.yaml'}: sampling must be mean or point, got "
                             f"{sampling!r}")
        noise = {k: float(cal[k]) for k in ("gyroscope_noise_density", "gyroscope_random_walk",
                                            "accelerometer_noise_density",
                                            "accelerometer_random_walk") if k in cal}
        return EurocImu(T_BS=_matrix(cal.get("T_BS", np.eye(4).ravel().tolist()),
                                     d / "sensor.yaml", "T_BS"),
                        stamps_ns=stamps[order], gyro=values[order, 0:3],
                        accel=values[order, 3:6], noise=noise,
                        sampling=sampling)

    def _ground_truth(self):
        d = self.root / "state_groundtruth_estimate0"
        if not (d / "data.csv").exists():
            return None
        rows = _read_csv(d / "data.csv", 8, keep_all=True)
        if len({len(r) for r in rows}) != 1:
            raise EurocError(f"{d / 'data.csv'}: rows of different lengths")
        stamps = rows[:, 0].astype(np.int64)
        values = rows[:, 1:].astype(float)
        T_BS = np.eye(4)
        if (d / "sensor.yaml").exists():
            cal = read_sensor_yaml(d / "sensor.yaml")
            if "T_BS" in cal:
                T_BS = _matrix(cal["T_BS"], d / "sensor.yaml", "T_BS")
        vel = values[:, 7:10] if values.shape[1] >= 10 else np.full((len(values), 3), np.nan)
        q = values[:, 3:7]
        return EurocGroundTruth(stamps_ns=stamps, position=values[:, 0:3],
                                quaternion=q / np.linalg.norm(q, axis=1, keepdims=True),
                                velocity=vel, T_BS=T_BS)

    # -- conveniences -----------------------------------------------------------------------

    def seconds(self, stamps_ns) -> np.ndarray:
        return (np.asarray(stamps_ns, np.int64) - self.t0_ns) * 1e-9

    def stereo_pairs(self):
        """(time s, left file, right file) for the stamps both cameras have."""
        c0, c1 = self.cameras
        common, i0, i1 = np.intersect1d(c0.stamps_ns, c1.stamps_ns, return_indices=True)
        return [(float(t), c0.files[a], c1.files[b])
                for t, a, b in zip(self.seconds(common), i0, i1)]

    def stereo_rig(self):
        """The rectified rig in the IMU frame I (the estimator's body)."""
        from vioquad_drake.estimation.vio.stereo_rig import StereoRig
        c0, c1 = self.cameras
        if (c0.width, c0.height) != (c1.width, c1.height):
            raise EurocError(f"{self.root}: cam0 and cam1 resolutions differ")
        T_IB = np.linalg.inv(self.imu.T_BS)
        return StereoRig.from_calibration(c0.width, c0.height, c0.K, c0.D, c1.K, c1.D,
                                          T_IB @ c0.T_BS, T_IB @ c1.T_BS)

    def body_poses(self):
        """Ground truth as (t s, position (n, 3), q_WB (n, 4)) of the body frame B, or None."""
        gt = self.ground_truth
        if gt is None:
            return None
        from vioquad_drake.core.rotations import quat_to_rotation, rotation_to_quat
        R_RS = quat_to_rotation(gt.quaternion)
        T_SB = np.linalg.inv(gt.T_BS)
        R_RB = R_RS @ T_SB[:3, :3]
        p_RB = gt.position + np.einsum("nij,j->ni", R_RS, T_SB[:3, 3])
        return self.seconds(gt.stamps_ns), p_RB, rotation_to_quat(R_RB)
