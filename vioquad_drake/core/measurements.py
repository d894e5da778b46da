"""What measurement-level cameras hand the estimators instead of images (scenario
`sensors.model: measurement`): the stereo pair's feature tracks and the down camera's tag
corners, as a tracker and a tag detector would report them. Plain values, no Context.

Pixels follow Drake and OpenCV (the centre of the top-left pixel is (0, 0)); the stereo pair
is ideal and rectified, so a feature's right-image row is its left row and only its column is
given.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def _empty(shape, dtype=float):
    return dataclasses.field(default_factory=lambda: np.zeros(shape, dtype))


@dataclasses.dataclass(frozen=True)
class StereoFeatures:
    """One stereo capture's tracks. A track id stays the same while the tracker follows one
    point; a lost and re-found point gets a new id (as KLT and a new detection would)."""
    capture_time: float = -1.0
    track_ids: np.ndarray = _empty(0, np.int64)   # (n,)
    uv_left: np.ndarray = _empty((0, 2))          # (n, 2) px
    u_right: np.ndarray = _empty(0)               # (n,) px; NaN: not seen by the right camera
    strength: np.ndarray = _empty(0)              # (n,) corner response: detection order

    def __len__(self) -> int:
        return len(self.track_ids)


@dataclasses.dataclass(frozen=True)
class TagCorners:
    """One down-camera capture's decoded tags: (tag id, (4, 2) corners in OpenCV ArUco order,
    as `pad_layout.PadTag.corners_A`)."""
    capture_time: float = -1.0
    tags: tuple = ()
