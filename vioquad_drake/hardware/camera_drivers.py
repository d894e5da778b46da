"""Hardware cameras for `vioquad fly` as LeafSystems with SimVehicle's image ports.

- `VideoCaptureCamera`: cv2.VideoCapture on a device index, a video file or a GStreamer pipeline
  (the IMX219-160 on a Jetson), undistorted with its Kalibr calibration (OpenCV's fisheye model
  for the 160 deg lens) to the scenario's ideal pinhole camera. Ports `<name>_image`
  (ImageRgba8U) and `<name>_image_time` (capture time on the diagram's clock, -1 before).
- `StereoCapture`: two such sources, paired by capture time and rectified (Kalibr cam0/cam1)
  into `stereo_left_image`, `stereo_right_image` with one shared time.
- `RealSenseD435i` (realsense_driver.py): the IR pair and the IMU on the camera's clock.

Reading frames blocks, so each source has a thread that keeps only the newest frame with its
capture time; the periodic update at the camera's fps just takes it (never blocks the step).
"""

import threading
import time

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.errors import DeviceError, MissingDependencyError
from vioquad_drake.hardware.drake_image import to_drake_image


def has_gstreamer() -> bool:
    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GStreamer:"):
            return "YES" in line
    return False


def open_capture(source: str, key: str):
    """cv2.VideoCapture for a device index ("0"), a file or URL, or a GStreamer pipeline."""
    if source.strip().isdigit():
        capture = cv2.VideoCapture(int(source))
    elif "!" in source:
        if not has_gstreamer():
            raise MissingDependencyError(f"key '{key}': a GStreamer pipeline needs OpenCV "
                                         "built with GStreamer (this cv2 has none; on a Jetson "
                                         "use the system OpenCV)")
        capture = cv2.VideoCapture(source, cv2.CAP_GSTREAMER)
    else:
        capture = cv2.VideoCapture(source)
    if not capture.isOpened():
        raise DeviceError(f"key '{key}': cannot open camera source {source!r}")
    return capture


class FrameGrabber:
    """A thread reading a cv2.VideoCapture; `newest()` is (frame BGR, capture time, index).
    A file is read at its own frame rate, as a camera would deliver it."""

    def __init__(self, capture, clock, name: str):
        self.capture, self.clock, self.name = capture, clock, name
        self._lock = threading.Lock()
        self._newest = None
        self.frames = 0
        self.ended = False
        fps = capture.get(cv2.CAP_PROP_FPS)
        is_file = capture.get(cv2.CAP_PROP_FRAME_COUNT) > 0
        self._period = 1.0 / fps if is_file and fps and fps > 0 else 0.0
        self._running = True
        self._thread = threading.Thread(target=self._run, name=f"grab-{name}", daemon=True)
        self._thread.start()

    def _run(self):
        next_time = time.monotonic()
        while self._running:
            ok, frame = self.capture.read()
            stamp = self.clock()
            if not ok:
                self.ended = True
                break
            with self._lock:
                self._newest = (frame, stamp, self.frames)
                self.frames += 1
            if self._period:
                next_time += self._period
                time.sleep(max(0.0, next_time - time.monotonic()))

    def newest(self):
        with self._lock:
            return self._newest

    def close(self):
        self._running = False
        self._thread.join(timeout=1.0)
        self.capture.release()


class _CameraSystem(LeafSystem):
    """Image and capture-time state per output prefix, filled by `_grab` at `fps`."""

    def __init__(self, prefixes, size, fps: float):
        super().__init__()
        w, h = size
        self._images = {}
        for prefix in prefixes:
            self._images[prefix] = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(w, h)))
        self._times = self.DeclareDiscreteState(BasicVector(np.full(len(prefixes), -1.0)))
        self._last_index = -1
        for i, prefix in enumerate(prefixes):
            index = self._images[prefix]
            self.DeclareAbstractOutputPort(
                f"{prefix}_image", lambda: AbstractValue.Make(ImageRgba8U(w, h)),
                lambda c, out, index=index: out.set_value(c.get_abstract_state(index).get_value()),
                prerequisites_of_calc={self.abstract_state_ticket(index)})
            self.DeclareVectorOutputPort(
                f"{prefix}_image_time", 1,
                lambda c, out, i=i: out.SetFromVector([c.get_discrete_state(self._times)
                                                       .get_value()[i]]),
                prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / fps, offset_sec=0.0,
                                                    update=self._update)

    def _update(self, context, state):
        result = self._grab()
        if result is None:
            return
        images, t = result
        times = state.get_mutable_discrete_state(self._times)
        for i, (prefix, image) in enumerate(images.items()):
            state.get_mutable_abstract_state(self._images[prefix]).set_value(to_drake_image(image))
            times.get_mutable_value()[i] = t


class VideoCaptureCamera(_CameraSystem):
    def __init__(self, prefix: str, grabber: FrameGrabber, undistort, size, fps: float):
        super().__init__([prefix], size, fps)
        self._prefix, self._grabber, self._undistort = prefix, grabber, undistort

    def _grab(self):
        newest = self._grabber.newest()
        if newest is None or newest[2] == self._last_index:
            return None
        frame, t, self._last_index = newest
        return {self._prefix: self._undistort(frame)}, t


class StereoCapture(_CameraSystem):
    """Left and right grabbers paired when their capture times are within `max_skew` s; both
    outputs carry the left time (VIO pairs frames of equal times)."""

    def __init__(self, left: FrameGrabber, right: FrameGrabber, rectify_left, rectify_right,
                 size, fps: float):
        super().__init__(["stereo_left", "stereo_right"], size, fps)
        self._left, self._right = left, right
        self._rectify = (rectify_left, rectify_right)
        self._max_skew = 0.5 / fps

    def _grab(self):
        left, right = self._left.newest(), self._right.newest()
        if left is None or right is None or left[2] == self._last_index:
            return None
        if abs(left[1] - right[1]) > self._max_skew:
            return None
        self._last_index = left[2]
        return {"stereo_left": self._rectify[0](left[0]),
                "stereo_right": self._rectify[1](right[0])}, left[1]


def _ideal(config):
    from vioquad_drake.hardware.kalibr import target_matrix
    return target_matrix(config), (config.width, config.height)


def shifted(clock, timeshift_cam_imu: float):
    """Capture times on the IMU's clock: Kalibr's t_imu = t_cam + timeshift_cam_imu."""
    return lambda: clock() + timeshift_cam_imu


def add_camera_drivers(builder, cams, sensors, clock) -> tuple:
    """Adds the hardware cameras of `cams` (HardwareCamerasConfig), remapped to the ideal
    cameras of `sensors` (SensorsConfig); returns (port name -> output port, the stereo pair's
    calibrated baseline or None). `clock()` is the diagram's time; capture times are stamped
    with it plus each camera's Kalibr timeshift_cam_imu. Each camchain's baseline and
    T_cam_imu must agree with the scenario's cameras (kalibr.check_*: an error naming both)."""
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.hardware.kalibr import (T_body_camera, Undistorter, calibrated_stereo,
                                               check_mount, check_stereo_chain, load_camchain,
                                               stereo_rectifiers)
    ports, calibrated = {}, None
    key = "vehicle.mavlink.cameras"
    if cams.down_source:
        config = sensors.down_camera
        K, size = _ideal(config)
        if not cams.down_camchain:
            raise ScenarioError(f"key '{key}.down_camchain': the down camera needs its Kalibr "
                                "calibration (camchain YAML)")
        calibration = load_camchain(cams.down_camchain)["cam0"]
        check_mount(T_body_camera(calibration), CameraModel.from_camera_config(config)
                    .X_BC.GetAsMatrix4(), "sensors.down_camera.X_PB",
                    f"the down camera ({cams.down_camchain} cam0)")
        grabber = FrameGrabber(open_capture(cams.down_source, f"{key}.down_source"),
                               shifted(clock, calibration.timeshift_cam_imu), "down")
        camera = builder.AddNamedSystem("down_camera_driver", VideoCaptureCamera(
            "down", grabber, Undistorter(calibration, K, size), size, config.fps))
        ports["down_image"] = camera.GetOutputPort("down_image")
        ports["down_image_time"] = camera.GetOutputPort("down_image_time")
    if cams.realsense and cams.stereo_left_source:
        raise ScenarioError(f"key '{key}': choose realsense or stereo_left/right_source, not both")
    if cams.stereo_left_source:
        if not (cams.stereo_right_source and cams.stereo_camchain):
            raise ScenarioError(f"key '{key}': a stereo pair needs stereo_right_source and "
                                "stereo_camchain")
        config = sensors.stereo.camera
        K, size = _ideal(config)
        chain = load_camchain(cams.stereo_camchain)
        rect_left, rect_right, baseline = stereo_rectifiers(chain["cam0"], chain["cam1"], K, size)
        T_BL = check_stereo_chain(chain["cam0"], chain["cam1"], rect_left.R, rect_right.R,
                                  baseline, sensors.stereo, cams.stereo_camchain)
        calibrated = calibrated_stereo(sensors.stereo, baseline, T_BL)
        left = FrameGrabber(open_capture(cams.stereo_left_source, f"{key}.stereo_left_source"),
                            shifted(clock, chain["cam0"].timeshift_cam_imu), "stereo_left")
        right = FrameGrabber(open_capture(cams.stereo_right_source, f"{key}.stereo_right_source"),
                             shifted(clock, chain["cam1"].timeshift_cam_imu), "stereo_right")
        stereo = builder.AddNamedSystem("stereo_driver", StereoCapture(
            left, right, rect_left, rect_right, size, config.fps))
        for name in ("stereo_left_image", "stereo_right_image", "stereo_left_image_time",
                     "stereo_right_image_time"):
            ports[name] = stereo.GetOutputPort(name)
    if cams.realsense:
        from vioquad_drake.hardware.realsense_d435i import RealSenseD435i
        realsense = builder.AddNamedSystem("realsense", RealSenseD435i(
            sensors.stereo, cams, sensors.imu.rate_hz, clock))
        for i in range(realsense.num_output_ports()):
            port = realsense.get_output_port(i)
            ports[port.get_name()] = port
        calibrated = calibrated_stereo(sensors.stereo, realsense.baseline, realsense.T_BL)
    return ports, calibrated
