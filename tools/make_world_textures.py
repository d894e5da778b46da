#!/usr/bin/env python3
"""Build the textured world the cameras see: ground, an enclosure of walls, boxes and pillars.

    python tools/make_world_textures.py [--out models/world] [--seed 7]

Nothing is downloaded: every texture is drawn here from seeded random shapes (flat-coloured
polygons, discs and bars over several scales, with luminance spread over the whole range so
that the grey images the VIO tracks have corners everywhere). Each texture is an atlas of
2 x 2 tiles; the meshes map every 2 m quad to one tile in one of 8 orientations, so nothing
visibly repeats (Drake's VTK renderer clamps texture coordinates, it does not tile them).

Writes OUT/{ground,walls,obstacles}.png, .obj, .mtl and OUT/world.sdf (ground, walls: the
`world.textured` part) and OUT/obstacles.sdf (boxes and pillars with collision: the
`world.obstacles` part). The flight area is x, y in [0, 4] m (the default search) with the
pad near (4, 4); walls stand at x, y = -5 and 9 m, 6 m high, and the obstacles keep at least
2 m clear of [0, 4] x [0, 4].
"""

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from vioquad_drake.core.paths import MODELS_DIR

QUAD = 2.0                     # m per texture tile
WALL_LO, WALL_HI, WALL_H = -5.0, 9.0, 6.0
GROUND_Z = -0.003              # the visual ground sits under the pad (z = 0) to avoid z-fighting

# Obstacles: (kind, centre x, y, size x, y, z); all >= 2 m from the flight area.
OBSTACLES = [
    ("box", -2.5, 1.0, 1.0, 1.0, 1.0), ("box", -2.2, 5.5, 1.2, 0.8, 0.7),
    ("box", 7.0, -2.0, 1.0, 1.4, 1.2), ("box", 6.8, 6.5, 1.0, 1.0, 1.6),
    ("box", 1.5, -3.0, 1.6, 0.8, 0.8), ("box", 3.0, 7.3, 1.2, 1.0, 1.0),
    ("box", 7.2, 2.5, 0.8, 1.2, 0.6),
    ("pillar", -3.0, -3.0, 0.4, 0.4, 3.0), ("pillar", 7.5, -3.2, 0.4, 0.4, 3.0),
    ("pillar", -3.2, 7.5, 0.4, 0.4, 3.0), ("pillar", 7.6, 7.6, 0.4, 0.4, 3.0),
    ("pillar", -3.0, 3.0, 0.3, 0.3, 2.5), ("pillar", 3.5, -3.2, 0.3, 0.3, 2.5),
]


def random_colour(rng) -> tuple:
    lum = rng.uniform(15, 240)
    hue = rng.normal(size=3) * rng.uniform(10, 70)
    return tuple(int(v) for v in np.clip(lum + hue - hue.mean(), 0, 255))


# (fraction of the tile, count) per scale: the smallest shapes are >= 6 cm on the ground and
# >= 8 cm on the walls, so that they stay a few pixels wide where the stereo pair sees them
# (3-12 m away) rather than aliasing into flicker.
SCALES = {"ground": [(1 / 4, 12), (1 / 8, 40), (1 / 16, 120), (1 / 32, 320)],
          "walls": [(1 / 4, 10), (1 / 8, 40), (1 / 14, 110), (1 / 24, 220)],
          "obstacles": [(1 / 4, 10), (1 / 8, 40), (1 / 16, 120), (1 / 24, 160)]}


def draw_tile(rng, n: int, scales) -> np.ndarray:
    """One n x n tile of random flat shapes over the given scales."""
    tile = np.empty((n, n, 3), np.uint8)
    tile[:] = random_colour(rng)
    for fraction, count in scales:
        scale = n * fraction
        for _ in range(count):
            c = rng.uniform(-0.05 * n, 1.05 * n, 2)
            r = scale * rng.uniform(0.4, 1.0)
            colour = random_colour(rng)
            kind = rng.integers(4)
            if kind == 0:        # disc
                cv2.circle(tile, tuple(int(v) for v in c), int(r), colour, -1, cv2.LINE_8)
            elif kind == 1:      # rotated bar
                a = rng.uniform(0, np.pi)
                d = np.array([np.cos(a), np.sin(a)])
                e = np.array([-d[1], d[0]])
                w = r * rng.uniform(0.15, 0.5)
                pts = np.array([c + r * d + w * e, c + r * d - w * e, c - r * d - w * e,
                                c - r * d + w * e])
                cv2.fillPoly(tile, [pts.astype(np.int32)], colour, cv2.LINE_8)
            else:                # triangle or quadrilateral
                k = 3 if kind == 2 else 4
                angles = np.sort(rng.uniform(0, 2 * np.pi, k))
                radii = r * rng.uniform(0.5, 1.0, k)
                pts = c + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
                cv2.fillPoly(tile, [pts.astype(np.int32)], colour, cv2.LINE_8)
    return tile


def atlas(rng, tile_px: int, scales) -> np.ndarray:
    tiles = [draw_tile(rng, tile_px, scales) for _ in range(4)]
    return np.vstack([np.hstack(tiles[0:2]), np.hstack(tiles[2:4])])


def tile_uv(tile: int, orientation: int) -> np.ndarray:
    """UVs of a quad's 4 corners (in order (0,0), (1,0), (1,1), (0,1) of the quad) on one
    atlas tile, in one of 8 orientations (4 rotations x mirror)."""
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    corners = np.roll(corners, orientation % 4, axis=0)
    if orientation >= 4:
        corners = corners[::-1]
    u0, v0 = (tile % 2) * 0.5, (tile // 2) * 0.5
    # A small inset keeps linear filtering from bleeding the neighbouring tile in.
    inset = 0.5 / 1024
    return np.column_stack([u0 + inset + corners[:, 0] * (0.5 - 2 * inset),
                            v0 + inset + corners[:, 1] * (0.5 - 2 * inset)])


class ObjWriter:
    def __init__(self, name: str):
        self.name = name
        self.v, self.vt, self.vn, self.f = [], [], [], []

    def quad(self, corners, normal, uv):
        """corners: 4 x 3, counter-clockwise seen from the side the normal points to."""
        base_v, base_t = len(self.v), len(self.vt)
        self.v.extend(corners)
        self.vt.extend(uv)
        self.vn.append(normal)
        n = len(self.vn)
        idx = [(base_v + i + 1, base_t + i + 1) for i in range(4)]
        for tri in ((0, 1, 2), (0, 2, 3)):
            self.f.append(" ".join(f"{idx[i][0]}/{idx[i][1]}/{n}" for i in tri))

    def box(self, rng, centre, size):
        """The five visible faces (no bottom) of an axis-aligned box, each on a random tile."""
        c, h = np.asarray(centre, float), np.asarray(size, float) / 2
        for axis in range(3):
            for sign in (1, -1):
                if axis == 2 and sign < 0:
                    continue
                normal = np.zeros(3)
                normal[axis] = sign
                a, b = [(axis + 1) % 3, (axis + 2) % 3]
                if sign < 0:
                    a, b = b, a
                pts = []
                for da, db in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    p = c + normal * h
                    p[a] += da * h[a]
                    p[b] += db * h[b]
                    pts.append(p)
                self.quad(pts, normal, tile_uv(rng.integers(4), rng.integers(8)))

    def write(self, out: Path):
        lines = [f"# {self.name}: written by tools/make_world_textures.py", f"mtllib {self.name}.mtl"]
        lines += [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in self.v]
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in self.vt]
        lines += [f"vn {x:.1f} {y:.1f} {z:.1f}" for x, y, z in self.vn]
        lines += [f"usemtl {self.name}"] + [f"f {f}" for f in self.f]
        (out / f"{self.name}.obj").write_text("\n".join(lines) + "\n")
        (out / f"{self.name}.mtl").write_text(
            f"newmtl {self.name}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
            f"map_Kd {self.name}.png\n")


def ground_mesh(rng) -> ObjWriter:
    obj = ObjWriter("ground")
    steps = np.arange(WALL_LO, WALL_HI - 1e-9, QUAD)
    for x in steps:
        for y in steps:
            pts = [[x, y, GROUND_Z], [x + QUAD, y, GROUND_Z], [x + QUAD, y + QUAD, GROUND_Z],
                   [x, y + QUAD, GROUND_Z]]
            obj.quad(pts, [0, 0, 1], tile_uv(rng.integers(4), rng.integers(8)))
    return obj


def walls_mesh(rng) -> ObjWriter:
    """Four inward-facing walls around the area."""
    obj = ObjWriter("walls")
    lo, hi = WALL_LO, WALL_HI
    # (start corner, direction along the wall, inward normal)
    walls = [((lo, lo), (1, 0), (0, 1)), ((hi, lo), (0, 1), (-1, 0)),
             ((hi, hi), (-1, 0), (0, -1)), ((lo, hi), (0, -1), (1, 0))]
    for start, d, normal in walls:
        start, d = np.array(start, float), np.array(d, float)
        for i in range(int(round((hi - lo) / QUAD))):
            for j in range(int(round(WALL_H / QUAD))):
                a, b = start + d * i * QUAD, start + d * (i + 1) * QUAD
                z0, z1 = j * QUAD, (j + 1) * QUAD
                # counter-clockwise seen from inside: left-to-right along d is reversed
                pts = [[b[0], b[1], z0], [a[0], a[1], z0], [a[0], a[1], z1], [b[0], b[1], z1]]
                obj.quad(pts, [normal[0], normal[1], 0], tile_uv(rng.integers(4), rng.integers(8)))
    return obj


def obstacles_mesh(rng) -> ObjWriter:
    obj = ObjWriter("obstacles")
    for _, x, y, sx, sy, sz in OBSTACLES:
        obj.box(rng, [x, y, sz / 2], [sx, sy, sz])
    return obj


SDF_HEADER = '<?xml version="1.0"?>\n<!-- Written by tools/make_world_textures.py: edit there. -->\n' \
             '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
FRICTION = ("<drake:proximity_properties><drake:mu_dynamic>0.8</drake:mu_dynamic>"
            "<drake:mu_static>0.9</drake:mu_static></drake:proximity_properties>")


def collision_box(name, centre, size) -> str:
    return (f'      <collision name="{name}"><pose>{centre[0]} {centre[1]} {centre[2]} 0 0 0</pose>'
            f'<geometry><box><size>{size[0]} {size[1]} {size[2]}</size></box></geometry>'
            f'{FRICTION}</collision>\n')


def mesh_visual(name) -> str:
    return (f'      <visual name="{name}"><geometry><mesh><uri>{name}.obj</uri></mesh></geometry>'
            '</visual>\n')


def write_sdfs(out: Path):
    mid, span = (WALL_LO + WALL_HI) / 2, WALL_HI - WALL_LO
    walls = [("wall_south", (mid, WALL_LO - 0.1, WALL_H / 2), (span, 0.2, WALL_H)),
             ("wall_north", (mid, WALL_HI + 0.1, WALL_H / 2), (span, 0.2, WALL_H)),
             ("wall_west", (WALL_LO - 0.1, mid, WALL_H / 2), (0.2, span, WALL_H)),
             ("wall_east", (WALL_HI + 0.1, mid, WALL_H / 2), (0.2, span, WALL_H))]
    body = ('  <model name="world_scene">\n    <static>true</static>\n    <link name="scene">\n'
            + collision_box("ground_plane", (0, 0, -0.5), (200, 200, 1))
            + "".join(collision_box(n, c, s) for n, c, s in walls)
            + mesh_visual("ground") + mesh_visual("walls")
            + "    </link>\n  </model>\n</sdf>\n")
    (out / "world.sdf").write_text(SDF_HEADER + body)
    boxes = "".join(collision_box(f"{kind}_{i}", (x, y, sz / 2), (sx, sy, sz))
                    for i, (kind, x, y, sx, sy, sz) in enumerate(OBSTACLES))
    body = ('  <model name="obstacles">\n    <static>true</static>\n    <link name="obstacles">\n'
            + boxes + mesh_visual("obstacles") + "    </link>\n  </model>\n</sdf>\n")
    (out / "obstacles.sdf").write_text(SDF_HEADER + body)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(MODELS_DIR / "world"))
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--tile-px", type=int, default=1024, help="texels per 2 m tile")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    for name, make_mesh, tile_px in [("ground", ground_mesh, args.tile_px),
                                     ("walls", walls_mesh, args.tile_px),
                                     ("obstacles", obstacles_mesh, args.tile_px // 2)]:
        image = atlas(rng, tile_px, SCALES[name])
        cv2.imwrite(str(out / f"{name}.png"), image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        make_mesh(rng).write(out)
    write_sdfs(out)
    sizes = {p.name: p.stat().st_size // 1024 for p in sorted(out.glob("*.png"))}
    print(f"wrote {out}: world.sdf, obstacles.sdf, textures (KiB) {sizes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
