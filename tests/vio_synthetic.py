"""Synthetic stereo-inertial data with exact geometry, for the VIO tests that must not depend
on the renderer: a textured room (ground and four walls) ray-cast per pixel through any
pinhole + radtan camera, a flat-output trajectory (take-off from rest, lawnmower legs) and
the IMU it implies (specific force [0, 0, tau] and body rates from differential flatness)
with EuRoC-like noise and bias walk. `write_euroc` stores it in the EuRoC ASL layout."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter

from vioquad_drake.core.flatness import flat_to_state
from vioquad_drake.core.port_types import KIND_SEARCH
from vioquad_drake.core.references import rest_to_rest_reference, segment_duration
from vioquad_drake.core.rotations import quat_to_rotation


def _texture(rng, size=1024):
    tex = np.zeros((size, size), np.float32)
    for sigma, weight in ((1.5, 1.0), (4.0, 1.5), (12.0, 2.0)):
        layer = gaussian_filter(rng.standard_normal((size, size)).astype(np.float32), sigma,
                                mode="wrap")
        tex += weight * layer / layer.std()
    tex = (tex - tex.mean()) / tex.std()
    return np.clip(128 + 45 * tex, 0, 255).astype(np.float32)


class TexturedRoom:
    """Ground z = 0 and walls at the box's sides, each with its own random texture."""

    def __init__(self, seed=0, x=(-6.0, 10.0), y=(-6.0, 10.0), height=8.0, px_per_m=100.0):
        rng = np.random.default_rng(seed)
        self.x, self.y, self.height, self.ppm = x, y, height, px_per_m
        self.texture = _texture(rng)
        # (axis, value, (tex axis a, tex axis b), texture offset)
        self.planes = [(2, 0.0, (0, 1)), (0, x[0], (1, 2)), (0, x[1], (1, 2)),
                       (1, y[0], (0, 2)), (1, y[1], (0, 2))]
        self.offsets = rng.uniform(0, 1024, size=(len(self.planes), 2))

    def render(self, rays_C, shape, R_WC, p_WC):
        """Gray image and depth (z in the camera) for rays (N, 3) with z = 1."""
        M = R_WC.T.astype(np.float32)      # (N, 3) @ (3, 3) by columns: BLAS is slow here
        d = rays_C[:, 0:1] * M[0] + rays_C[:, 1:2] * M[1] + rays_C[:, 2:3] * M[2]
        best_t = np.full(len(d), np.inf, np.float32)
        tex_u = np.zeros(len(d), np.float32)
        tex_v = np.zeros(len(d), np.float32)
        lo = (self.x[0] - 1e-4, self.y[0] - 1e-4, -1e-4)
        hi = (self.x[1] + 1e-4, self.y[1] + 1e-4, self.height + 1e-4)
        for k, (axis, value, (a, b)) in enumerate(self.planes):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (np.float32(value - p_WC[axis]) / d[:, axis])
            ha = np.float32(p_WC[a]) + t * d[:, a]
            hb = np.float32(p_WC[b]) + t * d[:, b]
            ok = ((t > 0.01) & (t < best_t) & (ha >= lo[a]) & (ha <= hi[a])
                  & (hb >= lo[b]) & (hb <= hi[b]))
            best_t[ok] = t[ok]
            tex_u[ok] = ha[ok] * self.ppm + self.offsets[k, 0]
            tex_v[ok] = hb[ok] * self.ppm + self.offsets[k, 1]
        size = self.texture.shape[0]
        img = cv2.remap(self.texture, np.mod(tex_u, size).reshape(shape),
                        np.mod(tex_v, size).reshape(shape), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_WRAP)
        img[~np.isfinite(best_t).reshape(shape)] = 200.0          # sky
        return np.clip(img, 0, 255).astype(np.uint8), best_t.reshape(shape)


def pixel_rays(K, D, width, height):
    """Normalised rays (z = 1) of every pixel centre of a (distorted) camera."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    if D is None or not np.any(D):
        xy = (pts.reshape(-1, 2) - [K[0, 2], K[1, 2]]) / [K[0, 0], K[1, 1]]
    else:
        xy = cv2.undistortPoints(pts, K, np.asarray(D, float), R=np.eye(3), P=np.eye(3),
                                 criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40,
                                           1e-9))
        xy = xy.reshape(-1, 2)
    return np.hstack([xy, np.ones((len(xy), 1))]).astype(np.float32)


@dataclasses.dataclass
class Flight:
    t_imu: np.ndarray
    imu: np.ndarray          # (n, 6) [a_B, omega_B], noisy
    truth_t: np.ndarray
    truth: np.ndarray        # (n, 13) [r, v, q_WB, omega_B] at the IMU times
    bias: np.ndarray         # (n, 6) the true biases [accel, gyro]


def lawnmower_flight(duration=20.0, rest=1.5, seed=0, rate=200.0, noise=True,
                     gyro_density=1.7e-4, accel_density=2e-3, gyro_walk=1.9e-5,
                     accel_walk=3e-3, start=(0.0, 0.0, 0.1), yaw=0.0) -> Flight:
    """At rest on the ground for `rest` s, then take off and fly legs at 1.5 m at ~1 m/s."""
    start = np.asarray(start, float)
    legs = [start, start + [0, 0, 1.4], [4, 0, 1.5], [4, 1.5, 1.5], [0, 1.5, 1.7],
            [0, 3, 1.5], [4, 3, 1.3], [4, 4, 1.6], [0, 4, 1.5]]
    yaws = [yaw, yaw, yaw, yaw + 0.6, yaw + 0.2, yaw - 0.3, yaw, yaw + 0.4, yaw]
    durations = [segment_duration(float(np.linalg.norm(np.subtract(b, a))), 1.0, accel=1.5)
                 for a, b in zip(legs[:-1], legs[1:])]
    ref = rest_to_rest_reference(rest, legs, yaws, durations, KIND_SEARCH)
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    pos, vel, acc, jerk, psi, psi_rate = ref.flat_outputs_extended(t)
    fs = flat_to_state(pos, vel, acc, jerk, psi, psi_rate)
    truth = np.hstack([fs.r, fs.v, fs.q, fs.omega])
    imu = np.hstack([np.stack([np.zeros_like(fs.tau), np.zeros_like(fs.tau), fs.tau], 1),
                     fs.omega])
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate
    bias = np.zeros((len(t), 6))
    if noise:
        walk = np.concatenate([np.full(3, accel_walk), np.full(3, gyro_walk)])
        b0 = np.concatenate([rng.normal(0, 0.02, 3), rng.normal(0, 0.002, 3)])
        bias = b0 + np.cumsum(rng.standard_normal((len(t), 6)) * walk * np.sqrt(dt), axis=0)
        white = np.concatenate([np.full(3, accel_density), np.full(3, gyro_density)]) / np.sqrt(dt)
        imu = imu + bias + rng.standard_normal(imu.shape) * white
    return Flight(t_imu=t, imu=imu, truth_t=t, truth=truth, bias=bias)


def rotor_vibration(t, seed=0):
    """Rotor vibration as a 200 Hz IMU reads it: per-rotor lines at 1x and 2x rotor speed
    (120-135 Hz and their blade pass), above Nyquist, so they land aliased at 50-80 Hz;
    per-axis std about 0.5-0.9 m/s^2 and 0.03 rad/s, as EuRoC V1_01 shows on its stand."""
    rng = np.random.default_rng(seed)
    accel, gyro = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    for f in rng.uniform(120.0, 135.0, 4):
        for h, a_amp, g_amp in ((1, 0.45, 0.02), (2, 0.35, 0.012)):
            phase = rng.uniform(0, 2 * np.pi, 3)
            s = np.sin(2 * np.pi * h * f * t[:, None] + phase)
            accel += a_amp * rng.uniform(0.5, 1.0, 3) * s
            gyro += g_amp * rng.uniform(0.5, 1.0, 3) * s
    return accel, gyro


def truth_at(flight: Flight, times):
    """Interpolated (position, R_WB) at given times (linear; 200 Hz makes it exact enough)."""
    idx = np.clip(np.searchsorted(flight.truth_t, times), 1, len(flight.truth_t) - 1)
    t0, t1 = flight.truth_t[idx - 1], flight.truth_t[idx]
    a = ((times - t0) / (t1 - t0))[:, None]
    x = (1 - a) * flight.truth[idx - 1] + a * flight.truth[idx]
    q = x[:, 6:10] / np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    return x[:, 0:3], quat_to_rotation(q), x


def _yaml_matrix(T):
    return "  cols: 4\n  rows: 4\n  data: [" + ", ".join(f"{v:.12g}" for v in np.ravel(T)) + "]\n"


def write_euroc(root, flight: Flight, cameras, fps=30.0, world=None, T_BI=np.eye(4),
                imu_margin_s=(0.0, 0.0), drop=()):
    """Writes mav0/{cam0,cam1,imu0,state_groundtruth_estimate0}. `cameras` is two dicts with
    K, D, T_BC (4x4), width, height. The IMU is written in its own frame I (T_BI) and may
    start before / end after the images by `imu_margin_s`. Returns the camera times."""
    root = Path(root) / "mav0"
    world = world or TexturedRoom()
    t_end = flight.t_imu[-1] - imu_margin_s[1]
    t_cam = np.arange(imu_margin_s[0] + 1e-3, t_end, 1.0 / fps)
    t_cam = np.array([t for i, t in enumerate(t_cam) if i not in set(drop)])
    p_WB, R_WB, _ = truth_at(flight, t_cam)
    for c, cam in enumerate(cameras):
        d = root / f"cam{c}"
        (d / "data").mkdir(parents=True, exist_ok=True)
        rays = pixel_rays(cam["K"], cam["D"], cam["width"], cam["height"])
        lines = ["#timestamp [ns],filename"]
        T_BC = cam["T_BC"]
        for t, p, R in zip(t_cam, p_WB, R_WB):
            img, _ = world.render(rays, (cam["height"], cam["width"]), R @ T_BC[:3, :3],
                                  p + R @ T_BC[:3, 3])
            ns = int(round(t * 1e9))
            cv2.imwrite(str(d / "data" / f"{ns}.png"), img)
            lines.append(f"{ns},{ns}.png")
        (d / "data.csv").write_text("\n".join(lines) + "\n")
        K, D = cam["K"], np.ravel(cam["D"]) if cam["D"] is not None else np.zeros(4)
        (d / "sensor.yaml").write_text(
            "%YAML:1.0\n---\nsensor_type: camera\ncomment: synthetic\nT_BS:\n" + _yaml_matrix(T_BC)
            + f"rate_hz: {fps}\nresolution: [{cam['width']}, {cam['height']}]\n"
            "camera_model: pinhole\n"
            f"intrinsics: [{K[0, 0]}, {K[1, 1]}, {K[0, 2]}, {K[1, 2]}] #fu, fv, cu, cv\n"
            "distortion_model: radial-tangential\n"
            f"distortion_coefficients: [{', '.join(str(v) for v in D)}]\n")
    # IMU on its own axes: a_I = R_IB a_B (no lever arm: I at the body origin).
    R_IB = T_BI[:3, :3].T
    d = root / "imu0"
    d.mkdir(parents=True, exist_ok=True)
    rows = ["#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
            "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"]
    for t, m in zip(flight.t_imu, flight.imu):
        a, w = R_IB @ m[:3], R_IB @ m[3:]
        rows.append(f"{int(round(t * 1e9))}," + ",".join(f"{v:.9g}" for v in (*w, *a)))
    (d / "data.csv").write_text("\n".join(rows) + "\n")
    (d / "sensor.yaml").write_text(
        "%YAML:1.0\n---\nsensor_type: imu\ncomment: synthetic\nT_BS:\n" + _yaml_matrix(T_BI)
        + "rate_hz: 200\ngyroscope_noise_density: 1.7e-4\ngyroscope_random_walk: 1.9e-5\n"
        "accelerometer_noise_density: 2.0e-3\naccelerometer_random_walk: 3.0e-3\n")
    d = root / "state_groundtruth_estimate0"
    d.mkdir(parents=True, exist_ok=True)
    rows = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
            "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
            "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"]
    for t, x, b in zip(flight.truth_t, flight.truth, flight.bias):
        rows.append(f"{int(round(t * 1e9))}," + ",".join(
            f"{v:.9g}" for v in (*x[0:3], *x[6:10], *x[3:6], *b[3:], *b[:3])))
    (d / "data.csv").write_text("\n".join(rows) + "\n")
    return t_cam


def default_stereo(distortion=None, width=752, height=480):
    """The scenario's stereo pair as two EuRoC cameras (optionally with radtan distortion)."""
    from vioquad_drake.config.scenario import StereoConfig
    from vioquad_drake.core.camera_model import CameraModel
    cfg = StereoConfig()
    model = CameraModel.from_camera_config(cfg.camera)
    T_BC0 = model.X_BC.GetAsMatrix4()
    T_C0C1 = np.eye(4)
    T_C0C1[0, 3] = cfg.baseline
    K = model.intrinsics.K
    D = None if distortion is None else np.asarray(distortion, float)
    return [dict(K=K, D=D, T_BC=T_BC0, width=width, height=height),
            dict(K=K, D=D, T_BC=T_BC0 @ T_C0C1, width=width, height=height)]


def room_landmarks(n_per_surface=3000, seed=1, room=None):
    """Random points on the room's ground and walls (the landmarks of `ProjectingFrontEnd`)."""
    room = room or TexturedRoom()
    rng = np.random.default_rng(seed)
    n = n_per_surface
    (x0, x1), (y0, y1), h = room.x, room.y, room.height
    u = lambda lo, hi: rng.uniform(lo, hi, n)
    return np.vstack([np.column_stack([u(x0, x1), u(y0, y1), np.zeros(n)]),
                      np.column_stack([np.full(n, x0), u(y0, y1), u(0, h)]),
                      np.column_stack([np.full(n, x1), u(y0, y1), u(0, h)]),
                      np.column_stack([u(x0, x1), np.full(n, y0), u(0, h)]),
                      np.column_stack([u(x0, x1), np.full(n, y1), u(0, h)])])


class ProjectingFrontEnd:
    """A stand-in for StereoFrontEnd with perfect data association: the true projections of
    known landmarks (plus pixel noise) into the ideal stereo pair, a keyframe every
    `interval` s. Tests the back end without images."""

    def __init__(self, flight, camera_model, baseline, landmarks, noise_px=0.5,
                 max_features=150, interval=0.3, seed=0, vision_noise=(1e-3, 5e-3)):
        self.flight, self.model, self.b = flight, camera_model, baseline
        # keyframes carry vision's own motion since the previous one (what PnP gives the real
        # front end): the true camera motion with (rad, m) noise, None for none
        self.vision_noise = vision_noise
        self._kf_pose = None
        self.landmarks, self.noise, self.max = landmarks, noise_px, max_features
        self.interval = interval
        self.rng = np.random.default_rng(seed)
        self.kf_t = -np.inf
        self._visible = np.zeros(0, np.int64)

    def process(self, t, left, right, R_prev_cur=None, T_kf_cur=None):
        from vioquad_drake.estimation.vio.stereo_front_end import StereoFrame
        p, R, _ = truth_at(self.flight, np.array([t]))
        uv, z = self.model.project_many(self.landmarks, p[0], R[0])
        ok = self.model.in_image(uv, z, 10) & (z > 0.3) & (z < 30)
        # keep the landmarks already tracked first (tracks persist, as in a real front end)
        still = self._visible[ok[self._visible]]
        fresh = np.setdiff1d(np.flatnonzero(ok), still)
        ids = np.concatenate([still, self.rng.permutation(fresh)])[:self.max]
        self._visible = ids
        uv = uv[ids] + self.rng.normal(0, self.noise, (len(ids), 2))
        fx = self.model.intrinsics.fx
        u_right = uv[:, 0] - fx * self.b / z[ids] + self.rng.normal(0, self.noise, len(ids))
        keyframe = t - self.kf_t >= self.interval - 1e-9
        vision = None
        if keyframe:
            self.kf_t = t
            T_WC = np.eye(4)
            T_WC[:3, :3] = R[0] @ self.model.R_BC
            T_WC[:3, 3] = p[0] + R[0] @ self.model.p_BC
            if self._kf_pose is not None and self.vision_noise is not None:
                from vioquad_drake.core.rotations import rot_exp
                vision = np.linalg.inv(T_WC) @ self._kf_pose
                s_rot, s_pos = self.vision_noise
                vision[:3, :3] = rot_exp(self.rng.normal(0, s_rot, 3)) @ vision[:3, :3]
                vision[:3, 3] += self.rng.normal(0, s_pos, 3)
            self._kf_pose = T_WC
        return StereoFrame(t=t, keyframe=keyframe, ids=ids.astype(np.int64), uv=uv,
                           u_right=u_right, vision_T_cur_kf=vision,
                           vision_covariance=None if vision is None else np.diag(
                               [self.vision_noise[0] ** 2] * 3 + [self.vision_noise[1] ** 2] * 3),
                           vision_inlier_fraction=None if vision is None else 0.9)


def scenario_stereo():
    """(CameraModel of the left camera, baseline, StereoRig) of the scenario's pair."""
    from vioquad_drake.config.scenario import StereoConfig
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.estimation.vio.gtsam_vio import stereo_rig_from_config
    cfg = StereoConfig()
    return CameraModel.from_camera_config(cfg.camera), cfg.baseline, stereo_rig_from_config(cfg)


def run_estimator(estimator, flight, duration, fps=30.0, images=None):
    """Feed a flight's IMU and frames at `fps` (images(t) -> (left, right) or None) in time
    order; returns frame times, state estimates (n, 13) and statuses after each frame."""
    i, times, states, statuses = 0, [], [], []
    for t in np.arange(1e-3, duration, 1.0 / fps):
        while i < len(flight.t_imu) and flight.t_imu[i] <= t:
            estimator.add_imu(flight.t_imu[i], flight.imu[i, :3], flight.imu[i, 3:])
            i += 1
        left, right = images(t) if images is not None else (None, None)
        estimator.add_stereo(t, left, right)
        times.append(t)
        states.append(estimator.state_estimate())
        statuses.append(estimator.status())
    return np.array(times), np.array(states), statuses
