"""Recording a simulated flight as a EuRoC ASL dataset (`vioquad sim --record-euroc DIR`).

DIR/mav0/
  cam0/ (stereo left), cam1/ (stereo right): data.csv (`#timestamp [ns],filename`),
        data/<ns>.png (8-bit grey), sensor.yaml (pinhole intrinsics, zero radial-tangential
        distortion, resolution, rate_hz, T_BS = the camera's optical frame in B)
  imu0/: data.csv (`#timestamp [ns],w_RS_S_x..z [rad s^-1],a_RS_S_x..z [m s^-2]`),
        sensor.yaml (T_BS = identity, rate_hz, the noise densities and random walks)
  state_groundtruth_estimate0/: data.csv (timestamp, p_RS_R (3), q_RS (w, x, y, z), v_RS_R (3),
        b_w_RS_S (3), b_a_RS_S (3)) at the IMU's sample times, sensor.yaml
  body.yaml
Conventions: R = W (ENU, z up, gravity -9.81 z, origin on the ground below take-off);
B = S of the IMU = the vehicle body (FLU, origin at the centre of mass); timestamps are
simulation time in integer nanoseconds from the fixed epoch of sim_clock.py (SIM_EPOCH_NS +
round(t * 1e9): 19 digits, as the real EuRoC's, so the image names sort in time order), the
same in every data.csv. The IMU reads
specific force (+9.81 on z at rest). Ground truth is the plant state sampled at the IMU's
sample instants (the same state the IMU sample was computed from); images are those captured
at their timestamps (the pose the camera had then).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.port_types import IMU_SIZE, STATE_SIZE
from vioquad_drake.outputs.sim_clock import SIM_EPOCH_NS, stamp_ns

CAMERAS = (("cam0", "stereo_left"), ("cam1", "stereo_right"))


def _matrix_yaml(T) -> str:
    rows = [", ".join(f"{v:.12g}" for v in row) for row in np.asarray(T)]
    return ("T_BS:\n  cols: 4\n  rows: 4\n  data: [" + ",\n         ".join(rows) + "]\n")


def camera_sensor_yaml(camera_model, rate_hz: float, comment: str) -> str:
    k = camera_model.intrinsics
    return (f"# General sensor definitions.\nsensor_type: camera\ncomment: {comment}\n\n"
            "# Sensor extrinsics wrt. the body-frame.\n" + _matrix_yaml(
                camera_model.X_BC.GetAsMatrix4()) +
            f"\n# Camera specific definitions.\nrate_hz: {rate_hz:g}\n"
            f"resolution: [{k.width}, {k.height}]\ncamera_model: pinhole\n"
            f"intrinsics: [{k.fx:.9g}, {k.fy:.9g}, {k.cx:.9g}, {k.cy:.9g}] #fu, fv, cu, cv\n"
            "distortion_model: radial-tangential\ndistortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n")


def imu_sensor_yaml(imu_config) -> str:
    return ("# General sensor definitions.\nsensor_type: imu\n"
            "comment: vioquad_drake simulated IMU (Drake Accelerometer + Gyroscope + ImuNoise)\n\n"
            "# Sensor extrinsics wrt. the body-frame.\n" + _matrix_yaml(np.eye(4)) +
            f"rate_hz: {imu_config.rate_hz:g}\n"
            f"sampling: {imu_config.sampling}   # mean: each sample is the mean over the period "
            "before its stamp; point: the value at it\n\n"
            "# inertial sensor noise model parameters (static)\n"
            f"gyroscope_noise_density: {imu_config.gyro_noise_density:.6g}     # [ rad / s / sqrt(Hz) ]\n"
            f"gyroscope_random_walk: {imu_config.gyro_random_walk if imu_config.bias_walk else 0.0:.6g}"
            "       # [ rad / s^2 / sqrt(Hz) ]\n"
            f"accelerometer_noise_density: {imu_config.accel_noise_density:.6g}  # [ m / s^2 / sqrt(Hz) ]\n"
            f"accelerometer_random_walk: {imu_config.accel_random_walk if imu_config.bias_walk else 0.0:.6g}"
            "    # [ m / s^3 / sqrt(Hz) ]\n")


GROUND_TRUTH_YAML = ("# General sensor definitions.\nsensor_type: visual-inertial\n"
                     "comment: simulation ground truth of the body frame B (= the IMU frame)\n\n"
                     "# Sensor extrinsics wrt. the body-frame.\n" + _matrix_yaml(np.eye(4)))
BODY_YAML = ("comment: 'The body frame B: the vehicle body, FLU (x forward, y left, z up), origin at "
             "the centre of mass; the IMU frame. R is the world W: ENU, z up, gravity -9.81 m/s^2 "
             f"along z. Timestamps: ns, {SIM_EPOCH_NS} at simulation time 0.'\n")
IMU_HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
              "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n")
GT_HEADER = ("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
             "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
             "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
             "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n")


class StateSampler(LeafSystem):
    """Holds its input vector as it was at each sample instant. An unrestricted update (as the
    IMU's and the cameras' holds), so it sees the plant state of that instant, before the
    plant's own step at the same time (which a discrete update would see after)."""

    def __init__(self, size: int, period: float):
        super().__init__()
        self._in = self.DeclareVectorInputPort("u", size)
        self.DeclareDiscreteState(size)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period, offset_sec=0.0,
            update=lambda context, state: state.get_mutable_discrete_state().get_mutable_vector(
                0).SetFromVector(self._in.Eval(context)))
        self.DeclareVectorOutputPort("y", size, lambda context, out: out.SetFromVector(
            context.get_discrete_state_vector().value()), prerequisites_of_calc={self.xd_ticket()})


class EurocRecorder(LeafSystem):
    """Polls its inputs at the IMU rate and writes what is new (see the module docstring).

    Inputs: `imu` (6), `imu_time` (1), `imu_bias` (6), `true_state` (13, sampled at the IMU's
    instants), and per camera `cam0_image`, `cam0_image_time`, `cam1_image`, `cam1_image_time`.
    Call `finish()` after the simulation to flush the CSV files.
    """

    def __init__(self, out_dir, camera_models: dict, camera_rates: dict, imu_config):
        super().__init__()
        self.root = Path(out_dir) / "mav0"
        self._imu = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._imu_time = self.DeclareVectorInputPort("imu_time", 1)
        self._bias = self.DeclareVectorInputPort("imu_bias", IMU_SIZE)
        self._state = self.DeclareVectorInputPort("true_state", STATE_SIZE)
        self._cams = {}
        for cam, _ in CAMERAS:
            k = camera_models[cam].intrinsics
            image = self.DeclareAbstractInputPort(
                f"{cam}_image", AbstractValue.Make(ImageRgba8U(k.width, k.height)))
            time = self.DeclareVectorInputPort(f"{cam}_image_time", 1)
            self._cams[cam] = (image, time)
        self.DeclarePeriodicPublishEvent(period_sec=1.0 / imu_config.rate_hz, offset_sec=0.0,
                                         publish=self._publish)
        self._write_static(camera_models, camera_rates, imu_config)
        self._files = {
            "imu0": open(self.root / "imu0" / "data.csv", "w"),
            "state_groundtruth_estimate0": open(
                self.root / "state_groundtruth_estimate0" / "data.csv", "w"),
            **{cam: open(self.root / cam / "data.csv", "w") for cam, _ in CAMERAS}}
        self._files["imu0"].write(IMU_HEADER)
        self._files["state_groundtruth_estimate0"].write(GT_HEADER)
        for cam, _ in CAMERAS:
            self._files[cam].write("#timestamp [ns],filename\n")
        self._last = {name: -np.inf for name in ("imu0",) + tuple(c for c, _ in CAMERAS)}
        self.counts = {name: 0 for name in self._last}

    def _write_static(self, camera_models, camera_rates, imu_config):
        for cam, source in CAMERAS:
            (self.root / cam / "data").mkdir(parents=True, exist_ok=True)
            (self.root / cam / "sensor.yaml").write_text(camera_sensor_yaml(
                camera_models[cam], camera_rates[cam], f"vioquad_drake {source} camera"))
        (self.root / "imu0").mkdir(parents=True, exist_ok=True)
        (self.root / "imu0" / "sensor.yaml").write_text(imu_sensor_yaml(imu_config))
        gt = self.root / "state_groundtruth_estimate0"
        gt.mkdir(parents=True, exist_ok=True)
        (gt / "sensor.yaml").write_text(GROUND_TRUTH_YAML)
        (self.root / "body.yaml").write_text(BODY_YAML)

    def _publish(self, context):
        t_imu = float(self._imu_time.Eval(context)[0])
        if t_imu >= 0 and t_imu > self._last["imu0"]:
            self._last["imu0"] = t_imu
            ns = stamp_ns(t_imu)
            a_w = self._imu.Eval(context)
            self._files["imu0"].write(f"{ns}," + ",".join(f"{v:.9g}" for v in
                                                          np.concatenate([a_w[3:], a_w[:3]])) + "\n")
            x = self._state.Eval(context)
            b = self._bias.Eval(context)
            row = np.concatenate([x[0:3], x[6:10], x[3:6], b[3:6], b[0:3]])
            self._files["state_groundtruth_estimate0"].write(
                f"{ns}," + ",".join(f"{v:.9g}" for v in row) + "\n")
            self.counts["imu0"] += 1
        for cam, (image_port, time_port) in self._cams.items():
            t = float(time_port.Eval(context)[0])
            if t < 0 or t <= self._last[cam]:
                continue
            self._last[cam] = t
            ns = stamp_ns(t)
            grey = cv2.cvtColor(image_port.Eval(context).data, cv2.COLOR_RGBA2GRAY)
            # Lossless either way; zlib's run-length strategy at OpenCV's default level is
            # the fastest measured: 3.8 ms a frame against 7.3 at level 1 (default strategy).
            cv2.imwrite(str(self.root / cam / "data" / f"{ns}.png"), grey,
                        [cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE])
            self._files[cam].write(f"{ns},{ns}.png\n")
            self.counts[cam] += 1

    def finish(self):
        for f in self._files.values():
            if not f.closed:
                f.close()


def add_euroc_recorder(builder, vehicle, sensors, out_dir) -> EurocRecorder:
    """Wire a recorder to a SimVehicle with the stereo pair and the IMU of `sensors`
    (SensorsConfig) enabled."""
    from vioquad_drake.config.loader import ScenarioError
    needed = ["imu", "imu_time", "imu_bias", "true_state"] + [
        f"{source}_image{suffix}" for _, source in CAMERAS for suffix in ("", "_time")]
    missing = [p for p in needed if not vehicle.HasOutputPort(p)]
    if missing:
        raise ScenarioError("--record-euroc needs the simulated vehicle's stereo pair and IMU "
                            "(sensors.stereo.enabled, sensors.imu.enabled); missing ports "
                            f"{missing}")
    models = {cam: vehicle.camera_models[source] for cam, source in CAMERAS}
    configs = {"stereo_left": sensors.stereo.camera,
               "stereo_right": sensors.stereo.camera}
    rates = {cam: configs[source].fps for cam, source in CAMERAS}
    imu = sensors.imu
    recorder = builder.AddNamedSystem("euroc_recorder", EurocRecorder(out_dir, models, rates, imu))
    # The true state as it was at each IMU sample (a hold sampling at the same instants).
    hold = builder.AddNamedSystem("euroc_true_state", StateSampler(STATE_SIZE, 1.0 / imu.rate_hz))
    builder.Connect(vehicle.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), recorder.GetInputPort("true_state"))
    for name in ("imu", "imu_time", "imu_bias"):
        builder.Connect(vehicle.GetOutputPort(name), recorder.GetInputPort(name))
    for cam, source in CAMERAS:
        builder.Connect(vehicle.GetOutputPort(f"{source}_image"),
                        recorder.GetInputPort(f"{cam}_image"))
        builder.Connect(vehicle.GetOutputPort(f"{source}_image_time"),
                        recorder.GetInputPort(f"{cam}_image_time"))
    return recorder
