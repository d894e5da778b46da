"""Measurement-level cameras (scenario `sensors.model: measurement`): nothing is rendered. At
each camera's capture times (1/fps from `capture_offset`, as the rendered cameras sample),
- the stereo pair reports feature tracks (`stereo_features`: core.measurements.StereoFeatures)
  of a seeded landmark set on the world's textured surfaces, projected through both cameras'
  models, with pixel noise, track loss, outliers (a track that jumps to a wrong point and stays
  there) and occlusion by the world's boxes (ray cast against their collision geometry);
- the down camera reports the pad's tag corners (`down_tag_corners`: TagCorners), projected,
  with noise and a decode probability that falls with the tag's cell width in pixels (distance
  and foreshortening) and with motion blur.
The capture-time ports are the rendered cameras' (`down_image_time`, `stereo_left_image_time`,
`stereo_right_image_time`). The estimators take these where their image front ends end: the
VIO's RANSAC, keyframe checks and back end, and the pad estimator's gates, PnP and filter are
the same code.

Scenario faults at this level: `dropped_frame_fraction` drops the same frames as on the
rendered path (same seed streams; a stereo frame is lost when either camera's is);
`tag_occlusions` empty the down camera's tags; `image_noise_std` adds corner noise
(`noise_px_per_grey` per grey level) and `motion_blur_px` adds track noise (blur / sqrt(12))
and lowers the tags' decode probability. What images do to a detector beyond that (false
tags, corners biased by shading, KLT drift on low texture) is not modelled.

Pure math (landmarks, visibility, ray casting, the decode probability) is in plain functions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.measurements import StereoFeatures, TagCorners
from vioquad_drake.core.pad_layout import CELLS
from vioquad_drake.core.sample_times import capture_stamp, sample_period
from vioquad_drake.vehicle.camera_configs import enabled_cameras
from vioquad_drake.vehicle.image_faults import frame_dropped
from vioquad_drake.vehicle.world import WALLS

SURFACE_OFFSET_M = 1e-3     # landmarks sit this far off their surface (outside its box)
TEXTURED_MODELS = ("world_scene::", "obstacles::")   # ground and walls; the boxes


@dataclasses.dataclass(frozen=True)
class OrientedBox:
    X_WG: RigidTransform
    half: np.ndarray          # (3,) half extents
    name: str = ""


@dataclasses.dataclass(frozen=True)
class Landmarks:
    points: np.ndarray        # (n, 3) in W
    normals: np.ndarray       # (n, 3) outward surface normals
    strength: np.ndarray      # (n,) corner response: the detector's order


def world_boxes(plant, scene_graph) -> list:
    """The Box collision geometries of the bodies welded to the world (the static scene, the
    pedestal of a raised pad): the occluders, and the textured surfaces among them."""
    inspector = scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    boxes = []
    for body in plant.GetBodiesWeldedTo(plant.world_body()):
        X_WBody = plant.EvalBodyPoseInWorld(context, body)
        for gid in plant.GetCollisionGeometriesForBody(body):
            shape = inspector.GetShape(gid)
            if isinstance(shape, Box):
                boxes.append(OrientedBox(X_WBody @ inspector.GetPoseInFrame(gid), 0.5 * np.array(
                    [shape.width(), shape.depth(), shape.height()]), inspector.GetName(gid)))
    return boxes


def sample_box_faces(box: OrientedBox, density: float, rng, bottom: bool = False):
    """Points uniform by area on the box's faces (not the bottom one), with outward normals."""
    points, normals = [], []
    R, c = box.X_WG.rotation().matrix(), box.X_WG.translation()
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if axis == 2 and sign < 0 and not bottom:
                continue
            u, v = [a for a in range(3) if a != axis]
            area = 4.0 * box.half[u] * box.half[v]
            n = rng.poisson(density * area)
            local = np.zeros((n, 3))
            local[:, axis] = sign * box.half[axis]
            local[:, u] = rng.uniform(-box.half[u], box.half[u], n)
            local[:, v] = rng.uniform(-box.half[v], box.half[v], n)
            normal = np.zeros(3)
            normal[axis] = sign
            points.append(local @ R.T + c)
            normals.append(np.tile(R @ normal, (n, 1)))
    return np.vstack(points), np.vstack(normals)


def inside_boxes(points, boxes, tolerance: float = 0.0) -> np.ndarray:
    """True for points inside any of the boxes (grown by `tolerance`)."""
    inside = np.zeros(len(points), bool)
    for b in boxes:
        local = (points - b.X_WG.translation()) @ b.X_WG.rotation().matrix()
        inside |= np.all(np.abs(local) <= b.half + tolerance, axis=1)
    return inside


def make_landmarks(boxes, density: float, seed: int, ground_box=None, arena=WALLS,
                   keep_out=()) -> Landmarks:
    """The world's landmarks: on the faces of `boxes` and on the top of `ground_box` inside
    the arena (the walls' square, x and y in `arena`); none inside a box or in a `keep_out`
    (x_min, x_max, y_min, y_max) rectangle (the pad covers the ground). Landmarks are moved
    SURFACE_OFFSET_M out along their normals so that their own box does not hide them."""
    rng = np.random.default_rng([int(seed), 18])
    points, normals = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for b in boxes:
        p, n = sample_box_faces(b, density, rng)
        points.append(p)
        normals.append(n)
    if ground_box is not None:
        lo, hi = arena
        n = rng.poisson(density * (hi - lo) ** 2)
        top = ground_box.X_WG.translation()[2] + ground_box.half[2]
        points.append(np.column_stack([rng.uniform(lo, hi, n), rng.uniform(lo, hi, n),
                                       np.full(n, top)]))
        normals.append(np.tile([0.0, 0.0, 1.0], (n, 1)))
    points, normals = np.vstack(points), np.vstack(normals)
    points = points + SURFACE_OFFSET_M * normals
    lo, hi = arena
    keep = (np.all((points[:, :2] > lo) & (points[:, :2] < hi), axis=1)
            & ~inside_boxes(points, boxes))
    for x0, x1, y0, y1 in keep_out:
        keep &= ~((points[:, 0] > x0) & (points[:, 0] < x1) & (points[:, 1] > y0)
                  & (points[:, 1] < y1))
    strength = rng.uniform(size=len(points))
    return Landmarks(points[keep], normals[keep], strength[keep])


@dataclasses.dataclass(frozen=True)
class BoxSet:
    """Boxes stacked for the vectorised ray test: rotations (B, 3, 3), centres (B, 3), half
    extents (B, 1, 3)."""
    R: np.ndarray
    c: np.ndarray
    half: np.ndarray

    @classmethod
    def of(cls, boxes) -> "BoxSet":
        if isinstance(boxes, BoxSet):
            return boxes
        return cls(np.array([b.X_WG.rotation().matrix() for b in boxes]).reshape(-1, 3, 3),
                   np.array([b.X_WG.translation() for b in boxes]).reshape(-1, 3),
                   np.array([b.half for b in boxes]).reshape(-1, 1, 3))


def segments_blocked(origin, points, boxes) -> np.ndarray:
    """True where the segment from `origin` (3,) to a point (n, 3) passes through one of the
    boxes (OrientedBoxes or a BoxSet; slab test in each box's frame, all boxes at once)."""
    boxes = BoxSet.of(boxes)
    if not len(boxes.c) or not len(points):
        return np.zeros(len(points), bool)
    R, c, half = boxes.R, boxes.c, boxes.half
    o = np.matmul((origin - c)[:, None, :], R)                          # (B, 1, 3): R^T v
    d = np.matmul((points - origin)[None], R)                           # segment o + s d
    flat = np.abs(d) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - o) / d, (half - o) / d
    inside = np.abs(o) <= half                                          # along a flat axis
    lo = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter, leave = lo.max(axis=2), hi.min(axis=2)                       # (B, n)
    return np.any((enter <= leave) & (leave > 0.0) & (enter < 1.0), axis=0)


def visible_points(points, normals, camera: CameraModel, X_WB: RigidTransform, boxes,
                   max_incidence: float, near: float, far: float):
    """(mask, uv) of the points the camera sees: in front between `near` and `far`, inside the
    image, their surface facing the camera within `max_incidence` of its normal, and no box
    in between."""
    uv, depth = camera.project_many(points, X_WB.translation(), X_WB.rotation().matrix())
    mask = camera.in_image(uv, depth) & (depth >= near) & (depth <= far)
    origin = camera.X_WC(X_WB).translation()
    idx = np.flatnonzero(mask)
    if len(idx):
        to_camera = origin - points[idx]
        cos = np.sum(to_camera * normals[idx], axis=1) / np.linalg.norm(to_camera, axis=1)
        ok = cos >= math.cos(max_incidence)
        idx = idx[ok]
        mask[:] = False
        mask[idx[~segments_blocked(origin, points[idx], boxes)]] = True
    return mask, uv


def decode_probability(cell_px, blur_px: float, min_cell_px: float, softness_px: float,
                       blur_weight: float) -> np.ndarray:
    """A tag's chance of being decoded: a logistic step in its cell width (px), with the blur
    taking `blur_weight * blur_px` off that width."""
    x = (np.asarray(cell_px, float) - blur_weight * blur_px - min_cell_px) / softness_px
    return 1.0 / (1.0 + np.exp(-np.clip(x, -50.0, 50.0)))


def tag_cell_px(corners_uv) -> float:
    """The shortest of a projected tag's four edges over its CELLS cells, px."""
    edges = np.linalg.norm(np.roll(corners_uv, -1, axis=0) - corners_uv, axis=1)
    return float(edges.min()) / CELLS


def frame_index(t: float, offset: float, period: float) -> int:
    return int(round((t - offset) / period))


def extra_noise_px(config, faults) -> tuple:
    """(track, corner) pixel noise added by the scenario's image faults."""
    if faults is None:
        return 0.0, 0.0
    grey = config.noise_px_per_grey * float(faults.image_noise_std)
    blur = float(faults.motion_blur_px) / math.sqrt(12.0)
    return math.hypot(grey, blur), grey


# ---- the systems -----------------------------------------------------------------------------

@dataclasses.dataclass
class TrackState:
    """Which track follows each landmark (-1: none), its outlier offset, the next track id, and
    the held measurement."""
    track_of: np.ndarray
    offset: np.ndarray
    next_id: int = 0
    held: StereoFeatures = dataclasses.field(default_factory=StereoFeatures)

    def __deepcopy__(self, memo):
        return TrackState(self.track_of.copy(), self.offset.copy(), self.next_id, self.held)


class _Sampled(LeafSystem):
    """A camera sampled at 1/fps from `offset`: input `body_poses` (the plant's), the body's
    index; subclasses measure at each capture."""

    def __init__(self, body_index, period: float, offset: float, seed: int):
        super().__init__()
        self._body_index = body_index
        self._period, self._offset, self._seed = period, offset, int(seed)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))

    def _X_WB(self, context) -> RigidTransform:
        return self._poses.Eval(context)[int(self._body_index)]


class StereoFeatureSensor(_Sampled):
    """Outputs `stereo_features` (StereoFeatures), `stereo_left_image_time` and
    `stereo_right_image_time` (1: its capture time, -1 before the first)."""

    CAMERAS = (1, 2)                   # image_faults' camera indices of the left and right

    def __init__(self, body_index, left: CameraModel, right: CameraModel, config, landmarks,
                 boxes, near: float, far: float, fps: float, offset: float, faults=None,
                 seed: int = 0):
        super().__init__(body_index, sample_period(fps), offset, seed)
        self.left, self.right, self.config = left, right, config
        self.landmarks, self.boxes, self.near, self.far = landmarks, BoxSet.of(boxes), near, far
        self._drop = float(faults.dropped_frame_fraction) if faults is not None else 0.0
        self._noise = math.hypot(config.pixel_std, extra_noise_px(config, faults)[0])
        n = len(landmarks.points)
        self._state = self.DeclareAbstractState(AbstractValue.Make(
            TrackState(np.full(n, -1, np.int64), np.zeros((n, 2)))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._period, offset_sec=offset,
                                                    update=self._update)
        ticket = {self.abstract_state_ticket(self._state)}
        held = lambda c: c.get_abstract_state(self._state).get_value().held   # noqa: E731
        self.DeclareAbstractOutputPort("stereo_features", lambda: AbstractValue.Make(
            StereoFeatures()), lambda c, out: out.set_value(held(c)), prerequisites_of_calc=ticket)
        for name in ("stereo_left_image_time", "stereo_right_image_time"):
            self.DeclareVectorOutputPort(name, 1, lambda c, out: out.SetFromVector(
                [held(c).capture_time]), prerequisites_of_calc=ticket)

    def _update(self, context, state):
        t = capture_stamp(context.get_time())
        k = frame_index(t, self._offset, self._period)
        if any(frame_dropped(self._seed, cam, k, self._drop) for cam in self.CAMERAS):
            return
        s = state.get_mutable_abstract_state(self._state).get_value()
        s.held = self.measure(s, self._X_WB(context), t, np.random.default_rng(
            [self._seed, self.CAMERAS[0], k, 18]))

    def measure(self, s: TrackState, X_WB, t: float, rng) -> StereoFeatures:
        """Advance the tracks `s` to a capture at body pose X_WB; the frame's measurement."""
        c, lm = self.config, self.landmarks
        n = len(lm.points)
        seen, uv = visible_points(lm.points, lm.normals, self.left, X_WB, self.boxes,
                                  c.max_incidence, self.near, self.far)
        lost = seen & (s.track_of >= 0) & (rng.uniform(size=n) < c.track_loss_rate)
        new = seen & ((s.track_of < 0) | lost)
        s.track_of[~seen] = -1
        s.track_of[new] = s.next_id + np.arange(np.count_nonzero(new))
        s.next_id += int(np.count_nonzero(new))
        s.offset[new] = 0.0
        jump = seen & ~new & (rng.uniform(size=n) < c.outlier_rate)
        size = rng.uniform(c.outlier_px[0], c.outlier_px[1], n)
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        s.offset[jump] += (size[:, None] * np.column_stack([np.cos(angle), np.sin(angle)]))[jump]
        idx = np.flatnonzero(seen)
        seen_r, uv_r = visible_points(lm.points[idx], lm.normals[idx], self.right, X_WB,
                                      self.boxes, c.max_incidence, self.near, self.far)
        noise = rng.normal(0.0, self._noise, (len(idx), 3))
        uv_left = uv[idx] + s.offset[idx] + noise[:, :2]
        u_right = np.where(seen_r, uv_r[:, 0] + s.offset[idx, 0] + noise[:, 2], np.nan)
        return StereoFeatures(capture_time=float(t), track_ids=s.track_of[idx].copy(),
                              uv_left=uv_left, u_right=u_right, strength=lm.strength[idx])


@dataclasses.dataclass
class HeldCorners:
    value: TagCorners = dataclasses.field(default_factory=TagCorners)


class TagCornerSensor(_Sampled):
    """Outputs `down_tag_corners` (TagCorners) and `down_image_time` (1). `pad_pose(poses)`
    gives X_WA from the plant's body poses (a still pad ignores them)."""

    CAMERA = 0

    def __init__(self, body_index, camera: CameraModel, config, layout, pad_pose, boxes,
                 near: float, fps: float, offset: float, faults=None, seed: int = 0):
        super().__init__(body_index, sample_period(fps), offset, seed)
        self.camera, self.config, self.layout = camera, config, layout
        self._corners_A = np.concatenate([tag.corners_A for tag in layout.tags])   # (4T, 3)
        self.boxes = BoxSet.of(boxes)
        self._pad_pose, self.near = pad_pose, near
        self._drop = float(faults.dropped_frame_fraction) if faults is not None else 0.0
        self._blur = float(faults.motion_blur_px) if faults is not None else 0.0
        self._noise = math.hypot(config.tag_corner_std, extra_noise_px(config, faults)[1])
        self._occlusions = ([(float(o.start), float(o.end)) for o in faults.tag_occlusions]
                            if faults is not None else [])
        self._held = self.DeclareAbstractState(AbstractValue.Make(HeldCorners()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._period, offset_sec=offset,
                                                    update=self._update)
        ticket = {self.abstract_state_ticket(self._held)}
        held = lambda c: c.get_abstract_state(self._held).get_value().value   # noqa: E731
        self.DeclareAbstractOutputPort("down_tag_corners", lambda: AbstractValue.Make(
            TagCorners()), lambda c, out: out.set_value(held(c)), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("down_image_time", 1, lambda c, out: out.SetFromVector(
            [held(c).capture_time]), prerequisites_of_calc=ticket)

    def _update(self, context, state):
        t = capture_stamp(context.get_time())
        k = frame_index(t, self._offset, self._period)
        if frame_dropped(self._seed, self.CAMERA, k, self._drop):
            return
        if any(a <= t <= b for a, b in self._occlusions):
            value = TagCorners(float(t), ())
        else:
            poses = self._poses.Eval(context)
            value = self.measure(poses[int(self._body_index)], self._pad_pose(poses), t,
                                 np.random.default_rng([self._seed, self.CAMERA, k, 18]))
        state.get_mutable_abstract_state(self._held).set_value(HeldCorners(value))

    def measure(self, X_WB, X_WA, t: float, rng) -> TagCorners:
        """Every tag at once (one projection, one ray test); the draws per tag in layout order
        (a uniform for the decode, then the corners' noise), whether or not the tag is seen."""
        c = self.config
        tags = self.layout.tags
        R_WA = X_WA.rotation().matrix()
        corners_W = self._corners_A @ R_WA.T + (X_WA.translation() + SURFACE_OFFSET_M * R_WA[:, 2])
        uv, depth = self.camera.project_many(corners_W, X_WB.translation(),
                                             X_WB.rotation().matrix())
        uv4, depth4 = uv.reshape(-1, 4, 2), depth.reshape(-1, 4)
        cell = np.linalg.norm(np.roll(uv4, -1, axis=1) - uv4, axis=2).min(axis=1) / CELLS
        finite = np.all(np.isfinite(uv4), axis=(1, 2))
        p_detect = np.where(finite, decode_probability(np.where(finite, cell, 0.0), self._blur,
                                                       c.tag_min_cell_px, c.tag_softness_px,
                                                       c.tag_blur_weight), 0.0)
        origin = self.camera.X_WC(X_WB).translation()
        seen = (np.all(self.camera.in_image(uv4, depth4), axis=1)
                & np.all(depth4 >= self.near, axis=1)
                & ~np.any(segments_blocked(origin, corners_W, self.boxes).reshape(-1, 4), axis=1))
        facing = np.dot(origin - X_WA.translation(), R_WA[:, 2]) > 0.0
        out = []
        for i, tag in enumerate(tags):
            draw, noise = rng.uniform(), rng.normal(0.0, self._noise, (4, 2))
            if facing and seen[i] and draw < p_detect[i]:
                out.append((int(tag.id), uv4[i] + noise))
        return TagCorners(float(t), tuple(out))


# ---- wiring (SimVehicle) ---------------------------------------------------------------------

def _pad_pose_function(world):
    if world.platform is None:
        X_WA = world.X_WA
        return lambda poses: X_WA
    index, X_PA = int(world.platform.index()), world.X_PA
    return lambda poses: poses[index] @ X_PA


def add_measurement_cameras(builder, vehicle, sensors, world_config, faults=None,
                            seed: int = 0, body_poses=None) -> dict:
    """The measurement-level cameras `sensors` (SensorsConfig) enables, on SimVehicle
    `vehicle` (its plant, body and world handles) or the SITL RenderWorld (its posed body's
    `body_poses`, since that plant is never simulated); returns their CameraModels by port
    prefix, as sensors.add_cameras does."""
    plant, body = vehicle.plant, vehicle.body
    config = sensors.measurement
    boxes = world_boxes(plant, vehicle.scene_graph)
    cameras = enabled_cameras(sensors)
    models = {prefix: CameraModel.from_camera_config(c) for prefix, c in cameras.items()}
    occluders = [b for b in boxes if "ground_plane" not in b.name]
    poses = body_poses if body_poses is not None else plant.get_body_poses_output_port()
    if "stereo_left" in cameras:
        textured = [b for b in occluders if any(m in b.name for m in TEXTURED_MODELS)
                    and (world_config.textured or "world_scene::" not in b.name)]
        ground = next((b for b in boxes if "world_scene::ground_plane" in b.name), None)
        keep_out = []
        world = vehicle.world
        if world.platform is None:            # no ground texture under a still pad
            p, h = world.X_WA.translation(), world.pad_config.size / math.sqrt(2.0)
            keep_out.append((p[0] - h, p[0] + h, p[1] - h, p[1] + h))
        landmarks = make_landmarks(textured, config.landmark_density, config.landmark_seed,
                                   ground_box=ground, keep_out=keep_out)
        left = cameras["stereo_left"]
        sensor = builder.AddNamedSystem("stereo_features", StereoFeatureSensor(
            body.index(), models["stereo_left"], models["stereo_right"], config, landmarks,
            occluders, left.clipping_near, left.clipping_far, left.fps, left.capture_offset,
            faults, seed))
        builder.Connect(poses, sensor.GetInputPort("body_poses"))
        for name in ("stereo_features", "stereo_left_image_time", "stereo_right_image_time"):
            builder.ExportOutput(sensor.GetOutputPort(name), name)
    if "down" in cameras:
        down = cameras["down"]
        sensor = builder.AddNamedSystem("down_tag_corners", TagCornerSensor(
            body.index(), models["down"], config, vehicle.world.layout,
            _pad_pose_function(vehicle.world), occluders, down.clipping_near, down.fps,
            down.capture_offset, faults, seed))
        builder.Connect(poses, sensor.GetInputPort("body_poses"))
        for name in ("down_tag_corners", "down_image_time"):
            builder.ExportOutput(sensor.GetOutputPort(name), name)
    return models
