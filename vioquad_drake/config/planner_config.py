"""The `planner` section of the scenario (FovMinSnapPlanner), the field-of-view half-angles the
planner may use (from the down camera's intrinsics) and the flight envelope it shares with the
controller (a section of its own: scenario.py stays short)."""

import dataclasses
import math

from vioquad_drake.config.loader import field


@dataclasses.dataclass
class PlannerConfig:
    order: int = field(7, min=5, max=12, doc="polynomial order n of each segment")
    segments: int = field(8, min=1, max=40, doc="segments m of a landing plan")
    fov: bool = field(True, doc="FOV constraints in the landing plan")
    fov_method: str = field("certified", choices=("certified", "certified_image", "sampled",
                                                  "thesis"),
                            doc="certified: Bernstein rows, the pad centre in the image's "
                                "inscribed cone for every t of the certified interval; "
                                "certified_image: the same for the image rectangle at the "
                                "planned yaw (opt-in); sampled: cones at sample times; thesis: "
                                "(4.15)-(4.16) at the knots")
    alpha_x: float = field(0.0, min=0.0, max=1.5,
                           doc="FOV half-angle across the image height, rad; 0: the down "
                               "camera's own less fov_margin (an explicit value may not be wider)")
    alpha_y: float = field(0.0, min=0.0, max=1.5,
                           doc="FOV half-angle across the image width, rad; 0: from the camera")
    fov_margin: float = field(0.05, min=0.0, max=0.5,
                              doc="rad held back from the camera's half-angles (attitude tracking)")
    fov_position_margin: float = field(0.03, min=0.0, max=1.0,
                                       doc="certified: assumed tracking + pad-estimate error of "
                                           "the body relative to the pad, per axis, m")
    fov_keep_radius: float = field(0.015, min=0.0, max=1.0,
                                   doc="certified: radius around the pad centre kept in view (the "
                                       "circumradius of the central tag), m")
    fov_normals: int = field(8, choices=(4, 8, 16),
                             doc="certified: world-fixed horizontal normals K (4: the 1-norm)")
    fov_subdivisions: int = field(2, min=1, max=8,
                                  doc="certified: de Casteljau pieces per segment")
    qp_solver: str = field("nnls", choices=("nnls", "osqp"),
                           doc="the landing QP's solver: nnls, exact (Lawson-Hanson least "
                               "distance); osqp, Drake's OSQP (ADMM, eps 2e-3)")
    fov_samples: int = field(40, min=4, max=400, doc="sampled: FOV sample times per plan")
    fov_calibrate: bool = field(True, doc="sampled: per-sample budgets from the exact "
                                "projection of the previous iterate (false: the strict 1-norm "
                                "cone at min alpha)")
    s_base: float = field(0.43, min=0.01, doc="time allocation s_avg = s_base exp(-mu v_z), m/s")
    mu: float = field(0.45, doc="time allocation: the vertical speed's weight, s/m")
    t_min: float = field(1.0, min=0.1, doc="shortest landing plan, s")
    v_max: float = field(1.5, min=0.1, doc="a plan lasts at least lateral distance / v_max, m/s")
    a_max: float = field(3.0, min=0.1, doc="and at least |v_xy| / a_max, m/s^2")
    v_land: float = field(0.3, min=0.05, max=2.0, doc="descent speed at and after the end, m/s")
    end_height_margin: float = field(0.05, min=0.0, max=1.0,
                                     doc="plan ends h_r + this above the pad, m")
    max_climb: float = field(2.5, min=0.0, doc="a landing plan climbs at most this above the "
                             "higher of its start and end (certified: rows of its QP; other "
                             "methods refuse a higher plan and the mission recentres), m")
    regen_fraction: float = field(0.6, min=0.1, max=1.0,
                                  doc="replan after this fraction of the plan's duration")
    regen_min_tdur: float = field(0.6, min=0.0,
                                  doc="replan only while the thesis's t_dur exceeds this, and "
                                  "with less of the plan left only after coming down 5 cm, s")


@dataclasses.dataclass(frozen=True)
class FlightEnvelope:
    """(4.21): the bounds a plan must keep for the controller to track it. One set, read by the
    planner and the controller alike (`flight_envelope`)."""
    tau_min: float          # mass-normalised thrust, m/s^2
    tau_max: float
    omega_xy_max: float     # |roll|, |pitch rate|, rad/s
    omega_z_max: float      # |yaw rate|, rad/s


def flight_envelope(pampc, tau_max: float) -> FlightEnvelope:
    """The envelope of the controller section `controller.pampc` and the vehicle's tau_max:
    the bounds PAMPC imposes on its inputs."""
    return FlightEnvelope(tau_min=float(pampc.tau_min), tau_max=float(tau_max),
                          omega_xy_max=float(pampc.omega_xy_max),
                          omega_z_max=float(pampc.omega_z_max))


def camera_half_angles(intrinsics) -> tuple:
    """The camera's own half-angles (across the height, across the width), rad: from the
    optical axis to the nearest image border (the principal point need not be centred). A
    pinhole: the down camera has no distortion model (a camera with one would take the border
    rays through it)."""
    w, h = intrinsics.width, intrinsics.height
    across_w = min(intrinsics.cx + 0.5, w - 0.5 - intrinsics.cx) / intrinsics.fx
    across_h = min(intrinsics.cy + 0.5, h - 0.5 - intrinsics.cy) / intrinsics.fy
    return math.atan(across_h), math.atan(across_w)


def planner_half_angles(planner: PlannerConfig, intrinsics) -> tuple:
    """(alpha_x, alpha_y) the planner uses: the camera's own less `fov_margin`, or the explicit
    values when they are no wider. ValueError naming both otherwise."""
    cam = camera_half_angles(intrinsics)
    out = []
    for key, explicit, own in (("alpha_x", planner.alpha_x, cam[0]),
                               ("alpha_y", planner.alpha_y, cam[1])):
        allowed = own - planner.fov_margin
        if allowed <= 0.02:
            raise ValueError(f"key 'planner.fov_margin': {planner.fov_margin} rad leaves no field "
                             f"of view ({key} of the down camera is {own:.4f} rad)")
        if explicit > 0 and explicit > allowed + 1e-9:
            raise ValueError(f"key 'planner.{key}': {explicit} rad is wider than the down "
                             f"camera's {own:.4f} rad less planner.fov_margin {planner.fov_margin}"
                             f" (at most {allowed:.4f})")
        out.append(float(explicit) if explicit > 0 else float(allowed))
    return tuple(out)
