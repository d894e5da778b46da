"""The landing pad's pose in the camera frame from all detected pad tags at once (pure functions).

Every detected tag's four corners and their positions in A (the layout YAML) make one planar
board: `cv2.solvePnPGeneric(SOLVEPNP_IPPE)` gives both planar solutions, each refined by
`solvePnPRefineLM` (reprojection error); a tag whose corners miss the fit by more than the
threshold is dropped and the rest refitted. The covariance comes from the fit's Jacobian and
residual: sigma^2 (J^T J)^-1 with sigma^2 = SSR / (2N - 6), floored at `pixel_sigma_floor`
(rendered corners can fit to 0.05 px, which would claim an accuracy no camera has).

Covariances of poses are 6x6 over the perturbation [dtheta (3), dp (3)] with
R = exp([dtheta]x) R_hat, p = p_hat + dp, both expressed in the frame the pose is measured in
(C for X_CA; W for X_WA after `covariance_in_world`): Drake's spatial order, rotation first.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vioquad_drake.core.rotations import skew, so3_left_jacobian


@dataclasses.dataclass
class PadPoseFit:
    X_CA: RigidTransform
    covariance: np.ndarray          # 6x6 in C, [dtheta, dp]
    rms_px: float                   # reprojection RMS over the used corners
    tag_ids: tuple                  # tags used in the fit
    rejected_ids: tuple             # tags dropped as reprojection outliers
    alternative: RigidTransform | None = None   # the other planar (IPPE) solution, if it fits
    alternative_rms_px: float = math.inf

    @property
    def n_points(self) -> int:
        return 4 * len(self.tag_ids)


def _transform(rvec, tvec) -> RigidTransform:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))
    return RigidTransform(RotationMatrix(R), np.asarray(tvec, dtype=float).reshape(3))


def _residuals(obj, img, K, rvec, tvec):
    projected, jac = cv2.projectPoints(obj, rvec, tvec, K, None)
    return projected.reshape(-1, 2) - img, jac[:, :6]


def _faces_camera(rvec, tvec) -> bool:
    """The pad's top (+z_A) faces the camera and the pad is in front of it."""
    R, _ = cv2.Rodrigues(rvec)
    t = tvec.reshape(3)
    return bool(t[2] > 0.0 and float(R[:, 2] @ t) < 0.0)


def _fit(obj, img, K):
    """Both IPPE solutions refined by LM, best first: [(rms, rvec, tvec), ...]."""
    try:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    except cv2.error:
        return []
    out = []
    for rvec, tvec in zip(rvecs[:n], tvecs[:n]):
        rvec, tvec = rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy()
        cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            continue
        if not _faces_camera(rvec, tvec):
            continue
        r, _ = _residuals(obj, img, K, rvec, tvec)
        out.append((float(np.sqrt(np.mean(r**2))), rvec, tvec))
    return sorted(out, key=lambda s: s[0])


def fit_covariance(obj, img, K, rvec, tvec, pixel_sigma_floor: float) -> np.ndarray:
    """6x6 covariance of X_CA over [dtheta_C, dp_C] from the Jacobian and residual."""
    r, J = _residuals(obj, img, K, rvec, tvec)
    dof = r.size - 6
    sigma2 = float(np.sum(r**2)) / dof if dof > 0 else 0.0
    sigma2 = max(sigma2, pixel_sigma_floor**2)
    cov_rt = sigma2 * np.linalg.pinv(J.T @ J)
    # rvec perturbation -> rotation perturbation in C.
    G = np.zeros((6, 6))
    G[:3, :3] = so3_left_jacobian(rvec)
    G[3:, 3:] = np.eye(3)
    cov = G @ cov_rt @ G.T
    return 0.5 * (cov + cov.T)


def covariance_in_world(cov_C: np.ndarray, R_WC: np.ndarray, p_CA=None,
                        camera_position_std: float = 0.0,
                        camera_attitude_std: float = 0.0) -> np.ndarray:
    """Covariance of X_WA = X_WC X_CA: the fit's, rotated by R_WC, plus an isotropic error of the
    camera pose X_WC (from the state estimate, which carries no covariance of its own): a
    position error moves the pad alike, an attitude error dtheta turns it and moves it by
    dtheta x (R_WC p_CA), the lever arm of the range."""
    T = np.zeros((6, 6))
    T[:3, :3] = R_WC
    T[3:, 3:] = R_WC
    cov = T @ cov_C @ T.T
    if p_CA is not None and (camera_position_std > 0.0 or camera_attitude_std > 0.0):
        S = -skew(R_WC @ np.asarray(p_CA, dtype=float))      # dp = dtheta x r = -[r]x dtheta
        G = np.vstack([np.eye(3), S])                        # [dtheta_WA; dp_WA] per dtheta_WC
        cov = cov + camera_attitude_std**2 * G @ G.T
        cov[3:, 3:] += camera_position_std**2 * np.eye(3)
    return cov


def solve_pad_pose(detections, layout, K, max_reprojection_px: float = 3.0,
                   pixel_sigma_floor: float = 0.3) -> PadPoseFit | None:
    """The pad pose X_CA from detections of pad tags (ids already gated), or None when no
    fit stays within `max_reprojection_px` (RMS over the corners and per tag)."""
    K = np.asarray(K, dtype=float)
    tags = {d.tag_id: d for d in detections}
    rejected = []
    while tags:
        ids = sorted(tags)
        obj = np.concatenate([layout.tag(i).corners_A for i in ids]).astype(np.float64)
        img = np.concatenate([tags[i].corners for i in ids]).astype(np.float64)
        solutions = _fit(obj, img, K)
        if not solutions:
            return None
        rms, rvec, tvec = solutions[0]
        r, _ = _residuals(obj, img, K, rvec, tvec)
        per_tag = np.sqrt(np.mean(r.reshape(len(ids), 8)**2, axis=1))
        worst = int(np.argmax(per_tag))
        if per_tag[worst] > max_reprojection_px:
            if len(ids) == 1:
                return None
            rejected.append(ids[worst])
            del tags[ids[worst]]
            continue
        cov = fit_covariance(obj, img, K, rvec, tvec, pixel_sigma_floor)
        if not np.all(np.isfinite(cov)):
            return None
        alternative, alt_rms = None, math.inf
        if len(solutions) > 1 and solutions[1][0] <= max_reprojection_px:
            alt_rms, alt_r, alt_t = solutions[1]
            alternative = _transform(alt_r, alt_t)
        return PadPoseFit(X_CA=_transform(rvec, tvec), covariance=cov, rms_px=rms,
                          tag_ids=tuple(ids), rejected_ids=tuple(sorted(rejected)),
                          alternative=alternative, alternative_rms_px=alt_rms)
    return None


def pad_centre_pixel(X_CA: RigidTransform, K) -> np.ndarray:
    """The pinhole projection of the pad centre (thesis 5.2): (u_A, v_A)."""
    p = X_CA.translation()
    K = np.asarray(K, dtype=float)
    return np.array([K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]])


def normal_angle_from_vertical(R_WA) -> float:
    """Angle between the pad's normal z_A and world up z_W."""
    R = R_WA.matrix() if hasattr(R_WA, "matrix") else np.asarray(R_WA)
    return float(math.acos(max(-1.0, min(1.0, R[2, 2]))))
