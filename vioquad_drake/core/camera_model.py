"""The pure pinhole camera model (2.13) shared by the planner, PAMPC, the pad estimator and
the metrics: intrinsics, the mount X_BC on the body, projection and the in-image test.

Camera frame C is optical (x right, y down, z along the optical axis), as Drake's
RgbdSensor. Pixels follow Drake's and OpenCV's convention: the centre of the top-left pixel
is (0, 0), so the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5].
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

# The default down camera mount: image up = body forward, optical axis = body -z.
DOWN_CAMERA_R_BC = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclasses.dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def half_angles(self):
        """Half field of view (x: across the width, y: across the height), radians."""
        return (float(np.arctan2(self.width / 2.0, self.fx)),
                float(np.arctan2(self.height / 2.0, self.fy)))

    @classmethod
    def from_camera_config(cls, config) -> "CameraIntrinsics":
        """From Drake's `CameraConfig` (its principal point defaults to width/2 - 0.5)."""
        cx, cy = config.principal_point()
        return cls(width=int(config.width), height=int(config.height),
                   fx=float(config.focal_x()), fy=float(config.focal_y()),
                   cx=float(cx), cy=float(cy))


class CameraModel:
    """A camera rigidly mounted on the body at X_BC."""

    def __init__(self, intrinsics: CameraIntrinsics, X_BC: RigidTransform):
        self.intrinsics = intrinsics
        self.X_BC = X_BC
        self.R_BC = X_BC.rotation().matrix()
        self.p_BC = X_BC.translation()

    @classmethod
    def from_camera_config(cls, config) -> "CameraModel":
        X_PB = config.X_PB.GetDeterministicValue()
        X_BC = config.X_BC.GetDeterministicValue()
        # CameraConfig poses the sensor body on the parent (our body) and the colour camera
        # on the sensor body: the optical frame on our body is their product.
        return cls(CameraIntrinsics.from_camera_config(config), X_PB @ X_BC)

    def X_WC(self, X_WB: RigidTransform) -> RigidTransform:
        return X_WB @ self.X_BC

    def points_in_camera(self, p_W, r_WB, R_WB) -> np.ndarray:
        """p_C for world points and body poses, broadcasting: (..., 3), (..., 3), (..., 3, 3)."""
        p_W = np.asarray(p_W, dtype=float)
        r_WB = np.asarray(r_WB, dtype=float)
        R_WB = np.asarray(R_WB, dtype=float)
        p_B = np.einsum("...ji,...j->...i", R_WB, p_W - r_WB)   # R_WB^T (p_W - r_WB)
        return (p_B - self.p_BC) @ self.R_BC                     # R_BC^T (p_B - p_BC)

    def project_camera_points(self, p_C):
        """Pixels (..., 2) and depth (...,) of points in C. Depth <= 0 gives NaN pixels."""
        p_C = np.asarray(p_C, dtype=float)
        z = p_C[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            safe = np.where(z > 0, z, np.nan)
            u = self.intrinsics.fx * p_C[..., 0] / safe + self.intrinsics.cx
            v = self.intrinsics.fy * p_C[..., 1] / safe + self.intrinsics.cy
        return np.stack([u, v], axis=-1), z

    def project_many(self, p_W, r_WB, R_WB):
        """Vectorised projection over points and/or poses: pixels (..., 2), depth (...,)."""
        return self.project_camera_points(self.points_in_camera(p_W, r_WB, R_WB))

    def project(self, p_W, X_WB: RigidTransform):
        """(u, v, depth) of one world point seen from body pose X_WB."""
        uv, z = self.project_many(p_W, X_WB.translation(), X_WB.rotation().matrix())
        return float(uv[0]), float(uv[1]), float(z)

    def in_image(self, uv, depth, margin_px: float = 0.0) -> np.ndarray:
        """True where the point is in front of the camera and inside the image border."""
        uv = np.asarray(uv, dtype=float)
        depth = np.asarray(depth, dtype=float)
        w, h = self.intrinsics.width, self.intrinsics.height
        with np.errstate(invalid="ignore"):
            return ((depth > 0)
                    & (uv[..., 0] >= -0.5 + margin_px) & (uv[..., 0] <= w - 0.5 - margin_px)
                    & (uv[..., 1] >= -0.5 + margin_px) & (uv[..., 1] <= h - 0.5 - margin_px))

    def pixel_distance_to_principal_point(self, uv) -> np.ndarray:
        uv = np.asarray(uv, dtype=float)
        return np.hypot(uv[..., 0] - self.intrinsics.cx, uv[..., 1] - self.intrinsics.cy)


def down_camera_mount(p_BC=(0.0, 0.0, -0.05)) -> RigidTransform:
    return RigidTransform(RotationMatrix(DOWN_CAMERA_R_BC), np.asarray(p_BC, dtype=float))
