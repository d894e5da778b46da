"""Hardware camera drivers of `vioquad fly`: Kalibr calibrations, the fisheye down camera and the
stereo pair remapped to the scenario's ideal pinhole cameras (checked against the pinhole
projection of known points), a video file through cv2.VideoCapture as a LeafSystem, and clear
errors for what this machine cannot do."""

import time

import cv2
import numpy as np
import pytest
import yaml
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.errors import DeviceError, MissingDependencyError
from vioquad_drake.hardware.camera_drivers import (FrameGrabber, VideoCaptureCamera, has_gstreamer,
                                                   open_capture)
from vioquad_drake.hardware.kalibr import Undistorter, load_camchain, stereo_rectifiers

FISHEYE = {"camera_model": "pinhole", "distortion_model": "equidistant",
           "intrinsics": [460.0, 458.0, 641.0, 362.0], "resolution": [1280, 720],
           "distortion_coeffs": [0.02, -0.01, 0.003, -0.0005]}
TARGET_K = np.array([[317.07, 0, 319.5], [0, 317.07, 239.5], [0, 0, 1.0]])


def camchain(tmp_path, cams: dict, name="camchain.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cams))
    return path


def blobs(size, points, sigma=1.6):
    """A float image of Gaussian dots at sub-pixel (u, v) (OpenCV's pixel centres)."""
    w, h = size
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    image = np.zeros((h, w), np.float32)
    for pu, pv in points:
        if -10 < pu < w + 10 and -10 < pv < h + 10:
            r0, r1 = int(max(pv - 8, 0)), int(min(pv + 9, h))
            c0, c1 = int(max(pu - 8, 0)), int(min(pu + 9, w))
            du, dv = u[r0:r1, c0:c1] - pu, v[r0:r1, c0:c1] - pv
            image[r0:r1, c0:c1] += np.exp(-(du ** 2 + dv ** 2) / (2 * sigma ** 2))
    return image


def centroid(image, near, half=7):
    u0, v0 = int(round(near[0])), int(round(near[1]))
    patch = image[v0 - half:v0 + half + 1, u0 - half:u0 + half + 1].astype(float)
    patch = np.clip(patch - 0.05 * patch.max(), 0, None)
    v, u = np.mgrid[v0 - half:v0 + half + 1, u0 - half:u0 + half + 1]
    return np.array([(patch * u).sum(), (patch * v).sum()]) / patch.sum()


def test_kalibr_camchain_is_read_and_bad_ones_are_named(tmp_path):
    cams = load_camchain(camchain(tmp_path, {"cam0": FISHEYE}))
    cam = cams["cam0"]
    np.testing.assert_array_equal(cam.K, [[460, 0, 641], [0, 458, 362], [0, 0, 1]])
    assert cam.distortion == "equidistant" and cam.resolution == (1280, 720)
    with pytest.raises(ScenarioError, match="cam0.camera_model"):
        load_camchain(camchain(tmp_path, {"cam0": {**FISHEYE, "camera_model": "omni"}}, "b.yaml"))
    with pytest.raises(ScenarioError, match="distortion_model"):
        load_camchain(camchain(tmp_path, {"cam0": {**FISHEYE, "distortion_model": "fov"}},
                               "c.yaml"))
    with pytest.raises(ScenarioError, match="not a Kalibr camchain"):
        load_camchain(camchain(tmp_path, {"imu0": {}}, "d.yaml"))


def test_fisheye_down_camera_becomes_the_ideal_pinhole_camera(tmp_path):
    """Points imaged through the 160 deg equidistant lens land, after undistortion, where the
    scenario's pinhole down camera (640x480, f 317.07) projects them."""
    cam = load_camchain(camchain(tmp_path, {"cam0": FISHEYE}))["cam0"]
    pinhole = np.array([(u, v) for u in np.arange(50.0, 600.0, 78.5)
                        for v in np.arange(45.0, 440.0, 72.3)])
    rays = np.column_stack([(pinhole - TARGET_K[:2, 2]) / 317.07, np.ones(len(pinhole))])
    raw_uv, _ = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                          cam.K, cam.D)
    raw = blobs(cam.resolution, raw_uv.reshape(-1, 2))
    assert np.max(np.linalg.norm(raw_uv.reshape(-1, 2) - cam.K[:2, 2], axis=1)) > 300  # wide
    undistorted = Undistorter(cam, TARGET_K, (640, 480))(raw)
    found = np.array([centroid(undistorted, p) for p in pinhole])
    np.testing.assert_allclose(found, pinhole, atol=0.3)


def test_stereo_pair_is_rectified_to_rows_and_disparity(tmp_path):
    """Two distorted cameras, rotated by a few degrees: after rectification a point is on the
    same row in both images and its disparity is f b / Z."""
    R = cv2.Rodrigues(np.array([0.01, 0.03, -0.005]))[0]
    centre_1 = np.array([0.11, 0.002, -0.001])          # cam1 in cam0's frame
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ centre_1
    cam0 = {"camera_model": "pinhole", "distortion_model": "radtan", "resolution": [752, 480],
            "intrinsics": [455.0, 454.0, 370.0, 245.0],
            "distortion_coeffs": [-0.28, 0.07, 2e-4, 1e-4]}
    cam1 = {**cam0, "intrinsics": [452.0, 452.5, 380.0, 236.0],
            "distortion_coeffs": [-0.27, 0.065, -1e-4, 2e-4], "T_cn_cnm1": T.tolist()}
    chain = load_camchain(camchain(tmp_path, {"cam0": cam0, "cam1": cam1}))
    K = np.array([[448.1, 0, 375.5], [0, 448.1, 239.5], [0, 0, 1.0]])
    left, right, baseline = stereo_rectifiers(chain["cam0"], chain["cam1"], K, (752, 480))
    assert baseline == pytest.approx(np.linalg.norm(centre_1))
    # A grid of directions at depths 2..5 m, far enough apart that no two dots touch.
    grid = np.array([(x, y) for x in np.linspace(-0.3, 0.3, 5) for y in np.linspace(-0.2, 0.2, 4)])
    depth = np.linspace(2.0, 5.0, len(grid))
    points = np.column_stack([grid * depth[:, None], depth])
    uv0, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), chain["cam0"].K, chain["cam0"].D)
    uv1, _ = cv2.projectPoints(points, cv2.Rodrigues(R)[0], T[:3, 3], chain["cam1"].K,
                               chain["cam1"].D)
    img0 = left(blobs((752, 480), uv0.reshape(-1, 2)))
    img1 = right(blobs((752, 480), uv1.reshape(-1, 2)))
    # Where to look: the rectified left frame is cam0's rotated by the rectification R1.
    for p in points:
        p_rect = left.R @ p
        near_l = K @ p_rect / p_rect[2]
        near_r = K @ (p_rect - [baseline, 0, 0]) / p_rect[2]
        cl, cr = centroid(img0, near_l[:2]), centroid(img1, near_r[:2])
        assert abs(cl[1] - cr[1]) < 0.3                          # same row
        assert cl[0] - cr[0] == pytest.approx(K[0, 0] * baseline / p_rect[2], abs=0.3)


@pytest.mark.realtime
def test_video_file_through_videocapture_as_a_leafsystem(tmp_path):
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (160, 120))
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write MJPG")
    for i in range(20):
        frame = np.full((120, 160, 3), 30, np.uint8)
        frame[50:70, 10 + 6 * i:22 + 6 * i] = 255
        writer.write(frame)
    writer.release()
    cam = {"camera_model": "pinhole", "distortion_model": "none", "resolution": [160, 120],
           "intrinsics": [100.0, 100.0, 79.5, 59.5]}
    calibration = load_camchain(camchain(tmp_path, {"cam0": cam}))["cam0"]
    K = np.array([[100.0, 0, 79.5], [0, 100.0, 59.5], [0, 0, 1]])
    start = time.monotonic()
    grabber = FrameGrabber(open_capture(path, "test"), lambda: time.monotonic() - start, "down")
    builder = DiagramBuilder()
    camera = builder.AddSystem(VideoCaptureCamera("down", grabber,
                                                  Undistorter(calibration, K, (160, 120)),
                                                  (160, 120), 30.0))
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    context = camera.GetMyContextFromRoot(simulator.get_mutable_context())
    seen = []
    for k in range(1, 16):
        simulator.AdvanceTo(k / 30.0 + 0.005)
        image = camera.GetOutputPort("down_image").Eval(context).data
        t = camera.GetOutputPort("down_image_time").Eval(context)[0]
        bright = np.flatnonzero(image[60, :, 0] > 128)
        if t >= 0 and len(bright):
            seen.append((t, bright.mean()))
    grabber.close()
    assert len(seen) >= 8
    times, columns = np.array(seen).T
    assert np.all(np.diff(times) >= 0) and np.all(np.diff(columns) >= 0)
    assert columns[-1] > columns[0]
    # The square moves 6 px a frame: column = 15.5 + 6 index.
    assert np.all(np.isclose((columns - 15.5) / 6.0, np.round((columns - 15.5) / 6.0), atol=0.2))


def test_unavailable_camera_back_ends_fail_with_a_message():
    with pytest.raises(DeviceError, match="cannot open camera source"):
        open_capture("/nonexistent/video.avi", "vehicle.mavlink.cameras.down_source")
    if not has_gstreamer():
        with pytest.raises(MissingDependencyError, match="GStreamer"):
            open_capture("videotestsrc ! appsink", "vehicle.mavlink.cameras.down_source")
    try:
        import pyrealsense2  # noqa: F401  (installed: nothing to refuse)
    except ImportError:
        from vioquad_drake.hardware.realsense_d435i import import_pyrealsense2
        with pytest.raises(MissingDependencyError, match="pyrealsense2"):
            import_pyrealsense2()
