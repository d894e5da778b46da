"""The stereo front end of GtsamVio (OpenCV): rectification, grid-bucketed Shi-Tomasi corners,
KLT tracking with the IMU's rotation as the prediction, 2-point RANSAC with that rotation
known, stereo matching along the rectified rows, and keyframe selection.

Pure: no Drake, no GTSAM. Frames: I is the IMU (the estimator's body), L the rectified left
camera (optical: x right, y down, z forward). Pixels follow OpenCV (top-left pixel centre
at (0, 0)).
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np

from vioquad_drake.estimation.vio.consistency import pnp_covariance
from vioquad_drake.estimation.vio.measured_tracks import lookup, spread_out
from vioquad_drake.estimation.vio.stereo_rig import StereoRig

PNP_RETRY_FACTOR = 3.0

__all__ = ["FrontEndParams", "StereoFrame", "StereoFrontEnd", "two_point_ransac"]


@dataclasses.dataclass(frozen=True)
class FrontEndParams:
    max_features: int = 200
    grid: tuple = (8, 6)                     # cells across, down
    min_distance_px: float = 12.0
    quality_level: float = 0.01
    klt_window: int = 15                     # 21 drifted more under perspective change
    klt_levels: int = 3
    ransac_threshold_px: float = 1.0
    ransac_hypotheses: int = 64
    klt_backward_check_px: float = 0.0       # > 0: forward-backward KLT check
    pnp_threshold_px: float = 1.0            # keyframe-to-keyframe check with stereo depth
    keyframe_parallax_px: float = 12.0
    keyframe_max_interval_s: float = 0.3
    keyframe_min_tracked_fraction: float = 0.6
    min_depth_m: float = 0.3                 # nearest point the stereo search looks for
    max_depth_m: float = 40.0                # farther points are kept as mono observations
    max_row_error_px: float = 1.0
    lr_check_px: float = 0.5
    min_ncc: float = 0.8
    border_px: int = 10

    @classmethod
    def from_config(cls, config) -> "FrontEndParams":
        """From `scenario.VioConfig`."""
        return cls(max_features=config.max_features, grid=tuple(config.grid),
                   min_distance_px=config.min_distance_px,
                   ransac_threshold_px=config.ransac_threshold_px,
                   keyframe_parallax_px=config.keyframe_parallax_px,
                   keyframe_max_interval_s=config.keyframe_max_interval_s)


@dataclasses.dataclass
class StereoFrame:
    """One processed stereo frame. On keyframes `u_right` holds the right image's column of
    each feature (NaN: no stereo match, a mono observation) in the rectified pair."""
    t: float
    keyframe: bool
    ids: np.ndarray           # (n,) int64, a feature's id is its landmark's
    uv: np.ndarray            # (n, 2) rectified left pixels
    u_right: np.ndarray       # (n,)
    n_new: int = 0
    parallax_px: float = 0.0
    ms: float = 0.0
    # On keyframes after the first: vision's own motion since the previous keyframe (PnP of
    # the tracks with their stereo depth there), the keyframe camera's pose in the current
    # camera (4x4; None: no consensus), its covariance (6x6, [rvec, tvec]) and the PnP inlier
    # fraction (None: not tried).
    vision_T_cur_kf: np.ndarray | None = None
    vision_covariance: np.ndarray | None = None
    vision_inlier_fraction: float | None = None
    vision_strict: bool = True        # PnP's consensus at its own threshold, not the retry's

    @property
    def n_stereo(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.u_right)))


def rotation_homography(K, R_cur_prev) -> np.ndarray:
    """The infinite homography: where a far point seen at pixel p moves under rotation R."""
    return K @ R_cur_prev @ np.linalg.inv(K)


def apply_homography(H, uv) -> np.ndarray:
    p = np.hstack([uv, np.ones((len(uv), 1))]) @ H.T
    return p[:, :2] / p[:, 2:3]


def two_point_ransac(f_prev, f_cur, R_cur_prev, threshold_rad, hypotheses, rng):
    """Inliers of x_cur^T [t]x R x_prev = 0 with the rotation known: two correspondences fix
    the translation's direction. f_* are normalised image points (n, 3) with z = 1. The
    residual is the angle of the current ray from the epipolar plane. Pure rotation
    (t -> 0) is handled: then every consistent point has a near-zero residual."""
    n = len(f_prev)
    if n < 5:
        return np.ones(n, dtype=bool)
    g = f_prev @ R_cur_prev.T                              # rotated previous rays
    normals = np.cross(g, f_cur)                           # (n, 3): t . normal_i = 0
    pairs = rng.integers(0, n, size=(hypotheses, 2))
    T = np.cross(normals[pairs[:, 0]], normals[pairs[:, 1]])
    norms = np.linalg.norm(T, axis=1)
    T = T[norms > 1e-12] / norms[norms > 1e-12, None]
    if len(T) == 0:
        return np.ones(n, dtype=bool)
    # distance of the current ray from the plane spanned by t and the rotated previous ray:
    # |(t x g) . f| / |t x g|, with (t x g) . f = t . (g x f) = t . normal
    numerator = np.abs(T @ (normals / np.linalg.norm(f_cur, axis=1, keepdims=True)).T)
    tg_sq = (np.sum(g * g, axis=1)[None, :] - (T @ g.T) ** 2)    # |t x g|^2, |t| = 1
    residual = numerator / np.sqrt(np.maximum(tg_sq, 1e-6))
    inliers = residual < threshold_rad
    best = int(np.argmax(inliers.sum(axis=1)))
    return inliers[best]


class StereoFrontEnd:
    """Feature tracks over a stereo sequence. Call `process` once per frame, in time order."""

    def __init__(self, rig: StereoRig, params: FrontEndParams = FrontEndParams(), seed: int = 0):
        self.rig, self.p = rig, params
        self._rng = np.random.default_rng(seed)
        self._K_inv = np.linalg.inv(rig.K)
        self._klt = dict(winSize=(params.klt_window, params.klt_window),
                         maxLevel=params.klt_levels,
                         criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        self.reset()

    def reset(self):
        self._prev = None
        self._uv = np.zeros((0, 2), np.float32)
        self._ids = np.zeros(0, np.int64)
        self._disparity = np.zeros(0)
        self._kf_uv = np.zeros((0, 2))            # each track's pixel at the last keyframe
        self._kf_t = -np.inf
        self._kf_count = 0
        self._R_cur_kf = np.eye(3)
        self._next_id = 0
        self._mids = np.zeros(0, np.int64)        # each track's measurement id (-1: images)
        self._seen = np.zeros(0, np.int64)        # measurement ids ever tracked, still given

    @property
    def n_tracked(self) -> int:
        return len(self._ids)

    def process(self, t: float, left, right, R_prev_cur=None, T_kf_cur=None) -> StereoFrame:
        """Track into a new stereo frame. `R_prev_cur` is the rotation of the IMU frame from
        the previous frame to this one (from the gyro), the prediction for KLT and RANSAC;
        `T_kf_cur` (4x4, optional) the IMU's predicted motion since the last keyframe, the
        starting guess of the keyframe's PnP check."""
        start = time.perf_counter()
        left, right = self.rig.rectify(left, right)
        R_cur_prev = self._rotation_in_camera(R_prev_cur)
        if self._prev is not None and len(self._ids):
            self._track(left, R_cur_prev)
        return self._finish(t, start, R_cur_prev, T_kf_cur, left, lambda: self._detect(left),
                            lambda: self._match_stereo(left, right))

    def process_tracks(self, t: float, features, R_prev_cur=None, T_kf_cur=None) -> StereoFrame:
        """The measurement-level entry (core.measurements.StereoFeatures, rectified pixels):
        the given tracks replace KLT, corner detection and stereo matching; RANSAC, the
        keyframe choice and check and everything after are those of `process`."""
        start = time.perf_counter()
        R_cur_prev = self._rotation_in_camera(R_prev_cur)
        if self._prev is not None and len(self._ids):
            self._follow(features, R_cur_prev)
        self._seen = self._seen[np.isin(self._seen, features.track_ids)]
        return self._finish(t, start, R_cur_prev, T_kf_cur, features,
                            lambda: self._add_measured(features),
                            lambda: self._measured_stereo(features))

    def _rotation_in_camera(self, R_prev_cur):
        R_IL = self.rig.R_IL
        R_Lprev_Lcur = (R_IL.T @ R_prev_cur @ R_IL) if R_prev_cur is not None else np.eye(3)
        return R_Lprev_Lcur.T

    def _finish(self, t, start, R_cur_prev, T_kf_cur, current, detect, match) -> StereoFrame:
        self._R_cur_kf = R_cur_prev @ self._R_cur_kf
        parallax = self._parallax()
        keyframe = (self._prev is None
                    or t - self._kf_t >= self.p.keyframe_max_interval_s - 1e-9
                    or parallax >= self.p.keyframe_parallax_px
                    or self.n_tracked < self.p.keyframe_min_tracked_fraction * self._kf_count)
        n_new = 0
        u_right = np.full(len(self._ids), np.nan)
        vision = (None, None, None, False)
        if keyframe:
            if self._prev is not None:
                vision = self._check_against_keyframe(T_kf_cur)
            n_new = detect()
            u_right = match()
            self._kf_uv = self._uv.astype(float).copy()
            self._kf_t, self._kf_count = t, len(self._ids)
            self._R_cur_kf = np.eye(3)
        self._prev = current
        return StereoFrame(t=t, keyframe=keyframe, ids=self._ids.copy(),
                           uv=self._uv.astype(float), u_right=u_right, n_new=n_new,
                           parallax_px=parallax, ms=(time.perf_counter() - start) * 1e3,
                           vision_T_cur_kf=vision[0], vision_covariance=vision[1],
                           vision_inlier_fraction=vision[2], vision_strict=vision[3])

    # -- steps -----------------------------------------------------------------------------

    def _keep(self, mask):
        self._uv, self._ids = self._uv[mask], self._ids[mask]
        self._disparity, self._kf_uv = self._disparity[mask], self._kf_uv[mask]
        self._mids = self._mids[mask]

    def _inside(self, uv, margin) -> np.ndarray:
        return ((uv[:, 0] >= margin) & (uv[:, 0] <= self.rig.width - 1 - margin)
                & (uv[:, 1] >= margin) & (uv[:, 1] <= self.rig.height - 1 - margin))

    def _track(self, image, R_cur_prev):
        H = rotation_homography(self.rig.K, R_cur_prev)
        guess = apply_homography(H, self._uv.astype(float)).astype(np.float32)
        uv, status, _ = cv2.calcOpticalFlowPyrLK(
            self._prev, image, self._uv.reshape(-1, 1, 2), guess.reshape(-1, 1, 2).copy(),
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **self._klt)
        uv = uv.reshape(-1, 2)
        ok = (status.ravel() == 1) & self._inside(uv, 1.0) & np.all(np.isfinite(uv), axis=1)
        if self.p.klt_backward_check_px > 0:
            # tracked back, a point must land where it started (appearance changes that
            # KLT follows unreliably - foreshortening, occlusion edges - do not)
            back, status_b, _ = cv2.calcOpticalFlowPyrLK(
                image, self._prev, uv.reshape(-1, 1, 2).astype(np.float32),
                self._uv.reshape(-1, 1, 2).copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
                **self._klt)
            ok &= (status_b.ravel() == 1) & (np.linalg.norm(back.reshape(-1, 2) - self._uv, axis=1)
                                              <= self.p.klt_backward_check_px)
        prev_uv = self._uv
        self._uv = uv
        self._keep(ok)
        self._reject_outliers(prev_uv[ok], R_cur_prev)

    def _follow(self, features, R_cur_prev):
        """Measured tracks in place of KLT: a track continues where its measurement id does."""
        at = lookup(features.track_ids, self._mids)
        if len(features.uv_left) == 0:        # nothing measured (the scene out of view)
            at = np.full(len(self._mids), -1)
            uv = np.full((len(self._mids), 2), np.nan)
        else:
            uv = np.where(at[:, None] >= 0, features.uv_left[np.maximum(at, 0)], np.nan)
        ok = (at >= 0) & self._inside(uv, 1.0) & np.all(np.isfinite(uv), axis=1)
        prev_uv = self._uv
        self._uv = uv.astype(np.float32)
        self._keep(ok)
        self._reject_outliers(prev_uv[ok], R_cur_prev)

    def _reject_outliers(self, prev_uv, R_cur_prev):
        """2-point RANSAC of the tracks from their previous pixels with the rotation known."""
        if len(self._ids) >= 5:
            f_prev = np.hstack([prev_uv, np.ones((len(prev_uv), 1))]) @ self._K_inv.T
            f_cur = np.hstack([self._uv, np.ones((len(self._uv), 1))]) @ self._K_inv.T
            inliers = two_point_ransac(f_prev, f_cur, R_cur_prev,
                                       self.p.ransac_threshold_px / self.rig.fx,
                                       self.p.ransac_hypotheses, self._rng)
            self._keep(inliers)

    def _check_against_keyframe(self, T_kf_cur):
        """PnP RANSAC of the tracks with stereo depth at the last keyframe: catches the slow
        drift along epipolar lines that frame-to-frame epipolar RANSAC cannot see. Returns
        (T_cur_kf of the left camera from vision, inlier fraction): the consistency test's
        measurement (vio/consistency.py), its covariance ([rvec, tvec], from the inliers'
        residuals), the inlier fraction and whether the consensus held at the first threshold
        (not only at the retry's); None for the pose with too few tracks to try."""
        rig, d = self.rig, self._disparity
        have = np.isfinite(d) & (d > 0)
        if np.count_nonzero(have) < 8:
            return None, None, None, False
        z = rig.fx * rig.baseline / d[have]
        kf_uv = self._kf_uv[have]
        points = np.column_stack([(kf_uv[:, 0] - rig.cx) / rig.fx * z,
                                  (kf_uv[:, 1] - rig.cy) / rig.fy * z, z])
        R_cur_kf, t_cur_kf = self._R_cur_kf, np.zeros(3)
        if T_kf_cur is not None:
            T_L = np.linalg.inv(rig.T_IL) @ np.asarray(T_kf_cur, float) @ rig.T_IL   # L_kf -> L_cur
            T_cur_kf = np.linalg.inv(T_L)
            R_cur_kf, t_cur_kf = T_cur_kf[:3, :3], T_cur_kf[:3, 3]
        rvec0, _ = cv2.Rodrigues(R_cur_kf)
        # A noisy or blurred camera (track noise 0.5-1 px) leaves fewer than half the tracks
        # within 1 px of any pose: then once more at PNP_RETRY_FACTOR times the threshold
        # (measured: consensus lost for 5 s under 1.8 px blur and 2.9 grey levels of noise,
        # while a bias step went unseen). The covariance comes from the inliers' residuals, so
        # a wider threshold widens the test's C_v rather than loosening the test.
        for threshold in (self.p.pnp_threshold_px, PNP_RETRY_FACTOR * self.p.pnp_threshold_px):
            ok, rvec, tvec, inliers = cv2.solvePnPRansac(
                points, self._uv[have].astype(float), rig.K, None, rvec0.copy(),
                t_cur_kf.reshape(3, 1).copy(), useExtrinsicGuess=True, iterationsCount=50,
                reprojectionError=threshold, confidence=0.99, flags=cv2.SOLVEPNP_ITERATIVE)
            fraction = 0.0 if inliers is None else len(inliers) / len(points)
            if ok and inliers is not None and len(inliers) >= 0.5 * len(points):
                break
        else:
            return None, None, fraction, False  # no consensus: the back end's rejection decides
        inl = inliers.ravel()
        cov = pnp_covariance(points[inl], self._uv[have][inl].astype(float), rvec, tvec, rig.K)
        keep = np.ones(len(self._ids), bool)
        idx = np.flatnonzero(have)
        outlier = np.ones(len(idx), bool)
        outlier[inliers.ravel()] = False
        keep[idx[outlier]] = False
        self._keep(keep)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], np.ravel(tvec)
        return T, cov, fraction, threshold == self.p.pnp_threshold_px

    def _parallax(self) -> float:
        """Median rotation-compensated displacement of the tracks since the last keyframe."""
        if not len(self._ids):
            return 0.0
        H = rotation_homography(self.rig.K, self._R_cur_kf)
        moved = np.linalg.norm(self._uv - apply_homography(H, self._kf_uv), axis=1)
        return float(np.median(moved))

    def _detect(self, image) -> int:
        p = self.p
        need = p.max_features - len(self._ids)
        if need <= 0:
            return 0
        mask = np.zeros(image.shape, np.uint8)
        b = p.border_px
        mask[b:-b, b:-b] = 255
        for u, v in self._uv:
            cv2.circle(mask, (int(round(u)), int(round(v))), int(p.min_distance_px), 0, -1)
        # plenty of candidates: the strongest few hundred cluster on the most contrasted surfaces
        corners = cv2.goodFeaturesToTrack(image, maxCorners=max(1000, 5 * need),
                                          qualityLevel=p.quality_level,
                                          minDistance=p.min_distance_px, mask=mask,
                                          blockSize=3)
        if corners is None:
            return 0
        return self._accept(corners.reshape(-1, 2), np.full(len(corners), -1, np.int64))

    def _accept(self, corners, mids) -> int:
        """New tracks from candidate corners (strongest first): up to max_features, at most
        a grid cell's quota in each cell."""
        p = self.p
        need = p.max_features - len(self._ids)
        gx, gy = p.grid
        cw, ch = self.rig.width / gx, self.rig.height / gy
        quota = int(np.ceil(p.max_features / (gx * gy)))

        def cell_of(uv):
            return (np.minimum((uv[:, 1] // ch).astype(int), gy - 1) * gx
                    + np.minimum((uv[:, 0] // cw).astype(int), gx - 1))
        have = np.bincount(cell_of(self._uv), minlength=gx * gy) if len(self._uv) else \
            np.zeros(gx * gy, int)
        cells = cell_of(corners)
        order = np.argsort(cells, kind="stable")         # by cell, strongest first within
        sorted_cells = cells[order]
        first = np.searchsorted(sorted_cells, sorted_cells)
        rank = np.empty(len(cells), int)
        rank[order] = np.arange(len(cells)) - first
        chosen = np.flatnonzero(rank < quota - have[cells])[:need]
        accepted = corners[chosen]
        n = len(accepted)
        if n:
            self._mids = np.concatenate([self._mids, mids[chosen]])
            self._uv = np.vstack([self._uv, accepted.astype(np.float32)])
            self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + n)])
            self._next_id += n
            self._disparity = np.concatenate([self._disparity, np.full(n, np.nan)])
            self._kf_uv = np.vstack([self._kf_uv, accepted.astype(float)])
        return n

    def _row_search(self, left, right, uv) -> np.ndarray:
        """Disparity by normalised cross-correlation along the rectified row (NaN: none)."""
        p, half = self.p, 5
        d_max = int(np.ceil(self.rig.fx * self.rig.baseline / p.min_depth_m))
        out = np.full(len(uv), np.nan)
        h, w = left.shape
        for i, (u, v) in enumerate(uv):
            ui, vi = int(round(u)), int(round(v))
            if vi - half < 0 or vi + half >= h or ui - half < 0 or ui + half >= w:
                continue
            patch = left[vi - half:vi + half + 1, ui - half:ui + half + 1]
            lo = max(ui - d_max - half, 0)
            strip = right[vi - half:vi + half + 1, lo:ui + half + 1]
            if strip.shape[1] < 2 * half + 3:
                continue
            score = cv2.matchTemplate(strip, patch, cv2.TM_CCOEFF_NORMED).ravel()
            k = int(np.argmax(score))
            if score[k] < p.min_ncc:
                continue
            lobe = 2 * half + 1                            # the main peak's width
            others = np.concatenate([score[:max(k - lobe, 0)], score[k + lobe + 1:]])
            if len(others) and others.max() > score[k] - 0.05:
                continue                                   # ambiguous (repeated texture)
            sub = 0.0
            if 0 < k < len(score) - 1:
                a, b_, c = score[k - 1], score[k], score[k + 1]
                denom = a - 2 * b_ + c
                sub = 0.5 * (a - c) / denom if denom < 0 else 0.0
            out[i] = ui - (lo + half + k + sub)
        return out

    def _match_stereo(self, left, right) -> np.ndarray:
        """Right-image column of each track (NaN where no consistent match)."""
        p = self.p
        n = len(self._ids)
        u_right = np.full(n, np.nan)
        if n == 0:
            return u_right
        guess_d = self._disparity.copy()
        missing = ~np.isfinite(guess_d)
        if np.any(missing):
            guess_d[missing] = self._row_search(left, right, self._uv[missing])
        have = np.isfinite(guess_d)
        if not np.any(have):
            self._disparity[:] = np.nan
            return u_right
        pl = self._uv[have].reshape(-1, 1, 2)
        guess = pl.copy()
        guess[:, 0, 0] -= guess_d[have].astype(np.float32)
        klt = dict(self._klt, maxLevel=2)
        pr, st, _ = cv2.calcOpticalFlowPyrLK(left, right, pl, guess,
                                             flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **klt)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(right, left, pr, pl.copy(),
                                                flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **klt)
        pl, pr, back = pl.reshape(-1, 2), pr.reshape(-1, 2), back.reshape(-1, 2)
        d = pl[:, 0] - pr[:, 0]
        d_min = self.rig.fx * self.rig.baseline / p.max_depth_m
        d_max = self.rig.fx * self.rig.baseline / p.min_depth_m
        ok = ((st.ravel() == 1) & (st2.ravel() == 1)
              & (np.abs(pr[:, 1] - pl[:, 1]) <= p.max_row_error_px)
              & (np.linalg.norm(back - pl, axis=1) <= p.lr_check_px)
              & (d > 0) & (d <= d_max) & (pr[:, 0] >= 0))
        disparity = np.full(n, np.nan)
        idx = np.flatnonzero(have)[ok]
        disparity[idx] = d[ok]
        self._disparity = disparity
        stereo = np.isfinite(disparity) & (disparity >= d_min)
        u_right[stereo] = self._uv[stereo, 0] - disparity[stereo]
        return u_right

    # -- measurement-level input -------------------------------------------------------------

    def _add_measured(self, features) -> int:
        """The detection step on measured tracks: points not tracked before, off the border
        and min_distance_px from the tracks and each other, strongest first, as the
        detector's mask and minimum distance keep them."""
        p = self.p
        if p.max_features - len(self._ids) <= 0 or not len(features):
            return 0
        b = p.border_px
        uv = features.uv_left
        fresh = (~np.isin(features.track_ids, self._seen) & np.all(np.isfinite(uv), axis=1)
                 & (uv[:, 0] >= b) & (uv[:, 0] < self.rig.width - b)
                 & (uv[:, 1] >= b) & (uv[:, 1] < self.rig.height - b))
        idx = np.flatnonzero(fresh)
        idx = idx[np.argsort(-features.strength[idx], kind="stable")]
        idx = idx[spread_out(uv[idx], self._uv, p.min_distance_px)]
        before = len(self._ids)
        n = self._accept(uv[idx], features.track_ids[idx])
        self._seen = np.concatenate([self._seen, self._mids[before:]])
        return n

    def _measured_stereo(self, features) -> np.ndarray:
        """Right-image column of each track from its measurement, with the depth gates of
        `_match_stereo` (NaN where none)."""
        p, n = self.p, len(self._ids)
        at = lookup(features.track_ids, self._mids)
        u_r = np.where(at >= 0, features.u_right[np.maximum(at, 0)], np.nan) if n else \
            np.zeros(0)
        d = self._uv[:, 0] - u_r
        d_min = self.rig.fx * self.rig.baseline / p.max_depth_m
        d_max = self.rig.fx * self.rig.baseline / p.min_depth_m
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(d) & (d > 0) & (d <= d_max)
            self._disparity = np.where(ok, d, np.nan)
            stereo = ok & (d >= d_min)
        u_right = np.full(n, np.nan)
        u_right[stereo] = self._uv[stereo, 0] - d[stereo]
        return u_right

