"""The certified image rectangle against geometry. On certified plans whose rows bind, and on
random coefficient vectors drawn inside each segment's certified polytope, the pad centre and
the rim of the kept disc project inside the down image at dense times of every certified
segment, for the attitude from flatness (with the plan's own yaw) turned by up to the assumed
attitude error about many axes and the position off by up to the assumed error in each axis,
with the camera mount centred and offset forward. And the lemmas the rows rest on, each
checked numerically: the heading shift of a tilt, the rotation budget, the bound on |w|.

Nothing of the rows' algebra is reused for the checks: only their inputs (segments, budgets,
pad, yaw) and the camera's own intrinsics and mount."""

import dataclasses

import numpy as np
import pytest

from vioquad_drake.config.planner_config import flight_envelope
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel, down_camera_mount
from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.planning import pyramid_certificate as pc
from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.planning.min_snap import basis
from tests.planning.hit_and_run import inside_samples

PAD = np.array([4.0, 4.0, 0.0])
G = 9.81
MOUNTS = {"centred": (0.0, 0.0, -0.05), "offset": (0.108, 0.0, 0.0),
          "tilted": ((0.05, 0.0, -0.05), 0.12)}   # pitched 0.12 rad: the yaw goes into eps
# Starts whose rows bind (moving away from the pad, the pad near the image's corner, a yaw
# change) and one where they do not.
STARTS = {
    "away -x": (PAD + [-0.3, -0.3, 1.5], [-0.7, 0.0, 0.0], 0.3),
    "away +y high": (PAD + [0.5, 0.0, 2.5], [0.0, 1.0, 0.0], 0.3),
    "corner, turning": (PAD + [0.6, -0.45, 1.5], [0.3, -0.2, 0.0], 1.0),
    "hover": (PAD + [0.3, 0.2, 1.5], [0.0, 0.0, 0.0], 0.3),
}


def rotation(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def perturbations(margin, error, radius, rng):
    """Attitude errors (rotations by `margin` about the world axes and random ones), position
    errors (the corners of the box), and points of the kept disc (centre and rim)."""
    axes = list(np.eye(3)) + list(-np.eye(3)) + list(rng.normal(size=(10, 3)))
    rotations = [np.eye(3)] + [rotation(a, margin) for a in axes]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)]) * error
    rim = [np.zeros(3)] + [radius * np.array([np.cos(a), np.sin(a), 0.0])
                           for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    return rotations, corners, np.array(rim)


def image_excess(cam, pos, R_WB, pads, perturb):
    """Largest normalised-coordinate excess outside the image of the disc points under every
    perturbation, at each sample (pos (N, 3), R_WB (N, 3, 3), pads (N, 3)); > 0 outside."""
    rotations, corners, rim = perturb
    w, h = cam.intrinsics.width, cam.intrinsics.height
    fx, fy, cx, cy = cam.intrinsics.fx, cam.intrinsics.fy, cam.intrinsics.cx, cam.intrinsics.cy
    worst = np.full(len(pos), -np.inf)
    for Rerr in rotations:
        R = Rerr[None] @ R_WB                                       # (N, 3, 3)
        R_WC = R @ cam.R_BC
        for e in corners:
            c = pos + e + np.einsum("nij,j->ni", R, cam.p_BC)     # camera positions
            pts = pads[:, None, :] + rim[None]                     # (N, 9, 3)
            p_C = np.einsum("nji,nkj->nki", R_WC, pts - c[:, None, :])
            with np.errstate(divide="ignore", invalid="ignore"):
                u = fx * p_C[..., 0] / p_C[..., 2] + cx
                v = fy * p_C[..., 1] / p_C[..., 2] + cy
                out = np.maximum.reduce([(-0.5 - u) / fx, (u - (w - 0.5)) / fx,
                                         (-0.5 - v) / fy, (v - (h - 0.5)) / fy])
            out = np.where(p_C[..., 2] > 0, out, np.inf).max(axis=1)
            worst = np.maximum(worst, out)
    return worst


def segment_states(cert, yaw_pp, C_seg, k, times_per_segment=150):
    L = cert.layout
    T, ts = L.durations[k], L.breaks[k]
    s = np.linspace(0.0, 1.0, times_per_segment)
    n = C_seg.shape[1] - 1
    pos = basis(n, 0, s) @ C_seg.T
    acc = basis(n, 2, s) @ C_seg.T / T ** 2 + [0.0, 0.0, G]
    z_b = acc / np.linalg.norm(acc, axis=1, keepdims=True)
    t = ts + s * T
    yaw = np.array([float(yaw_pp.value(ti)[0, 0]) for ti in t])
    R = attitude_from_thrust(z_b, yaw)[0]
    pads = PAD + np.outer(t - cert.t0, cert.pad_velocity)
    return pos, R, pads


@pytest.fixture(scope="module")
def scenario():
    return Scenario()


def camera_for(scenario, mount):
    from pydrake.math import RigidTransform, RotationMatrix
    base = CameraModel.from_camera_config(scenario.sensors.down_camera)
    spec = MOUNTS[mount]
    if len(spec) == 2:
        X = down_camera_mount(spec[0])
        X = RigidTransform(RotationMatrix.MakeYRotation(spec[1]) @ X.rotation(), X.translation())
        return CameraModel(base.intrinsics, X)
    return CameraModel(base.intrinsics, down_camera_mount(spec))


@pytest.fixture(scope="module")
def plans(scenario):
    out = {}
    envelope = flight_envelope(scenario.controller.pampc, 18.67)
    config = dataclasses.replace(scenario.planner, fov_method="certified_image")
    for mount in MOUNTS:
        cam = camera_for(scenario, mount)
        for name, (r0, v0, yaw0) in STARTS.items():
            out[mount, name] = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, 1.2,
                                            np.zeros(3), config, cam, 0.1,
                                            envelope=envelope)
    return out


@pytest.mark.parametrize("mount", list(MOUNTS))
@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_certified_plans_keep_the_disc_in_the_image_under_the_assumed_errors(scenario, plans,
                                                                             mount):
    cam = camera_for(scenario, mount)
    rng = np.random.default_rng(3)
    bound = 0
    for name in STARTS:
        p = plans[mount, name]
        assert p.success and p.method == "certified_image", (name, p.message)
        cert = p.certificate
        g = cert.geometry
        bound += "every row holds by" in p.message
        assert cert.layout.breaks[len(cert.segments)] == pytest.approx(p.certified_until)
        perturb = perturbations(g.attitude_margin, g.error, g.keep_radius, rng)
        for k in cert.segments:
            pos, R, pads = segment_states(cert, p.reference.yaw, cert.C[:, k, :], k)
            assert np.max(image_excess(cam, pos, R, pads, perturb)) <= 0.0, (name, k)
        # Without the errors the margin is real: the nominal plan is strictly inside.
        pos, R, pads = segment_states(cert, p.reference.yaw, cert.C[:, 0, :], 0)
        nominal = perturbations(0.0, 0.0, 0.0, rng)
        assert np.max(image_excess(cam, pos, R, pads, nominal)) < -0.02
    assert bound >= 2          # rows bind on the moving-away starts (the QP was needed)


@pytest.mark.parametrize("mount", list(MOUNTS))
@pytest.mark.slow
def test_random_coefficients_inside_the_polytope_keep_the_disc_in_the_image(scenario, plans,
                                                                            mount):
    """Any coefficient vector satisfying a segment's rows keeps the disc in the image under the
    errors: the rows are sufficient, not merely met by the optimiser's plan."""
    cam = camera_for(scenario, mount)
    rng = np.random.default_rng(15)
    checked = 0
    for name in ("away -x", "corner, turning"):
        p = plans[mount, name]
        cert = p.certificate
        L = cert.layout
        pads = PAD + np.outer(L.breaks[:-1] - cert.t0, cert.pad_velocity)
        perturb = perturbations(cert.geometry.attitude_margin, cert.geometry.error,
                                cert.geometry.keep_radius, rng)
        for k in (cert.segments[0], cert.segments[len(cert.segments) // 2], cert.segments[-1]):
            rows = cert.rows(pads, (k,))
            A, b = rows.rows.coef.reshape(len(rows.rows.ub), -1), rows.rows.ub
            c0 = cert.C[:, k, :].reshape(-1)
            assert np.all(A @ c0 <= b + 1e-9)
            for c in inside_samples(A, b, c0, rng, 4):
                assert np.all(A @ c <= b + 1e-9)
                pos, R, pads_k = segment_states(cert, p.reference.yaw, c.reshape(3, -1), k, 80)
                assert np.max(image_excess(cam, pos, R, pads_k, perturb)) <= 0.0, (name, k)
                checked += 1
    assert checked >= 20


def angle_between(R1, R2):
    return float(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1, 1)))


def flatness_attitude(z, psi):
    return attitude_from_thrust(np.asarray(z, dtype=float)[None] / np.linalg.norm(z),
                                np.array([psi]))[0][0]


def test_rotation_budget_bounds_the_camera_against_a_tilted_reference():
    """The flatness attitude with its thrust direction within beta of z_ref (tilt tau_ref) and
    its yaw within delta of psi_ref is within delta / cos(tau_ref) + beta / cos(tau_ref + beta)
    of R(z_ref, psi_ref) (the angle of R_ref' R_WB); the thrust direction alone turns the body
    by at least beta, so the bound is not loose by more than its 1 / cos factors."""
    rng = np.random.default_rng(4)
    geom = pc.PyramidGeometry(np.eye(3), np.zeros(3), 1.0, 0.75, 0.0, 0.0, 0.0)
    for tau_ref, beta, delta in ((0.0, 0.1, 0.0), (0.0, 0.3, 0.1), (0.3, 0.2, 0.0),
                                 (0.5, 0.3, 0.25), (0.7, 0.15, 0.4)):
        budget = float(geom.rotation_budget(beta, delta, tau_ref))
        tilt_only = float(geom.rotation_budget(beta, 0.0, tau_ref))
        worst = 0.0
        for _ in range(600):
            az = rng.uniform(-np.pi, np.pi)
            z_ref = np.array([np.sin(tau_ref) * np.cos(az), np.sin(tau_ref) * np.sin(az),
                              np.cos(tau_ref)])
            d = rng.normal(size=3)
            d -= (d @ z_ref) * z_ref
            d /= np.linalg.norm(d)
            angle = rng.uniform(0.0, beta) if rng.uniform() < 0.5 else beta
            z_b = np.cos(angle) * z_ref + np.sin(angle) * d
            psi_ref = rng.uniform(-np.pi, np.pi)
            psi = psi_ref + rng.uniform(-delta, delta)
            R_ref = pc.reference_attitude(z_ref, psi_ref)
            assert angle_between(R_ref, flatness_attitude(z_b, psi)) <= budget + 1e-12
            worst = max(worst, angle_between(R_ref, flatness_attitude(z_b, psi_ref)))
        assert beta - 1e-9 <= worst <= tilt_only + 1e-12


def test_the_tilt_rows_keep_the_thrust_in_the_cone_around_the_reference():
    """(T) and (F) rows of a piece with a tilted z_ref, evaluated on constant accelerations:
    a thrust meeting them is within beta of z_ref and inside the thrust bounds; most thrusts
    outside the cone break one."""
    from vioquad_drake.planning import fov_certificate as fc
    from vioquad_drake.planning.min_snap import PiecewiseLayout
    rng = np.random.default_rng(6)
    layout = PiecewiseLayout(np.array([0.0, 1.0]), 7)
    geom = pc.PyramidGeometry(np.eye(3), np.zeros(3), 1.0, 0.75, 0.0, 0.0, 0.0)
    yaw = np.zeros((1, 1, 8))
    z_ref = np.array([np.sin(0.4), 0.0, np.cos(0.4)])
    beta, thrust = 0.2, (5.0, 18.0)
    rows = pc.pyramid_rows(layout, (0,), [np.array([beta])], yaw, geom, np.zeros((1, 3)),
                           np.zeros(3), thrust, G, K=8, pieces=1, z_ref=[z_ref[None]])
    tilt_rows = np.isin(rows.family, [fc.TILT, fc.THRUST])
    inside = outside = 0
    for _ in range(2000):
        A = 12.0 * (z_ref + rng.normal(size=3) * 0.25)
        C = np.zeros((3, 1, 8))
        C[:, 0, 2] = (A - [0.0, 0.0, G]) / 2.0   # a constant acceleration: the s^2 coefficient
        ok = np.all(rows.residual(C)[tilt_rows] <= 1e-12)
        angle = np.arccos(np.clip(A @ z_ref / np.linalg.norm(A), -1, 1))
        if ok:
            inside += 1
            assert angle <= beta + 1e-12
            assert thrust[0] - 1e-9 <= np.linalg.norm(A) <= thrust[1] + 1e-9
        elif angle > beta:
            outside += 1
    assert inside >= 100 and outside >= 100


def test_the_turned_region_stays_in_the_image_under_turns_about_the_optical_axis():
    """Points meeting the spin rows (eps = 0, no margins), turned about the optical axis by
    up to spin, stay in the image box; with spin = 0 the rows are the box itself."""
    rng = np.random.default_rng(8)
    geom = pc.PyramidGeometry(np.eye(3), np.zeros(3), 1.0094, 0.757, 0.0, 0.0, 0.0)
    U, V = geom.half_width, geom.half_height
    for spin in (0.0, 0.1, 0.4):
        L, margin, o, q, _ = geom.face_rows(0.0, 0.0, spin=spin)
        kept = 0
        for _ in range(3000):
            w = np.array([rng.uniform(-U, U), rng.uniform(-V, V), 1.0]) * rng.uniform(0.2, 3)
            if np.any(L @ w < margin):
                continue
            kept += 1
            for g in np.linspace(-spin, spin, 9):
                c, s_ = np.cos(g), np.sin(g)
                a, b = c * w[0] - s_ * w[1], s_ * w[0] + c * w[1]
                assert abs(a) <= U * w[2] + 1e-12 and abs(b) <= V * w[2] + 1e-12
        assert kept > (2900 if spin == 0 else 300)


def test_the_length_of_a_ray_in_the_image_box_is_below_its_linear_bound():
    """|w| <= d + A |a| + B |b| for (a/d, b/d) in [-U, U] x [-V, V], equal at the corners."""
    geom = pc.PyramidGeometry(np.eye(3), np.zeros(3), 1.0094, 0.757, 0.05, 0.03, 0.015)
    A, B = geom.slopes()
    rng = np.random.default_rng(5)
    U, V = geom.half_width, geom.half_height
    x, y, d = rng.uniform(-U, U, 5000), rng.uniform(-V, V, 5000), rng.uniform(0.1, 3, 5000)
    w = np.stack([x * d, y * d, d], axis=1)
    assert np.all(np.linalg.norm(w, axis=1) <= d + A * abs(w[:, 0]) + B * abs(w[:, 1]) + 1e-12)
    for cx, cy in ((U, V), (U, 0.0), (0.0, V)):
        assert np.hypot(np.hypot(cx, cy), 1.0) == pytest.approx(1 + A * cx + B * cy, abs=1e-12) \
            or (cx and cy)
    assert np.hypot(np.hypot(U, V), 1.0) <= 1 + A * U + B * V + 1e-12


def test_offset_mount_certifies_up_to_the_switch(scenario, plans):
    """The camera 0.108 m forward: the end pose (level over the pad at the end height) is
    below the switch height, so the certified interval ends at the last interior break; the
    centred mount's switch height is given for the docs' table."""
    p = plans["offset", "hover"]
    cert = p.certificate
    end_height = 0.1 + scenario.planner.end_height_margin
    h_offset = pc.switch_height(cert.geometry, 0.04)
    assert h_offset > end_height
    assert p.certified_until == pytest.approx(cert.layout.breaks[-2])
    assert "t_switch" in p.message
    h_centred = pc.switch_height(plans["centred", "hover"].certificate.geometry, 0.04)
    assert h_centred < h_offset


def test_an_infeasible_refusal_names_the_families_of_its_farkas_certificate(scenario):
    """A start 2.85 m up with the pad 33 deg off the axis, near the image's edge: the image
    rows cannot hold together. The refusal says so from the exact solver's Farkas certificate
    (no extra solve), naming the families whose rows it combines, and a refusal is never a
    plan."""
    envelope = flight_envelope(scenario.controller.pampc, 18.67)
    config = dataclasses.replace(scenario.planner, fov_method="certified_image")
    cam = camera_for(scenario, "centred")
    r0 = np.array([5.79417849, 3.49842493, 2.85102086])
    v0 = np.array([-0.17716416, 0.19394269, 0.00329623])
    p = plan_landing(0.0, r0, v0, np.zeros(3), 2.527263167878549, PAD, 5.341522505712471,
                     np.zeros(3), config, cam, 0.1, envelope=envelope, heading_symmetry=1)
    assert not p.success and p.reference is None
    assert "QP infeasible" in p.message and "infeasible together, the " in p.message, p.message
    named = p.message.split("infeasible together, the ")[1].split(" rows")[0].split(" and ")
    assert set(named) <= {"line of sight", "tilt", "thrust", "depth", "climb"}
    assert "line of sight" in named
    assert p.refused_family == "line of sight"


@pytest.mark.parametrize("max_climb", [2.5, 1.5])
def test_the_climb_rows_bound_the_flown_height_of_image_plans(scenario, max_climb):
    """Grid starts whose image plan, from the sampled plan's references, climbed 9.4 m and
    4.9 m and was refused for it after the solve: with planner.max_climb as rows they get a
    plan whose height, sampled at 20 kHz, stays below the higher of the start and the end
    plus max_climb. Too small a limit is a refusal whose infeasibility certificate names the
    climb rows, never a plan that climbs."""
    from vioquad_drake.bench.planner import grid_starts
    from vioquad_drake.config.planner_config import camera_half_angles
    cam = camera_for(scenario, "centred")
    starts = grid_starts(500, 15, camera_half_angles(cam.intrinsics))   # the bench's grid
    env = flight_envelope(scenario.controller.pampc, 18.67)
    end = 0.1 + scenario.planner.end_height_margin
    for i in (197, 170):
        r0, v0, yaw0, pad_yaw = starts[i]
        config = dataclasses.replace(scenario.planner, fov_method="certified_image",
                                     max_climb=max_climb)
        p = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), config,
                         cam, 0.1, envelope=env, heading_symmetry=1)
        assert p.success, p.message
        ref = p.reference
        x, _ = ref.sample_many(np.linspace(ref.t0, ref.t0 + ref.duration, 20001))
        assert np.max(x[:, 2]) <= max(r0[2], PAD[2] + end) + max_climb + 1e-6
        low = dataclasses.replace(config, max_climb=1.0)
        q = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), low, cam,
                         0.1, envelope=env, heading_symmetry=1)
        assert not q.success and q.reference is None, q.message
        assert "infeasible together, the climb and" in q.message, q.message
