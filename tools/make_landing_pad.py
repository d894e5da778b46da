#!/usr/bin/env python3
"""Build the AprilTag landing pad: texture, mesh, layout YAML and a printable PDF.

    python tools/make_landing_pad.py [--out models/landing_pad] [--size 1.0] [--texels 4000]

Writes OUT/pad.png (the pad seen from above: +x_A right, +y_A up), OUT/pad.obj + pad.mtl
(a unit-textured square at z = 0 of frame A, used as an SDF/Drake <mesh>, seen by the cameras
and in Meshcat), OUT/pad_layout.yaml (each tag's id, size, pose and corners in A; read by
the pad estimator) and OUT/pad.pdf (vector, true scale: the page is the pad). The markers
are OpenCV's DICT_APRILTAG_36h11 (the same codes and ids as AprilTag 3's tag36h11). The design
is `vioquad_drake.core.pad_layout.multiscale_layout`.
"""

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml

from vioquad_drake.core.pad_layout import CELLS, layout_to_dict, multiscale_layout
from vioquad_drake.core.paths import MODELS_DIR


def marker_cells(tag_id: int) -> np.ndarray:
    """The 8 x 8 cells of a tag36h11 marker (1 white, 0 black), rows from the top."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    image = cv2.aruco.generateImageMarker(dictionary, tag_id, CELLS, borderBits=1)
    return (image > 127).astype(np.uint8)


def texture(layout, texels: int) -> np.ndarray:
    """The pad as a grey image, texels x texels; every cell edge on a texel edge."""
    L = layout.pad_size
    texel = L / texels
    image = np.full((texels, texels), 255, np.uint8)
    for tag in layout.tags:
        if abs(math.remainder(tag.yaw, math.pi / 2)) > 1e-9:
            raise ValueError(f"tag {tag.id}: the texture draws yaw in multiples of pi/2 only")
        cell_px = tag.cell / texel
        if abs(cell_px - round(cell_px)) > 1e-6:
            raise ValueError(f"tag {tag.id}: cell {tag.cell} m is not a whole number of texels "
                             f"({texel} m); choose --texels accordingly")
        cell_px = int(round(cell_px))
        cells = np.rot90(marker_cells(tag.id), k=int(round(tag.yaw / (math.pi / 2))))
        block = np.kron(cells, np.ones((cell_px, cell_px), np.uint8)) * 255
        x0 = (tag.position[0] - tag.size / 2 + L / 2) / texel
        r0 = (L / 2 - tag.position[1] - tag.size / 2) / texel
        c0, r0 = int(round(x0)), int(round(r0))
        if abs(x0 - c0) > 1e-6 or min(c0, r0) < 0 or max(c0, r0) + block.shape[0] > texels:
            raise ValueError(f"tag {tag.id} is off the texel grid or off the pad")
        image[r0:r0 + block.shape[0], c0:c0 + block.shape[1]] = block
    return image


def write_mesh(out: Path, size: float, png_name: str):
    h = size / 2
    (out / "pad.mtl").write_text(
        "# Landing pad material (tools/make_landing_pad.py)\n"
        "newmtl pad\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
        f"map_Kd {png_name}\n")
    (out / "pad.obj").write_text(
        "# Landing pad: the top surface of frame A (z = 0), textured with pad.png\n"
        "# (tools/make_landing_pad.py). +x_A is the texture's right, +y_A its top.\n"
        "mtllib pad.mtl\n"
        f"v {-h} {-h} 0\nv {h} {-h} 0\nv {h} {h} 0\nv {-h} {h} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "usemtl pad\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")


def write_pdf(path: Path, layout):
    """Vector PDF at true scale: a page of exactly pad_size x pad_size."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    L = layout.pad_size
    inches = L / 0.0254
    fig = plt.figure(figsize=(inches, inches))
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-L / 2, L / 2)
    ax.set_ylim(-L / 2, L / 2)
    ax.set_aspect("equal")
    ax.axis("off")
    for tag in layout.tags:
        cells = np.rot90(marker_cells(tag.id), k=int(round(tag.yaw / (math.pi / 2))))
        c = tag.cell
        x0 = tag.position[0] - tag.size / 2
        y_top = tag.position[1] + tag.size / 2
        for row in range(CELLS):
            col = 0
            while col < CELLS:   # one rectangle per run of black cells
                if cells[row, col]:
                    col += 1
                    continue
                start = col
                while col < CELLS and not cells[row, col]:
                    col += 1
                ax.add_patch(Rectangle((x0 + start * c, y_top - (row + 1) * c),
                                       (col - start) * c, c, facecolor="black",
                                       edgecolor="none", linewidth=0))
    meta = {"Title": f"vioquad landing pad {L:.3f} m, {layout.family} ids {layout.ids}",
            "Subject": "print at 100 % (no scaling): the page is the pad"}
    fig.savefig(path, format="pdf", metadata=meta)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(MODELS_DIR / "landing_pad"))
    parser.add_argument("--size", type=float, default=1.0, help="pad edge, m")
    parser.add_argument("--texels", type=int, default=4000, help="texture width and height")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    layout = multiscale_layout(args.size)
    image = texture(layout, args.texels)
    cv2.imwrite(str(out / "pad.png"), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
    write_mesh(out, layout.pad_size, "pad.png")
    header = ("# Landing pad layout, written by tools/make_landing_pad.py (edit the design there\n"
              "# or in vioquad_drake/core/pad_layout.py). Read it with pad_layout.load_pad_layout.\n")
    (out / "pad_layout.yaml").write_text(
        header + yaml.safe_dump(layout_to_dict(layout), sort_keys=False, width=100,
                                default_flow_style=None))
    write_pdf(out / "pad.pdf", layout)
    print(f"wrote {out}/pad.png ({args.texels} px), pad.obj, pad.mtl, pad_layout.yaml, pad.pdf: "
          f"{len(layout.tags)} tags, sizes {sorted({round(t.size, 4) for t in layout.tags})} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
