"""The figures of the thesis's experiment (chapter 5): the true pad centre's path on the down
camera's image plane inside the image border (Figure 5.4) and its pixel distance to the
principal point over time (Figure 5.5), over the landing phase (first landing plan to cut-off).

The track is the true geometry (metrics.pad_image_track: the true pad centre projected with
the true camera pose at the down camera's frame times), not the detections, so a run where the
pad leaves the image still has a track there. One run's figures are written by `vioquad sim`
(out/image_plane.png, out/pixel_distance.png); `vioquad compare` draws several runs in one.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vioquad_drake.outputs.metrics import (landing_window, lands_on_pad,  # noqa: E402
                                           pad_image_track)

IMAGE_PLANE_PNG = "image_plane.png"
PIXEL_DISTANCE_PNG = "pixel_distance.png"


@dataclasses.dataclass
class ImageTrack:
    """The pad centre in the down image at the camera frames of the landing phase."""
    t: np.ndarray          # (n,) absolute time, s
    uv: np.ndarray         # (n, 2) pixels (NaN where the pad is behind the camera)
    depth: np.ndarray      # (n,) along the optical axis, m
    in_view: np.ndarray    # (n,) inside the image border and in front of the camera
    dist: np.ndarray       # (n,) pixel distance to the principal point (NaN behind)
    t0: float              # start of the landing phase (the first landing plan), s
    t1: float              # its end (cut-off, abort or end of the log), s

    @property
    def t_rel(self) -> np.ndarray:
        return self.t - self.t0


def landing_image_track(arrays: dict, camera_model) -> ImageTrack | None:
    """The landing phase's track from a run's arrays, or None without a landing phase."""
    t_state, _ = arrays["true_state"]
    sim_time = float(t_state[-1]) if len(t_state) else 0.0
    t0, t1 = landing_window(arrays, sim_time)
    track = pad_image_track(arrays, camera_model, t0, t1)
    if track is None:
        return None
    t, uv, depth = track
    dist = np.where(depth > 0, camera_model.pixel_distance_to_principal_point(uv), np.nan)
    return ImageTrack(t=t, uv=uv, depth=depth, in_view=camera_model.in_image(uv, depth),
                      dist=dist, t0=float(t0), t1=float(t1))


def fov_box_px(intrinsics, alpha_x: float, alpha_y: float):
    """The planner's FOV half-angles as a pixel box (u_min, u_max, v_min, v_max): alpha_y
    spans the image width, alpha_x its height."""
    du = intrinsics.fx * np.tan(alpha_y)
    dv = intrinsics.fy * np.tan(alpha_x)
    return (intrinsics.cx - du, intrinsics.cx + du, intrinsics.cy - dv, intrinsics.cy + dv)


def _colours(n):
    return [plt.get_cmap("tab10")(i % 10) for i in range(n)]


# Runs whose tracks coincide (e.g. FOV constraints that never bind) stay visible apart.
_STYLES = ("-", "--", ":", "-.")


def plot_image_plane(tracks, intrinsics, path, fov_box=None, title: str = ""):
    """Figure 5.4: each (label, ImageTrack) as a path on the image plane, image up on top."""
    w, h = intrinsics.width, intrinsics.height
    fig, ax = plt.subplots(figsize=(10.0, 5.8))
    ax.add_patch(plt.Rectangle((-0.5, -0.5), w, h, fill=False, lw=2.0, ec="k",
                               label=f"image border ({w}x{h})"))
    if fov_box is not None:
        u0, u1, v0, v1 = fov_box
        ax.add_patch(plt.Rectangle((u0, v0), u1 - u0, v1 - v0, fill=False, lw=1.0, ls="--",
                                   ec="0.4", label="planner FOV half-angles"))
    ax.plot(intrinsics.cx, intrinsics.cy, "k+", ms=14, mew=1.5, label="principal point")
    lo = np.array([-0.5, -0.5])
    hi = np.array([w - 0.5, h - 0.5])
    for i, ((label, tr), colour) in enumerate(zip(tracks, _colours(len(tracks)))):
        uv = tr.uv
        ax.plot(uv[:, 0], uv[:, 1], _STYLES[i % 4], color=colour, lw=2.2 - 0.4 * (i % 4),
                label=f"{label} ({100 * np.mean(tr.in_view):.0f} % in view)")
        finite = np.flatnonzero(np.all(np.isfinite(uv), axis=1))
        if len(finite):
            ax.plot(*uv[finite[0]], "o", color=colour, ms=6, mfc="none")
            ax.plot(*uv[finite[-1]], "s", color=colour, ms=6)
            lo = np.minimum(lo, np.nanmin(uv[finite], axis=0))
            hi = np.maximum(hi, np.nanmax(uv[finite], axis=0))
        out = ~tr.in_view & np.all(np.isfinite(uv), axis=1)
        if np.any(out):
            ax.plot(uv[out, 0], uv[out, 1], "x", color=colour, ms=4)
    pad = 0.05 * max(w, h)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(hi[1] + pad, lo[1] - pad)        # image v grows downwards
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(title or "Pad centre on the image plane (o start, square end, x out of view)",
                 fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")   # the legend sits outside the axes
    plt.close(fig)


def plot_pixel_distance(tracks, intrinsics, path, title: str = ""):
    """Figure 5.5: distance to the principal point against time since the first landing plan."""
    fig, ax = plt.subplots(figsize=(8.0, 4.5))
    half = min(intrinsics.width, intrinsics.height) / 2.0
    ax.axhline(half, color="0.5", ls=":", lw=1.0,
               label=f"nearest image edge ({half:.0f} px)")
    ax.axhline(np.hypot(intrinsics.width, intrinsics.height) / 2.0, color="0.5", ls="--",
               lw=1.0, label="image corner")
    for i, ((label, tr), colour) in enumerate(zip(tracks, _colours(len(tracks)))):
        ax.plot(tr.t_rel, tr.dist, _STYLES[i % 4], color=colour, lw=2.2 - 0.4 * (i % 4),
                label=f"{label} (max {np.nanmax(tr.dist):.0f} px)"
                if np.any(np.isfinite(tr.dist)) else label)
        out = ~tr.in_view & np.isfinite(tr.dist)
        if np.any(out):
            ax.plot(tr.t_rel[out], tr.dist[out], "x", color=colour, ms=4)
    ax.set_xlabel("t since the first landing plan (s)")
    ax.set_ylabel("distance to principal point (px)")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title or "Pad centre to principal point (smaller is better; x out of view)",
                 fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")   # the legend sits outside the axes
    plt.close(fig)


def scenario_fov_box(scenario, intrinsics):
    """The planner's FOV box when it planned the landing (not a scripted mission's)."""
    planner = scenario.planner
    if not planner.fov or scenario.mission.kind != "search_and_land":
        return None
    from vioquad_drake.config.planner_config import planner_half_angles
    return fov_box_px(intrinsics, *planner_half_angles(planner, intrinsics))


def write_figures(arrays: dict, camera_model, scenario, out: Path) -> list:
    """image_plane.png and pixel_distance.png for a run that landed (or tried to) on the pad;
    returns the paths written (none without a landing phase)."""
    if camera_model is None or not lands_on_pad(scenario) or "true_state_at_frames" not in arrays:
        return []
    track = landing_image_track(arrays, camera_model)
    if track is None:
        return []
    out = Path(out)
    tracks = [(scenario.name, track)]
    plot_image_plane(tracks, camera_model.intrinsics, out / IMAGE_PLANE_PNG,
                     fov_box=scenario_fov_box(scenario, camera_model.intrinsics))
    plot_pixel_distance(tracks, camera_model.intrinsics, out / PIXEL_DISTANCE_PNG)
    return [out / IMAGE_PLANE_PNG, out / PIXEL_DISTANCE_PNG]


# ---- a run directory read back --------------------------------------------------------------

def load_log(path) -> dict:
    """log.npz (flight_log.FlightLog.save_npz) back into name -> (times, data)."""
    with np.load(path) as z:
        names = [k for k in z.files if f"{k}_t" in z.files]
        return {k: (z[f"{k}_t"], z[k]) for k in names}


@dataclasses.dataclass
class RunDir:
    path: Path
    arrays: dict
    summary: dict
    scenario: object
    camera: object


def load_run(run_dir) -> RunDir:
    """A `vioquad sim` output directory: log.npz, summary.json and scenario.yaml."""
    from vioquad_drake.config.loader import ScenarioError
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.camera_model import CameraModel
    run_dir = Path(run_dir)
    for name in ("log.npz", "summary.json", "scenario.yaml"):
        if not (run_dir / name).is_file():
            raise ScenarioError(f"{run_dir}: not a run directory (no {name}; "
                                "`vioquad sim --out DIR` writes one)")
    scenario = load_scenario(run_dir / "scenario.yaml")
    return RunDir(path=run_dir, arrays=load_log(run_dir / "log.npz"),
                  summary=json.loads((run_dir / "summary.json").read_text()),
                  scenario=scenario,
                  camera=CameraModel.from_camera_config(scenario.sensors.down_camera))
