"""`RealSenseD435i`: the thesis's VIO camera (Intel RealSense D435i) through pyrealsense2: the
two infrared images (emitter off, so that its dot pattern is not tracked) and the IMU, all on
the camera's clock, as the ports GtsamVio reads: `stereo_left_image`, `stereo_right_image` (+
`_time`), `imu` (6, body FLU) and `imu_time`.

pyrealsense2 is optional (`pip install -e '.[realsense]'` where wheels exist); selecting the
driver without it is a clear error. Frames and motion samples arrive on librealsense's own
thread through a callback; the periodic updates only copy the newest ones. Device timestamps
(ms) go to the diagram's clock with one offset, the smallest (device - arrival) seen, so the
images and the IMU keep their relative timing exactly. The IMU's axes are the depth/IR1 optical
frame's; the scenario's stereo-left mount rotates them into the body. The IR streams are
factory-rectified; they are remapped to the scenario's stereo intrinsics (or rectified with a
Kalibr camchain when one is given).
"""

import collections
import threading
import time

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.errors import DeviceError, MissingDependencyError
from vioquad_drake.hardware.drake_image import to_drake_image

IR_SIZE, IR_FPS, ACCEL_HZ, GYRO_HZ = (848, 480), 30, 250, 200


def import_pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise MissingDependencyError("key 'vehicle.mavlink.cameras.realsense': the D435i "
                                     "driver needs pyrealsense2 (pip install pyrealsense2, or "
                                     "-e '.[realsense]'), which is not installed") from None
    return rs


class _DeviceClock:
    """Device time (s) -> diagram time, through the smallest (device - arrival) offset."""

    def __init__(self, clock):
        self.clock, self.offset = clock, None

    def __call__(self, device_s: float) -> float:
        candidate = device_s - self.clock()
        if self.offset is None or candidate < self.offset:
            self.offset = candidate
        return device_s - self.offset


class RealSenseD435i(LeafSystem):
    """`stereo`: the scenario's StereoConfig (the ideal pair the images are remapped to);
    `cameras`: HardwareCamerasConfig (its `stereo_camchain`, if any); `imu_rate_hz`: the
    IMU output rate; `clock()`: the diagram's time."""

    def __init__(self, stereo, cameras, imu_rate_hz: float, clock):
        super().__init__()
        rs = import_pyrealsense2()
        self._rs = rs
        config = stereo.camera
        self._size = (config.width, config.height)
        X = config.X_PB.GetDeterministicValue() @ config.X_BC.GetDeterministicValue()
        self._R_BC = X.rotation().matrix()                 # IR1 optical frame -> body
        self._device_clock = _DeviceClock(clock)
        self._timeshift = 0.0                              # Kalibr's timeshift_cam_imu, s
        self.T_BL = None                                   # the camchain's left-camera mount
        self._lock = threading.Lock()
        self._pair = None                                  # (left, right, t, index)
        self._accel = collections.deque(maxlen=64)         # (t, a_C)
        self._imu = collections.deque(maxlen=64)           # (t, a_C, w_C)
        self._pairs = 0
        self._pipeline = rs.pipeline()
        rs_config = rs.config()
        for index in (1, 2):
            rs_config.enable_stream(rs.stream.infrared, index, IR_SIZE[0], IR_SIZE[1],
                                    rs.format.y8, IR_FPS)
        rs_config.enable_stream(rs.stream.accel, rs.format.motion_xyz32f, ACCEL_HZ)
        rs_config.enable_stream(rs.stream.gyro, rs.format.motion_xyz32f, GYRO_HZ)
        try:
            profile = self._pipeline.start(rs_config, self._on_frame)
        except RuntimeError as e:
            raise DeviceError(f"key 'vehicle.mavlink.cameras.realsense': cannot start the "
                              f"D435i ({e})") from e
        profile.get_device().first_depth_sensor().set_option(rs.option.emitter_enabled, 0)
        self._rectify = self._rectifiers(stereo, cameras, profile)

        w, h = self._size
        self._left = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(w, h)))
        self._right = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(w, h)))
        # [image time, imu (6), imu time]
        self._xd = self.DeclareDiscreteState(BasicVector([-1.0] + [np.nan] * 6 + [-1.0]))
        self._last_pair = -1
        for name, index in (("stereo_left_image", self._left), ("stereo_right_image", self._right)):
            self.DeclareAbstractOutputPort(
                name, lambda: AbstractValue.Make(ImageRgba8U(w, h)),
                lambda c, out, index=index: out.set_value(c.get_abstract_state(index).get_value()),
                prerequisites_of_calc={self.abstract_state_ticket(index)})
        for name, part in (("stereo_left_image_time", slice(0, 1)),
                           ("stereo_right_image_time", slice(0, 1)), ("imu", slice(1, 7)),
                           ("imu_time", slice(7, 8))):
            self.DeclareVectorOutputPort(
                name, part.stop - part.start,
                lambda c, out, part=part: out.SetFromVector(
                    c.get_discrete_state(self._xd).get_value()[part]),
                prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / imu_rate_hz,
                                                    offset_sec=0.0, update=self._update)

    def _rectifiers(self, stereo, cams, profile):
        from vioquad_drake.hardware.kalibr import (check_baseline, check_stereo_chain,
                                                   load_camchain, stereo_rectifiers,
                                                   target_matrix)
        rs = self._rs
        K_target = target_matrix(stereo.camera)
        if cams.stereo_camchain:
            chain = load_camchain(cams.stereo_camchain)
            left, right, baseline = stereo_rectifiers(chain["cam0"], chain["cam1"], K_target,
                                                      self._size)
            self.T_BL = check_stereo_chain(chain["cam0"], chain["cam1"], left.R, right.R,
                                           baseline, stereo, cams.stereo_camchain)
            # Images and IMU share the device clock; Kalibr's shift moves the images onto it.
            self._timeshift = chain["cam0"].timeshift_cam_imu
        else:
            ir1 = profile.get_stream(rs.stream.infrared, 1).as_video_stream_profile()
            ir2 = profile.get_stream(rs.stream.infrared, 2).as_video_stream_profile()
            i = ir1.get_intrinsics()
            K = np.array([[i.fx, 0, i.ppx], [0, i.fy, i.ppy], [0, 0, 1.0]])
            maps = cv2.initUndistortRectifyMap(K, np.zeros(5), np.eye(3), K_target, self._size,
                                               cv2.CV_32FC1)
            left = right = lambda image: cv2.remap(image, *maps, cv2.INTER_LINEAR)  # noqa: E731
            baseline = float(np.linalg.norm(ir1.get_extrinsics_to(ir2).translation))
            check_baseline(baseline, stereo.baseline, "the D435i's factory calibration")
        self.baseline = baseline
        return left, right

    def _on_frame(self, frame):                      # librealsense's thread
        rs = self._rs
        try:
            if frame.is_frameset():
                frames = frame.as_frameset()
                t = self._device_clock(frames.get_timestamp() * 1e-3) + self._timeshift
                left = np.asanyarray(frames.get_infrared_frame(1).get_data()).copy()
                right = np.asanyarray(frames.get_infrared_frame(2).get_data()).copy()
                with self._lock:
                    self._pair = (left, right, t, self._pairs)
                    self._pairs += 1
            elif frame.is_motion_frame():
                motion = frame.as_motion_frame()
                t = self._device_clock(motion.get_timestamp() * 1e-3)
                d = motion.get_motion_data()
                v = np.array([d.x, d.y, d.z])
                with self._lock:
                    if motion.get_profile().stream_type() == rs.stream.accel:
                        self._accel.append((t, v))
                    elif len(self._accel) >= 2:      # gyro: pair with the interpolated accel
                        ts = np.array([a[0] for a in self._accel])
                        acc = np.array([a[1] for a in self._accel])
                        a = np.array([np.interp(t, ts, acc[:, k]) for k in range(3)])
                        self._imu.append((t, a, v))
        except RuntimeError:
            pass                                    # a frame dropped by the device

    def _update(self, context, state):
        xd = context.get_discrete_state(self._xd).get_value().copy()
        with self._lock:
            pair, imu = self._pair, (self._imu[-1] if self._imu else None)
        if imu is not None and imu[0] > xd[7]:
            t, a_C, w_C = imu
            xd[1:7] = np.concatenate([self._R_BC @ a_C, self._R_BC @ w_C])
            xd[7] = t
        if pair is not None and pair[3] != self._last_pair:
            left, right, t, self._last_pair = pair
            state.get_mutable_abstract_state(self._left).set_value(
                to_drake_image(self._rectify[0](left)))
            state.get_mutable_abstract_state(self._right).set_value(
                to_drake_image(self._rectify[1](right)))
            xd[0] = t
        state.get_mutable_discrete_state(self._xd).set_value(xd)

    def close(self):
        self._pipeline.stop()
        time.sleep(0.05)
