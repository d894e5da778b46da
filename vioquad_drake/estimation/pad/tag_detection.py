"""AprilTag detection for the landing pad (pure functions, no Context): two backends reading the
same tag36h11 codes, the decimation policy by distance, and the tag-id gate.

- `apriltag3`: the AprilTag 3 library through `pupil_apriltags` (the thesis's detector).
- `opencv`: `cv2.aruco.ArucoDetector` with DICT_APRILTAG_36h11 and AprilTag corner refinement
  (which also finds its candidate quads with AprilTag's thresholding, `aprilTagQuadDecimate`).

Both report `TagDetection`s with corners in OpenCV ArUco order (top-left, top-right,
bottom-right, bottom-left of the marker as printed; `pad_layout.PadTag.corners_A` order) and
in Drake's and OpenCV's pixel convention (the centre of the top-left pixel is (0, 0)); AprilTag 3
uses that convention too (checked on rendered frames: mean corner offset < 0.03 px).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from vioquad_drake.core.pad_layout import FAMILY, PUPIL_FROM_OPENCV

BACKENDS = ("apriltag3", "opencv")
DECIMATIONS = (1.0, 1.5, 2.0, 3.0, 4.0)
BORDER_MARGIN_PX = 1.0


@dataclasses.dataclass(frozen=True)
class TagDetection:
    tag_id: int
    corners: np.ndarray       # (4, 2) px, OpenCV order
    margin: float = math.nan  # AprilTag 3's decision margin (NaN for OpenCV)
    hamming: int = 0          # bits corrected (AprilTag 3; 0 for OpenCV)

    @property
    def centre(self) -> np.ndarray:
        return self.corners.mean(axis=0)


def to_gray(image) -> np.ndarray:
    """A contiguous uint8 grey image from a Drake `ImageRgba8U` / `ImageRgb8U` / `ImageGrey8U`
    or an (H, W[, C]) uint8 array."""
    array = np.asarray(image.data if hasattr(image, "data") else image)
    if array.dtype != np.uint8:
        raise ValueError(f"down image: expected 8-bit pixels, got dtype {array.dtype}")
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[:, :, 0]
    if array.ndim == 2:
        return np.ascontiguousarray(array)
    if array.ndim != 3 or array.shape[2] not in (3, 4):
        raise ValueError(f"down image: expected (H, W), (H, W, 3) or (H, W, 4), got {array.shape}")
    code = cv2.COLOR_RGBA2GRAY if array.shape[2] == 4 else cv2.COLOR_RGB2GRAY
    return cv2.cvtColor(array, code)


def decimation_for_distance(distance: float | None, fx: float, tag_size: float,
                            min_decimated_px: float, default: float = 2.0) -> float:
    """The quad decimation for a pad at `distance` (m, camera to pad centre): the largest of
    DECIMATIONS that keeps a `tag_size` tag at least `min_decimated_px` wide in the decimated
    image (quad finding runs on that image; decoding and edge refinement use full resolution).
    Unknown distance: `default`."""
    if distance is None or not math.isfinite(distance) or distance <= 0.0:
        return float(default)
    edge_px = fx * tag_size / distance
    fitting = [d for d in DECIMATIONS if edge_px / d >= min_decimated_px]
    return max(fitting) if fitting else DECIMATIONS[0]


def _pupil_detector_class():
    import pupil_apriltags

    class Detector(pupil_apriltags.Detector):
        """pupil_apriltags 1.0.4 frees the tag family before the detector that still uses it
        (an intermittent segfault at exit, pupil-labs/apriltags#46); free them in order."""

        def __del__(self):
            ptr, self.tag_detector_ptr = getattr(self, "tag_detector_ptr", None), None
            if ptr is None:
                return
            self.libc.apriltag_detector_destroy.restype = None
            self.libc.apriltag_detector_destroy(ptr)
            for family in self.tag_families.values():
                self.libc.tag36h11_destroy.restype = None
                self.libc.tag36h11_destroy(family)
            self.tag_families = {}

    return Detector


class AprilTag3Backend:
    """pupil_apriltags' Detector, family tag36h11; decimation set per frame."""

    name = "apriltag3"

    def __init__(self, threads: int = 2, quad_sigma: float = 0.0,
                 decode_sharpening: float = 0.25, max_hamming: int = 1):
        self._detector = _pupil_detector_class()(FAMILY, nthreads=int(threads),
                                                 quad_decimate=2.0, quad_sigma=quad_sigma,
                                                 refine_edges=1)
        # pupil_apriltags 1.0.4 casts decode_sharpening to int in its constructor: set it here.
        self._detector.tag_detector_ptr.contents.decode_sharpening = float(decode_sharpening)
        self.max_hamming = int(max_hamming)
        self._opencv_from_pupil = np.argsort(PUPIL_FROM_OPENCV)

    def detect(self, gray: np.ndarray, decimate: float = 2.0) -> list:
        self._detector.tag_detector_ptr.contents.quad_decimate = float(decimate)
        out = []
        for d in self._detector.detect(gray):
            if d.hamming > self.max_hamming:
                continue
            # pupil corner k is OpenCV corner PUPIL_FROM_OPENCV[k].
            corners = np.asarray(d.corners, dtype=float)[self._opencv_from_pupil]
            out.append(TagDetection(int(d.tag_id), corners, float(d.decision_margin),
                                    int(d.hamming)))
        return out


class OpenCvBackend:
    """cv2.aruco.ArucoDetector, DICT_APRILTAG_36h11, CORNER_REFINE_APRILTAG; one detector per
    decimation (its `aprilTagQuadDecimate`), made on first use."""

    name = "opencv"

    def __init__(self, threads: int = 2):
        cv2.setNumThreads(int(threads))
        self._dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._detectors = {}

    def _detector(self, decimate: float):
        if decimate not in self._detectors:
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
            params.aprilTagQuadDecimate = float(decimate)
            self._detectors[decimate] = cv2.aruco.ArucoDetector(self._dictionary, params)
        return self._detectors[decimate]

    def detect(self, gray: np.ndarray, decimate: float = 2.0) -> list:
        corners, ids, _ = self._detector(float(decimate)).detectMarkers(gray)
        if ids is None:
            return []
        return [TagDetection(int(i), np.asarray(c, dtype=float).reshape(4, 2))
                for c, i in zip(corners, ids.ravel())]


def make_backend(name: str, threads: int = 2):
    if name == "apriltag3":
        return AprilTag3Backend(threads=threads)
    if name == "opencv":
        return OpenCvBackend(threads=threads)
    raise ValueError(f"key 'pad_estimator.backend': unknown {name!r} (expected one of {BACKENDS})")


def gate_ids(detections, layout):
    """(detections of tags on the pad, ids of the others). A repeated pad id (a tag seen twice
    cannot be) drops every copy of it."""
    on_pad = set(layout.ids)
    counts = {}
    for d in detections:
        counts[d.tag_id] = counts.get(d.tag_id, 0) + 1
    kept = [d for d in detections if d.tag_id in on_pad and counts[d.tag_id] == 1]
    foreign = sorted({d.tag_id for d in detections
                      if d.tag_id not in on_pad or counts[d.tag_id] > 1})
    return kept, foreign


def gate_border(detections, width: int, height: int, margin_px: float = BORDER_MARGIN_PX):
    """The detections whose four corners are all inside the image by `margin_px`. AprilTag 3
    decodes a tag cut by the image border and extrapolates the missing corner (tens of pixels
    off on rendered frames): such a tag would only drag the joint fit."""
    lo = -0.5 + margin_px
    return [d for d in detections
            if np.all(d.corners >= lo) and np.all(d.corners[:, 0] <= width - 0.5 - margin_px)
            and np.all(d.corners[:, 1] <= height - 0.5 - margin_px)]
