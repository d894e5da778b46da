"""AprilTag frame cost of the pad estimator: ms per 640x480 down-camera frame (grey conversion,
detection at the decimation the estimator picks, gates, joint PnP, (4.7), filter: the whole
`PadTracker.process`), median and p95, for both backends side by side on the same rendered
frames (interleaved, so load on the machine hits both alike), with their detection rates and
pose errors. Frames: a descent over the pad from 3 m to 0.1 m with tilts up to 25 deg and the pad
off-centre, then search frames of the textured world with the pad out of view."""

import dataclasses
import math
import time

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from vioquad_drake.bench import timing_stats
from vioquad_drake.estimation.pad.tag_detection import BACKENDS

R_DOWN = RotationMatrix(np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]))


def descent_poses(X_WA, K, n: int, rng):
    """Camera poses X_WC from 3 m down to 0.1 m above the pad, tilted 0-25 deg, pad off-centre."""
    poses = []
    for h in np.geomspace(3.0, 0.1, n):
        tilt = math.radians(rng.uniform(0.0, 25.0))
        azimuth = rng.uniform(0.0, 2 * math.pi)
        axis = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        R = (RotationMatrix(AngleAxis(tilt, axis))
             @ RotationMatrix.MakeZRotation(rng.uniform(-math.pi, math.pi)) @ R_DOWN)
        u = K[0, 2] + rng.uniform(-0.25, 0.25) * 2 * K[0, 2]
        v = K[1, 2] + rng.uniform(-0.25, 0.25) * 2 * K[1, 2]
        ray = R.matrix() @ np.linalg.solve(K, [u, v, 1.0])
        poses.append(RigidTransform(R, X_WA.translation() + ray * h / ray[2]))
    return poses


def search_poses(X_WA, n: int, rng, altitude: float = 1.5):
    """Level-ish camera poses over the search area, at least 2.6 m from the pad (out of view)."""
    poses = []
    while len(poses) < n:
        p = np.array([rng.uniform(-0.5, 6.5), rng.uniform(-0.5, 6.5), altitude])
        if np.linalg.norm(p[:2] - X_WA.translation()[:2]) < 2.6:
            continue
        R = RotationMatrix.MakeZRotation(rng.uniform(-math.pi, math.pi)) @ R_DOWN
        poses.append(RigidTransform(R, p))
    return poses


def measure(n_pad: int, n_search: int, repeats: int) -> dict:
    from vioquad_drake.config.scenario import Scenario
    from vioquad_drake.estimation.pad.pad_tracker import PadTracker
    from vioquad_drake.estimation.pad.tag_detection import to_gray
    from vioquad_drake.vehicle.pose_renderer import PoseRenderer
    scenario = Scenario()
    renderer = PoseRenderer(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    camera, X_WA = renderer.camera_model, renderer.X_WA
    K = camera.intrinsics.K
    rng = np.random.default_rng(11)
    frames = [(X_WC, True) for X_WC in descent_poses(X_WA, K, n_pad, rng)]
    frames += [(X_WC, False) for X_WC in search_poses(X_WA, n_search, rng)]
    images = [renderer.render_camera(X_WC) for X_WC, _ in frames]
    to_gray(images[0])

    trackers, states, out = {}, {}, {}
    for name in BACKENDS:
        config = dataclasses.replace(scenario.pad_estimator, backend=name)
        trackers[name] = PadTracker(renderer.layout, camera, config)
        states[name] = trackers[name].new_state()
        out[name] = {"pad": [], "search": [], "fits": 0, "false": 0, "tags": [], "err": [],
                     "ok": 0}
    t = 0.0
    for (X_WC, has_pad), image in zip(frames, images):
        X_WB = X_WC @ camera.X_BC.inverse()
        for name in BACKENDS:
            o = out[name]
            for _ in range(repeats):
                t += 1.0 / 30.0
                start = time.perf_counter()
                result = trackers[name].process(states[name], image, t, X_WB)
                o["pad" if has_pad else "search"].append(time.perf_counter() - start)
            if not has_pad:
                o["false"] += result.fit is not None
                continue
            if result.fit is None:
                continue
            o["fits"] += 1
            o["tags"].append(len(result.fit.tag_ids))
            X_CA = X_WC.inverse() @ X_WA
            err = float(np.linalg.norm(result.fit.X_CA.translation() - X_CA.translation()))
            o["err"].append(err)
            o["ok"] += err < 0.01 * np.linalg.norm(X_CA.translation()) + 0.01
    summary = {}
    for name, o in out.items():
        summary[name] = {
            "frame_ms": timing_stats(o["pad"] + o["search"]),
            "pad_frame_ms": timing_stats(o["pad"]),
            "search_frame_ms": timing_stats(o["search"]),
            "detection_rate": o["fits"] / n_pad,
            "within_tolerance_rate": o["ok"] / n_pad,
            "false_detections": o["false"],
            "search_frames": n_search,
            "tags_per_detection": float(np.mean(o["tags"])) if o["tags"] else 0.0,
            "position_error_m": {"median": float(np.median(o["err"])) if o["err"] else None,
                                 "max": float(np.max(o["err"])) if o["err"] else None},
        }
    return summary


def run(results: dict, args):
    from vioquad_drake.config.scenario import PadEstimatorConfig
    n_pad, n_search, repeats = (16, 8, 2) if args.quick else (48, 24, 5)
    summary = measure(n_pad, n_search, repeats)
    default = PadEstimatorConfig().backend
    results["apriltag_frame_ms"] = summary[default]["frame_ms"]
    results["apriltag_backends"] = summary
    for name, s in summary.items():
        results[f"apriltag_frame_ms_{name}"] = s["frame_ms"]
        results[f"apriltag_detection_rate_{name}"] = s["detection_rate"]
    results["apriltag_opencv_over_apriltag3"] = (summary["opencv"]["frame_ms"]["median"]
                                                 / summary["apriltag3"]["frame_ms"]["median"])
    for name, s in summary.items():
        f, p, q = s["frame_ms"], s["pad_frame_ms"], s["search_frame_ms"]
        err = s["position_error_m"]["max"]
        print(f"{'apriltag frame ' + name:28s} {f['median']:8.2f} ms median  {f['p95']:6.2f} ms p95"
              f"  (pad {p['median']:.2f}, search {q['median']:.2f} ms)  detected "
              f"{100 * s['detection_rate']:.0f}% of {n_pad}, within 1%+1cm "
              f"{100 * s['within_tolerance_rate']:.0f}%, max error "
              f"{'-' if err is None else f'{100 * err:.2f} cm'}, false {s['false_detections']}"
              f"/{n_search}")
    print(f"{'apriltag opencv/apriltag3':28s} {results['apriltag_opencv_over_apriltag3']:8.2f}x")
