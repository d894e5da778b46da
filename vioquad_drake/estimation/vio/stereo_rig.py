"""The stereo pair as the VIO's front end sees it (OpenCV): the rectified left camera, the
baseline, the pose in the IMU frame and the rectification maps, built from an ideal pair or
from two calibrated cameras; and the conversion of any image to 8-bit grey."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["StereoRig", "to_gray"]


class StereoRig:
    """The stereo pair as the estimator uses it: the rectified left camera L (pinhole fx, fy,
    cx, cy, no distortion), the baseline along L's +x, the pose T_IL (4x4) of L in the IMU
    frame, and the rectification maps (None for an ideal, already rectified pair)."""

    def __init__(self, width, height, fx, fy, cx, cy, baseline, T_IL, maps=None):
        if not (baseline > 0 and fx > 0 and fy > 0):
            raise ValueError(f"stereo rig: need fx, fy, baseline > 0 (right camera on the left "
                             f"camera's +x), got fx={fx}, fy={fy}, baseline={baseline}")
        self.width, self.height = int(width), int(height)
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.baseline = float(baseline)
        self.T_IL = np.asarray(T_IL, dtype=float)
        self.maps = maps

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def R_IL(self) -> np.ndarray:
        return self.T_IL[:3, :3]

    @classmethod
    def from_calibration(cls, width, height, K0, D0, K1, D1, T_IC0, T_IC1) -> "StereoRig":
        """From two calibrated cameras (radtan distortion D, poses T_IC in the IMU frame)."""
        K0, K1 = np.asarray(K0, float), np.asarray(K1, float)
        D0 = np.zeros(4) if D0 is None else np.asarray(D0, float).ravel()
        D1 = np.zeros(4) if D1 is None else np.asarray(D1, float).ravel()
        T_C1C0 = np.linalg.inv(np.asarray(T_IC1, float)) @ np.asarray(T_IC0, float)
        R, t = T_C1C0[:3, :3], T_C1C0[:3, 3]
        ideal = (not D0.any() and not D1.any() and np.allclose(K0, K1)
                 and np.allclose(R, np.eye(3), atol=1e-9) and abs(t[1]) + abs(t[2]) < 1e-9)
        if ideal:
            return cls(width, height, K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2], -t[0], T_IC0)
        size = (int(width), int(height))
        R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(K0, D0, K1, D1, size, R, t.reshape(3, 1),
                                                    flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
        if abs(P2[1, 3]) > 1e-6 * abs(P2[0, 3]):
            raise ValueError("stereo rig: the cameras are stacked vertically; this front end "
                             "matches along rows (a horizontal pair)")
        maps = (cv2.initUndistortRectifyMap(K0, D0, R1, P1, size, cv2.CV_16SC2),
                cv2.initUndistortRectifyMap(K1, D1, R2, P2, size, cv2.CV_16SC2))
        T_C0L = np.eye(4)
        T_C0L[:3, :3] = R1.T          # p_L = R1 p_C0
        baseline = -P2[0, 3] / P2[0, 0]
        return cls(width, height, P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2], baseline,
                   np.asarray(T_IC0, float) @ T_C0L, maps)

    def rectify(self, left, right):
        left, right = to_gray(left), to_gray(right)
        if left.shape != (self.height, self.width) or right.shape != left.shape:
            raise ValueError(f"stereo images of shape {left.shape} and {right.shape}; the rig "
                             f"expects ({self.height}, {self.width})")
        if self.maps is None:
            return left, right
        (l1, l2), (r1, r2) = self.maps
        return (cv2.remap(left, l1, l2, cv2.INTER_LINEAR),
                cv2.remap(right, r1, r2, cv2.INTER_LINEAR))


def to_gray(image) -> np.ndarray:
    """uint8 grayscale from gray, RGB or RGBA (Drake's ImageRgba8U data)."""
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3:
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        image = cv2.cvtColor(np.ascontiguousarray(image), code)
    if image.dtype != np.uint8:
        raise ValueError(f"expected 8-bit images, got {image.dtype}")
    return np.ascontiguousarray(image)
