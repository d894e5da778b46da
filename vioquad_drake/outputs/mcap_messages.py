"""The messages of the MCAP log (mcap_log.py) from the run's values, in Foxglove's well-known
schemas (`foxglove.messages`, protobuf-encoded by the foxglove SDK) and, for the plottable
signals, JSON messages with a JSON schema of their own (`vioquad.*`). Pure functions: a stamp
(sim_clock.stamp_ns) and values in, a message out.

Frames: `world` (W: ENU, z up), `body` (B: FLU, the true body), `body_estimate` (the state
estimate's body), `pad` (A, the true pad), `pad_estimate`, and the cameras' optical frames
`down_camera`, `stereo_left`, `stereo_right` (x right, y down, z along the optical axis: the
convention of Drake's camera frames and of Foxglove's images alike).
"""

from __future__ import annotations

import json

import numpy as np
from foxglove import Schema
from foxglove.messages import (CameraCalibration, Color, CompressedImage, CubePrimitive,
                               FrameTransform, FrameTransforms, ImageAnnotations, KeyValuePair,
                               LinePrimitive, LinePrimitiveLineType, Log, LogLevel, Point2,
                               Point3, PointsAnnotation, PointsAnnotationType, Pose, Quaternion,
                               SceneEntity, SceneUpdate, TextAnnotation, Timestamp, Vector3)

from vioquad_drake.core.rotations import quat_to_rotation

# as the Meshcat overlay's: take-off blue, search yellow, landing green, hold grey
KIND_RGBA = {"takeoff": (0.2, 0.6, 1.0, 1.0), "search": (1.0, 0.75, 0.1, 1.0),
             "landing": (0.1, 0.85, 0.3, 1.0), "hold": (0.6, 0.6, 0.6, 1.0)}
HORIZON_RGBA = (1.0, 0.3, 0.8, 0.9)
PAD_ESTIMATE_RGBA = (0.1, 0.4, 1.0, 0.5)
TAG_RGBA = (0.0, 1.0, 0.2, 1.0)
FOREIGN_TAG_RGBA = (1.0, 0.2, 0.2, 1.0)
LOG_LEVELS = {"info": LogLevel.Info, "warning": LogLevel.Warning, "error": LogLevel.Error}


def timestamp(ns: int) -> Timestamp:
    return Timestamp(sec=int(ns) // 10**9, nsec=int(ns) % 10**9)


def _quaternion(q_wxyz) -> Quaternion:
    q = np.asarray(q_wxyz, float)
    q = q / np.linalg.norm(q)
    return Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))


def _vector(p) -> Vector3:
    return Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _color(rgba) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def transform(ns: int, parent: str, child: str, p, q_wxyz) -> FrameTransform:
    """The child frame's pose in the parent: its origin `p` and attitude `q_wxyz`."""
    return FrameTransform(timestamp=timestamp(ns), parent_frame_id=parent, child_frame_id=child,
                          translation=_vector(p), rotation=_quaternion(q_wxyz))


def transforms(items) -> FrameTransforms:
    return FrameTransforms(transforms=list(items))


def rigid_transform_pq(X):
    """(p, q_wxyz) of a pydrake RigidTransform."""
    q = X.rotation().ToQuaternion()
    return X.translation(), [q.w(), q.x(), q.y(), q.z()]


def jpeg_image(ns: int, frame: str, jpeg: bytes) -> CompressedImage:
    return CompressedImage(timestamp=timestamp(ns), frame_id=frame, data=jpeg, format="jpeg")


def calibration(ns: int, frame: str, intrinsics) -> CameraCalibration:
    """The ideal pinhole of a CameraModel's intrinsics (the simulated cameras: no distortion)."""
    k = intrinsics
    return CameraCalibration(
        timestamp=timestamp(ns), frame_id=frame, width=int(k.width), height=int(k.height),
        distortion_model="plumb_bob", D=[0.0] * 5,
        K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def tag_annotations(ns: int, detections, pad_ids) -> ImageAnnotations:
    """Each decoded tag's outline (corners in OpenCV order, pixel centres at integers as in
    Foxglove) and id; tags not on the pad in red."""
    ts = timestamp(ns)
    points, texts = [], []
    for d in detections:
        rgba = TAG_RGBA if d.tag_id in pad_ids else FOREIGN_TAG_RGBA
        corners = [Point2(x=float(u), y=float(v)) for u, v in np.asarray(d.corners)]
        points.append(PointsAnnotation(timestamp=ts, type=PointsAnnotationType.LineLoop,
                                       points=corners, outline_color=_color(rgba), thickness=2.0))
        centre = np.asarray(d.corners).mean(axis=0)
        texts.append(TextAnnotation(timestamp=ts, position=Point2(x=float(centre[0]),
                                                                  y=float(centre[1])),
                                    text=str(d.tag_id), font_size=14.0,
                                    text_color=_color(rgba),
                                    background_color=_color((0.0, 0.0, 0.0, 0.5))))
    return ImageAnnotations(points=points, texts=texts)


def line_entity(ns: int, entity_id: str, points, rgba, thickness: float = 0.03,
                text: str = "") -> SceneUpdate:
    """One entity (replacing any of that id) with a line strip through `points` (n, 3) in W."""
    pts = [Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in np.asarray(points)]
    line = LinePrimitive(type=LinePrimitiveLineType.LineStrip,
                         pose=Pose(position=_vector([0, 0, 0]),
                                   orientation=_quaternion([1, 0, 0, 0])),
                         thickness=thickness, scale_invariant=False, points=pts,
                         color=_color(rgba))
    metadata = [KeyValuePair(key="what", value=text)] if text else []
    entity = SceneEntity(timestamp=timestamp(ns), frame_id="world", id=entity_id, lines=[line],
                         metadata=metadata)
    return SceneUpdate(entities=[entity])


def pad_entity(ns: int, p, q_wxyz, size: float) -> SceneUpdate:
    """The pad estimate as a thin translucent box on its estimated pose."""
    cube = CubePrimitive(pose=Pose(position=_vector(p), orientation=_quaternion(q_wxyz)),
                         size=Vector3(x=size, y=size, z=0.01), color=_color(PAD_ESTIMATE_RGBA))
    return SceneUpdate(entities=[SceneEntity(timestamp=timestamp(ns), frame_id="world",
                                             id="pad_estimate", cubes=[cube])])


def log_message(ns: int, text: str, level: str = "info", name: str = "vioquad") -> Log:
    return Log(timestamp=timestamp(ns), level=LOG_LEVELS[level], message=text, name=name,
               file="", line=0)


# ---- the plottable signals: JSON messages -------------------------------------------------

def _number_fields(names, integers=(), booleans=(), strings=()) -> dict:
    props = {n: {"type": "number"} for n in names}
    props.update({n: {"type": "integer"} for n in integers})
    props.update({n: {"type": "boolean"} for n in booleans})
    props.update({n: {"type": "string"} for n in strings})
    return {"type": "object", "properties": props}


STATE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "wx", "wy", "wz")
JSON_SCHEMAS = {
    "vioquad.State": _number_fields(STATE_FIELDS),
    "vioquad.Control": _number_fields(("tau", "wx", "wy", "wz")),
    "vioquad.RotorThrusts": _number_fields(("f1", "f2", "f3", "f4")),
    "vioquad.Reference": _number_fields(("x", "y", "z", "vx", "vy", "vz", "yaw", "tau", "wx",
                                         "wy", "wz"), strings=("kind",)),
    "vioquad.Mode": _number_fields((), integers=("code",), strings=("mode",)),
    "vioquad.PadEstimate": _number_fields(("x", "y", "z", "yaw", "vx", "vy", "vz", "t_last",
                                           "error_m"), booleans=("visible",)),
    "vioquad.VioStatus": _number_fields(("last_update_ms", "consistency_chi2"), integers=(
        "tracked_features", "keyframes", "resets", "landmarks", "bias_jumps"),
        booleans=("initialised", "healthy", "bias_adapting"), strings=("health_reason",)),
    "vioquad.Contact": _number_fields(("contact",)),
}


def json_schema(name: str) -> Schema:
    return Schema(name=name, encoding="jsonschema",
                  data=json.dumps({"title": name, **JSON_SCHEMAS[name]}).encode())


def state_fields(x) -> dict:
    """A 13-state [r, v, q_WB, omega_B] as the State message (roll, pitch, yaw: ZYX, rad)."""
    x = np.asarray(x, float)
    R = quat_to_rotation(x[6:10] / np.linalg.norm(x[6:10]))
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return dict(zip(STATE_FIELDS, [float(v) for v in (*x[0:6], roll, pitch, yaw, *x[10:13])]))
