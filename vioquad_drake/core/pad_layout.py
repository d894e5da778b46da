"""The landing pad's tag layout: which AprilTag 36h11 markers sit where on the pad.

The pad frame A: origin at the centre of the pad's top surface, z up (out of the pad), x along
the pad's yaw. The texture PNG shows the pad as seen from above with +x_A to the right and
+y_A up. Each tag's `size` is the edge of its black square (the 8 x 8-cell marker with its
one-cell black border, what both OpenCV and AprilTag report corners of). Corners are in
OpenCV ArUco order: top-left, top-right, bottom-right, bottom-left of the marker as printed
(for yaw 0 the marker's top edge faces +y_A). pupil_apriltags reports the same physical
corners in the order `corners[PUPIL_FROM_OPENCV]`.

`multiscale_layout` is the design (written out by tools/make_landing_pad.py); the estimator
reads the YAML with `load_pad_layout`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml

FAMILY = "tag36h11"
CELLS = 8                       # cells across the black square (6 data + 2 border)
PUPIL_FROM_OPENCV = (1, 0, 3, 2)  # pupil corner k is OpenCV corner PUPIL_FROM_OPENCV[k]


@dataclasses.dataclass(frozen=True)
class PadTag:
    id: int
    size: float                  # black-square edge, m
    position: tuple              # centre in A, m
    yaw: float = 0.0             # marker rotation about z_A, rad

    @property
    def corners_A(self) -> np.ndarray:
        """(4, 3) corners in A, OpenCV order (TL, TR, BR, BL as printed)."""
        h = self.size / 2.0
        local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        xy = local @ np.array([[c, s], [-s, c]]) + np.asarray(self.position[:2])
        return np.column_stack([xy, np.full(4, float(self.position[2]))])

    @property
    def cell(self) -> float:
        return self.size / CELLS


@dataclasses.dataclass(frozen=True)
class PadLayout:
    pad_size: float
    tags: tuple
    family: str = FAMILY
    directory: Path | None = None      # where the YAML (and mesh, texture) live
    mesh: str = "pad.obj"
    texture: str = "pad.png"
    mesh_size: float = 0.0             # the pad size the mesh file was written at (0: pad_size)

    def scaled(self, pad_size: float) -> "PadLayout":
        """The same design printed at another pad size."""
        k = pad_size / self.pad_size
        tags = tuple(PadTag(t.id, t.size * k, tuple(np.asarray(t.position) * k), t.yaw)
                     for t in self.tags)
        return dataclasses.replace(self, pad_size=pad_size, tags=tags,
                                   mesh_size=self.mesh_size or self.pad_size)

    def tag(self, tag_id: int) -> PadTag:
        for t in self.tags:
            if t.id == tag_id:
                return t
        raise KeyError(f"tag id {tag_id} is not on the pad (ids {self.ids})")

    @property
    def ids(self) -> list:
        return [t.id for t in self.tags]

    def corners(self) -> dict:
        return {t.id: t.corners_A for t in self.tags}

    @property
    def mesh_path(self) -> Path:
        return Path(self.directory) / self.mesh


def multiscale_layout(pad_size: float = 1.0) -> PadLayout:
    """Four scales, in the spirit of the thesis's recursive pad (sizes for a 1 m pad):

    - 4 tags of 0.34 m in the quadrants (decodable from 3 m: 36 px, 4.5 px per cell);
    - 8 tags of 0.12 m on the arms of the central cross (0.3 to 2 m);
    - 4 tags of 0.05 m around the centre (all four in view at 0.1 m, 53 px at 0.3 m);
    - 1 tag of 0.02 m at the centre (the camera 0.05 m above the pad when landed).
    Each tag keeps at least one cell of white around it, inside the pad. All positions and
    sizes are multiples of 0.25 mm, so a 4000 px texture draws every cell edge on a texel edge.
    """
    tags = []
    big = 0.34
    for k, (sx, sy) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        tags.append(PadTag(k, big, (sx * 0.2875, sy * 0.2875, 0.0)))
    mid = 0.12
    k = 4
    for d in (0.165, 0.355):
        for x, y in [(0.0, d), (-d, 0.0), (0.0, -d), (d, 0.0)]:
            tags.append(PadTag(k, mid, (x, y, 0.0)))
            k += 1
    small = 0.05
    for sx, sy in [(1, 1), (-1, 1), (-1, -1), (1, -1)]:
        tags.append(PadTag(k, small, (sx * 0.04375, sy * 0.04375, 0.0)))
        k += 1
    tags.append(PadTag(k, 0.02, (0.0, 0.0, 0.0)))
    return PadLayout(pad_size=1.0, tags=tuple(tags)).scaled(pad_size)


def layout_to_dict(layout: PadLayout, pdf: str | None = "pad.pdf") -> dict:
    return {
        "family": layout.family,
        "pad_size": float(layout.pad_size),
        "frame": "A: origin at the pad's top-surface centre, z up (out of the pad), x along the pad's yaw",
        "size_means": "edge of the black square (8x8 cells incl. the black border), m",
        "corner_order": "OpenCV ArUco: top-left, top-right, bottom-right, bottom-left of the marker "
                        "as printed, viewed from above (yaw 0: marker top towards +y_A); "
                        f"pupil_apriltags corner k = corners[{list(PUPIL_FROM_OPENCV)}[k]]",
        "mesh": layout.mesh,
        "texture": layout.texture,
        "pdf": pdf,
        "tags": [{"id": int(t.id), "size": round(float(t.size), 9),
                  "position": [round(float(v), 9) for v in t.position],
                  "yaw": round(float(t.yaw), 9),
                  "corners": [[round(float(v), 9) for v in c] for c in t.corners_A]}
                 for t in layout.tags],
    }


def load_pad_layout(path, pad_size: float | None = None) -> PadLayout:
    """Read the layout YAML; `pad_size` rescales it (the same design printed larger/smaller)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pad layout {path}: no such file "
                                "(make it with tools/make_landing_pad.py)")
    data = yaml.safe_load(path.read_text())
    try:
        if data["family"] != FAMILY:
            raise ValueError(f"family {data['family']!r}, expected {FAMILY!r}")
        tags = []
        for i, t in enumerate(data["tags"]):
            tag = PadTag(int(t["id"]), float(t["size"]), tuple(float(v) for v in t["position"]),
                         float(t.get("yaw", 0.0)))
            if "corners" in t and not np.allclose(np.asarray(t["corners"], dtype=float),
                                                   tag.corners_A, atol=1e-6):
                raise ValueError(f"tags[{i}] (id {tag.id}): corners disagree with position/size/yaw")
            tags.append(tag)
        ids = [t.id for t in tags]
        if len(set(ids)) != len(ids):
            raise ValueError("tag ids repeat")
        layout = PadLayout(pad_size=float(data["pad_size"]), tags=tuple(tags),
                           directory=path.parent, mesh=data.get("mesh", "pad.obj"),
                           texture=data.get("texture", "pad.png"),
                           mesh_size=float(data["pad_size"]))
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"pad layout {path}: {err}") from None
    return layout if pad_size is None else layout.scaled(pad_size)
