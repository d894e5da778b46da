"""The MCAP log of a run (`vioquad sim --mcap`), read back with the `mcap` reader: its channels
and schemas, counts and time order, and its values against the run's logged truth (log.npz)
and the pad's geometry - not against what the writer was handed."""

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.core.paths import resolve
from vioquad_drake.core.port_types import MODES
from vioquad_drake.core.sample_times import sample_period
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.estimation.pad.tag_detection import TagDetection, gate_border
from vioquad_drake.outputs.sim_clock import SIM_EPOCH_NS

# Every test here reads the 2.6 s full-stack run (12 CPU-s): make test-fast leaves them out.
pytestmark = pytest.mark.slow

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json"
PROTOBUF = {"/tf": "foxglove.FrameTransforms", "/log": "foxglove.Log",
            "/down_camera/image": "foxglove.CompressedImage",
            "/stereo_left/image": "foxglove.CompressedImage",
            "/stereo_right/image": "foxglove.CompressedImage",
            "/down_camera/calibration": "foxglove.CameraCalibration",
            "/down_camera/tags": "foxglove.ImageAnnotations",
            "/scene/plan": "foxglove.SceneUpdate", "/scene/horizon": "foxglove.SceneUpdate",
            "/scene/pad_estimate": "foxglove.SceneUpdate"}
JSON = {"/state/true": "vioquad.State", "/state/estimate": "vioquad.State",
        "/control": "vioquad.Control", "/reference": "vioquad.Reference",
        "/rotor_thrusts": "vioquad.RotorThrusts", "/contact": "vioquad.Contact",
        "/mode": "vioquad.Mode", "/pad/estimate": "vioquad.PadEstimate",
        "/vio/status": "vioquad.VioStatus"}


def sim_ns(t):
    return SIM_EPOCH_NS + np.round(np.asarray(t) * 1e9).astype(np.int64)


def header_ns(stamp) -> int:
    return stamp.seconds * 10**9 + stamp.nanos


def transforms(run, child):
    """(log times, translations (n, 3), quaternions [w, x, y, z] (n, 4)) of `child` in /tf."""
    times, p, q = [], [], []
    for m in run.mcap.messages["/tf"]:
        for tf in m.value.transforms:
            if tf.child_frame_id == child:
                times.append(m.log_time)
                p.append([tf.translation.x, tf.translation.y, tf.translation.z])
                q.append([tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z])
    return np.array(times, np.int64), np.array(p), np.array(q)


def same_rotation(q, q_ref, atol):
    """Quaternions equal up to sign."""
    dots = np.abs(np.sum(q * q_ref, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


def test_channels_and_their_schemas(landing_start):
    channels = landing_start.mcap.channels
    for topic, schema in PROTOBUF.items():
        assert channels[topic] == ("protobuf", schema, "protobuf"), topic
    for topic, schema in JSON.items():
        assert channels[topic] == ("json", schema, "jsonschema"), topic
    # the post-run part: the summary as metadata, the same numbers as summary.json
    meta = landing_start.mcap.metadata["summary"]
    assert landing_start.summary == {k: json.loads(v) for k, v in meta.items()}
    assert "sim_landing" in landing_start.mcap.metadata["scenario"]["yaml"]


def test_every_channel_is_in_time_order_with_its_header_stamps(landing_start):
    mcap = landing_start.mcap
    end_ns = sim_ns(landing_start.summary["sim_time_s"])
    for topic, messages in mcap.messages.items():
        times = np.array([m.log_time for m in messages], np.int64)
        assert np.all(np.diff(times) >= 0), topic
        assert SIM_EPOCH_NS <= times[0] and times[-1] <= end_ns, topic
        assert mcap.counts[topic] == len(messages), topic
    for topic in PROTOBUF:
        for m in mcap.messages[topic]:
            v = m.value
            stamps = ([tf.timestamp for tf in v.transforms] if topic == "/tf" else
                      [p.timestamp for p in v.points] if topic.endswith("/tags") else
                      [e.timestamp for e in v.entities] if topic.startswith("/scene") else
                      [v.timestamp])
            assert all(header_ns(s) == m.log_time for s in stamps), topic


def test_poses_are_the_logged_truth_and_estimate(landing_start):
    log = landing_start.log
    t_ns, p, q = transforms(landing_start, "body")
    np.testing.assert_array_equal(t_ns, sim_ns(log["true_state_t"]))
    np.testing.assert_allclose(p, log["true_state"][:, 0:3], atol=1e-12)
    same_rotation(q, log["true_state"][:, 6:10], 1e-12)
    t_ns, p, q = transforms(landing_start, "pad")
    np.testing.assert_array_equal(t_ns, sim_ns(log["true_pad_state_t"]))
    np.testing.assert_allclose(p, log["true_pad_state"][:, 0:3], atol=1e-12)
    t_ns, p, q = transforms(landing_start, "body_estimate")
    np.testing.assert_array_equal(t_ns, sim_ns(log["state_estimate_t"]))
    np.testing.assert_allclose(p, log["state_estimate"][:, 0:3], atol=1e-12)
    same_rotation(q, log["state_estimate"][:, 6:10], 1e-12)
    # the down camera on the body: the scenario's mount
    camera = CameraModel.from_camera_config(landing_start.scenario.sensors.down_camera)
    _, p, q = transforms(landing_start, "down_camera")
    np.testing.assert_allclose(p, np.tile(camera.X_BC.translation(), (len(p), 1)), atol=1e-12)
    R = quat_to_rotation(q)
    np.testing.assert_allclose(R[0], camera.X_BC.rotation().matrix(), atol=1e-12)
    # the JSON states plot the same numbers
    states = landing_start.mcap.messages["/state/true"]
    np.testing.assert_allclose([[s.value[k] for k in "xyz"] for s in states],
                               log["true_state"][:, 0:3], atol=1e-12)
    controls = landing_start.mcap.messages["/control"]
    np.testing.assert_allclose([[c.value[k] for k in ("tau", "wx", "wy", "wz")]
                                for c in controls], log["control"], atol=1e-12)


def test_images_are_every_nth_capture_with_the_cameras_calibration(landing_start):
    run = landing_start
    vis, sensors = run.scenario.visualization, run.scenario.sensors
    end = run.summary["sim_time_s"]
    # each camera's captures, k periods from 0, that the simulation reached (a capture
    # scheduled at the end itself is processed by a next AdvanceTo only)
    t_down = run.log["true_state_at_frames_t"]
    np.testing.assert_allclose(t_down, np.arange(len(t_down)) / sensors.down_camera.fps,
                               atol=1e-12)
    for topic, fps, decimation, size, channels in (
            ("/down_camera", sensors.down_camera.fps, vis.mcap_image_decimation, (480, 640), 3),
            ("/stereo_left", sensors.stereo.camera.fps, vis.mcap_stereo_decimation, (480, 752), 1),
            ("/stereo_right", sensors.stereo.camera.fps, vis.mcap_stereo_decimation, (480, 752),
             1)):
        images = run.mcap.messages[f"{topic}/image"]
        period = sample_period(fps)
        captures = period * np.arange(int(end * fps) + 2)
        kept = captures[captures < end][::decimation]
        np.testing.assert_array_equal([m.log_time for m in images], sim_ns(kept))
        for m in images[:3]:
            assert m.value.format == "jpeg" and m.value.frame_id == topic[1:]
            flag = cv2.IMREAD_COLOR if channels == 3 else cv2.IMREAD_GRAYSCALE
            image = cv2.imdecode(np.frombuffer(m.value.data, np.uint8), flag)
            assert image.shape[:2] == size
    k = CameraModel.from_camera_config(run.scenario.sensors.down_camera).intrinsics
    cal = run.mcap.messages["/down_camera/calibration"][0].value
    assert (cal.width, cal.height) == (k.width, k.height)
    np.testing.assert_allclose(cal.K, [k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1])


def test_tag_outlines_are_the_true_tags_projected(landing_start):
    """Each annotated corner against the pad's tag corners seen from the true body pose at the
    capture (log.npz's `true_state_at_frames`) with the scenario's camera."""
    run = landing_start
    s = run.scenario
    camera = CameraModel.from_camera_config(s.sensors.down_camera)
    layout = load_pad_layout(resolve(s.pad.layout), pad_size=s.pad.size)
    X_pad = run.log["true_pad_state"][0]
    R_WA = quat_to_rotation(X_pad[6:10])
    corners_W = {tag.id: tag.corners_A @ R_WA.T + X_pad[0:3] for tag in layout.tags}
    t_frames = sim_ns(run.log["true_state_at_frames_t"])
    errors, frames, outside = [], 0, 0
    k = camera.intrinsics

    def inside(uv):
        return len(gate_border([TagDetection(0, uv)], k.width, k.height)) == 1
    for m in run.mcap.messages["/down_camera/tags"]:
        if not m.value.points:
            continue
        frames += 1
        i = int(np.flatnonzero(t_frames == m.log_time)[0])
        x = run.log["true_state_at_frames"][i]
        R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
        for outline, text in zip(m.value.points, m.value.texts):
            tag_id = int(text.text)
            assert tag_id in corners_W, f"tag {tag_id} is not on the pad"
            uv, depth = camera.project_many(corners_W[tag_id], x[0:3], R)
            assert np.all(depth > 0)
            seen = np.array([[p.x, p.y] for p in outline.points])
            if not (inside(uv) and inside(seen)):
                # cut by the border: AprilTag 3 extrapolates a corner the camera cannot see
                # (measured 4-13 px off); the outline still shows what the detector returned
                outside += 1
                continue
            errors.append(np.linalg.norm(seen - uv, axis=1))
    assert frames >= 5 and len(errors) >= 20 and outside < len(errors) / 4
    errors = np.concatenate(errors)
    # sub-pixel corners; a tag at the image border or under motion blur is off by ~2 px
    assert np.max(errors) < 3.0 and np.mean(errors) < 0.5


def test_events_and_modes_follow_the_log(landing_start):
    run = landing_start
    t_mode, modes = run.log["mode_t"], run.log["mode"][:, 0].astype(int)
    changes = [0] + list(np.flatnonzero(np.diff(modes)) + 1)
    mode_msgs = run.mcap.messages["/mode"]
    assert [m.value["mode"] for m in mode_msgs] == [MODES[modes[i]] for i in changes]
    np.testing.assert_array_equal([m.log_time for m in mode_msgs], sim_ns(t_mode[changes]))
    texts = [(m.log_time, m.value.message) for m in run.mcap.messages["/log"]]
    assert any(text == "mode takeoff (was idle)" for _, text in texts)
    assert any(text == "VIO initialised" for _, text in texts)
    found = [ns for ns, text in texts if text.startswith("pad found")]
    pad = run.log["pad_estimate"]
    first_valid = run.log["pad_estimate_t"][np.flatnonzero(pad[:, 8] > 0.5)[0]]
    assert found == [int(sim_ns(first_valid))]


def test_plan_path_holds_the_logged_reference(landing_start):
    """The take-off plan drawn when it was issued: the reference logged while it flew lies on
    the drawn path."""
    run = landing_start
    plans = run.mcap.messages["/scene/plan"]
    takeoff = [m for m in plans if "takeoff" in m.value.entities[0].metadata[0].value]
    assert len(takeoff) == 1
    line = takeoff[0].value.entities[0].lines[0]
    path = np.array([[p.x, p.y, p.z] for p in line.points])
    t_ref, ref = run.log["reference_t"], run.log["reference"]
    flying = sim_ns(t_ref) >= takeoff[0].log_time
    gaps = [np.min(np.linalg.norm(path - r, axis=1)) for r in ref[flying, 1:4]]
    step = np.max(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert np.max(gaps) <= step
    # the MPC horizon starts at the estimate it was solved from (the estimate moves < 2 cm
    # between the solve and the log sample)
    est_t = sim_ns(run.log["state_estimate_t"])
    for m in run.mcap.messages["/scene/horizon"][::10]:
        first = m.value.entities[0].lines[0].points[0]
        i = int(np.searchsorted(est_t, m.log_time))
        near = run.log["state_estimate"][max(i - 2, 0):i + 1, 0:3]
        assert np.min(np.linalg.norm(near - [first.x, first.y, first.z], axis=1)) < 0.02


def test_no_numbers_of_the_run_change_with_the_log(landing_start, tmp_path):
    """The same run without --mcap: summary.json equal but for the wall times."""
    from vioquad_drake.cli import main
    from tests.mcap_run import DURATION_S, START
    assert main(["sim", "sim_landing", "--out", str(tmp_path), "--duration", str(DURATION_S),
                 "--set", f"vehicle.initial_position={START}", "--quiet"]) == 0
    plain = json.loads((tmp_path / "summary.json").read_text())
    wall = ("wall_time_s", "realtime_factor", "controller_solve_ms_median",
            "controller_solve_ms_p99", "planner_solve_ms_median")
    assert {k: v for k, v in plain.items() if k not in wall} == {
        k: v for k, v in landing_start.summary.items() if k not in wall}
    np.testing.assert_array_equal(np.load(tmp_path / "log.npz")["true_state"],
                                  landing_start.log["true_state"])
    assert math.isfinite(plain["vio_ate_rmse_m"])


def test_the_foxglove_layout_shows_what_the_log_has(landing_start):
    """docs/foxglove_layout.json names only channels of the log, and fields its messages have."""
    layout = json.loads(LAYOUT.read_text())
    mcap = landing_start.mcap
    named = []
    for panel_id, config in layout["configById"].items():
        image = config.get("imageMode", {})
        named += [image[k] for k in ("imageTopic", "calibrationTopic") if k in image]
        named += list(image.get("annotations", {})) + list(config.get("topics", {}))
        if "topicToRender" in config:
            named.append(config["topicToRender"])
        for path in config.get("paths", []):
            topic, field = path["value"].split(".", 1)
            assert field in mcap.messages[topic][-1].value, path["value"]
            named.append(topic)
    assert named and set(named) <= set(mcap.channels), set(named) - set(mcap.channels)
    ids = json.dumps(layout["layout"])
    assert all(panel_id in ids for panel_id in layout["configById"])
