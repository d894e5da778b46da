"""The certified FOV method against geometry: on certified plans whose rows bind, and on random
coefficient vectors drawn inside the certified polytope of each segment, the angle between the
down camera's optical axis and the line of sight to the pad centre (and to the rim of the kept
disc) never exceeds the planner's half-angle. The angle is maximised over each segment by a
bounded scalar search from many starting brackets, with the attitude from flatness (any yaw:
the certificate is yaw-independent) and the camera mount, centred or offset forward.

Nothing of the certificate's algebra is reused for the check: only its inputs (segment,
budgets, pad) and the camera model's own transforms."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from vioquad_drake.config.planner_config import flight_envelope, planner_half_angles
from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel, down_camera_mount
from vioquad_drake.core.flatness import attitude_from_thrust
from vioquad_drake.planning import fov_certificate as fc
from vioquad_drake.planning.landing_planner import plan_landing
from vioquad_drake.planning.min_snap import basis
from tests.planning.hit_and_run import inside_samples

PAD = np.array([4.0, 4.0, 0.0])
G = 9.81
MOUNTS = {"centred": (0.0, 0.0, -0.05), "offset": (0.108, 0.0, 0.0)}
# Starts whose certified rows bind (moving away from the pad) and one where they do not.
STARTS = {
    "away -x": (PAD + [-0.3, -0.3, 1.5], [-1.0, 0.0, 0.0]),
    "away +y high": (PAD + [0.5, 0.0, 2.5], [0.0, 1.0, 0.0]),
    "away diagonal": (PAD + [0.4, -0.3, 2.0], [0.6, -0.6, 0.0]),
    "hover": (PAD + [0.3, 0.2, 1.5], [0.0, 0.0, 0.0]),
}


@pytest.fixture(scope="module")
def scenario():
    return Scenario()


def camera_for(scenario, mount):
    base = CameraModel.from_camera_config(scenario.sensors.down_camera)
    return CameraModel(base.intrinsics, down_camera_mount(MOUNTS[mount]))


def envelope(scenario):
    return flight_envelope(scenario.controller.pampc, 18.67)


@pytest.fixture(scope="module")
def plans(scenario):
    out = {}
    for mount in MOUNTS:
        cam = camera_for(scenario, mount)
        for name, (r0, v0) in STARTS.items():
            out[mount, name] = plan_landing(0.0, r0, v0, np.zeros(3), 0.3, PAD, 1.2, np.zeros(3),
                                            scenario.planner, cam, 0.1,
                                            envelope=envelope(scenario))
    return out


def sight_excess(cam, alpha, C_seg, T, t_start, s, pad0, pad_v, t0, yaw, radius):
    """Largest angle from the optical axis to the pad centre and 8 points of the kept disc's
    rim, minus alpha, at local time s of a segment with coefficients C_seg (3, n+1)."""
    n = C_seg.shape[1] - 1
    pos = basis(n, 0, [s])[0] @ C_seg.T
    acc = basis(n, 2, [s])[0] @ C_seg.T / T ** 2
    thrust = acc + [0.0, 0.0, G]
    z_b = thrust / np.linalg.norm(thrust)
    R = attitude_from_thrust(z_b[None], np.array([yaw]))[0][0]
    pad = pad0 + pad_v * (t_start + s * T - t0)
    ring = [pad] + [pad + radius * np.array([np.cos(a), np.sin(a), 0.0])
                    for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    p_C = cam.points_in_camera(np.array(ring), pos, R)
    if np.any(p_C[:, 2] <= 0):
        return np.pi
    return float(np.max(np.arctan2(np.hypot(p_C[:, 0], p_C[:, 1]), p_C[:, 2])) - alpha)


def worst_excess(cam, alpha, C_seg, T, t_start, pad0, pad_v, t0, yaw, radius, brackets=6):
    """max over s in [0, 1] of `sight_excess`: bounded scalar searches in `brackets` pieces."""
    best = -np.inf
    edges = np.linspace(0.0, 1.0, brackets + 1)
    for a, b in zip(edges[:-1], edges[1:]):
        res = minimize_scalar(lambda s: -sight_excess(cam, alpha, C_seg, T, t_start, s, pad0,
                                                      pad_v, t0, yaw, radius),
                              bounds=(a, b), method="bounded", options={"xatol": 1e-6})
        best = max(best, -res.fun, sight_excess(cam, alpha, C_seg, T, t_start, a, pad0, pad_v,
                                                t0, yaw, radius))
    return best


def segment_rows(cert, k):
    """The certificate's rows of segment k alone, as A c <= b over its (3 (n+1)) coefficients."""
    L = cert.layout
    pads = PAD + np.outer(L.breaks[:-1] - cert.t0, cert.pad_velocity)
    rows = fc.certificate_rows(L, [k], cert.beta, cert.gamma, cert.geometry, pads,
                               cert.pad_velocity, cert.thrust, cert.gravity, K=cert.K,
                               pieces=cert.pieces)
    return rows.rows.coef.reshape(len(rows.rows.ub), -1), rows.rows.ub


@pytest.mark.parametrize("mount", list(MOUNTS))
@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_certified_plans_keep_the_pad_and_its_disc_in_the_cone(scenario, plans, mount):
    cam = camera_for(scenario, mount)
    alpha = min(planner_half_angles(scenario.planner, cam.intrinsics))
    bound = 0
    for name in STARTS:
        p = plans[mount, name]
        assert p.success and p.method == "certified", (name, p.message)
        cert = p.certificate
        bound += "every row holds by" in p.message
        assert cert.layout.breaks[len(cert.segments)] == pytest.approx(p.certified_until)
        yaw_pp = p.reference.yaw
        for k in cert.segments:
            L = cert.layout
            T, ts = L.durations[k], L.breaks[k]
            yaw = float(yaw_pp.value(ts + 0.5 * T)[0, 0])
            e = worst_excess(cam, alpha, cert.C[:, k, :], T, ts, PAD, cert.pad_velocity,
                             cert.t0, yaw, cert.geometry.keep_radius)
            assert e <= 0.0, (name, k, e)
    assert bound >= 2          # rows bind on the moving-away starts (the QP was needed)


@pytest.mark.parametrize("mount", list(MOUNTS))
@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_random_coefficients_inside_the_polytope_keep_the_pad_in_the_cone(scenario, plans,
                                                                           mount):
    """Any coefficient vector satisfying a segment's rows, at any yaw, keeps the pad centre and
    the disc in the cone: the rows are sufficient, not merely met by the optimiser's plan."""
    cam = camera_for(scenario, mount)
    alpha = min(planner_half_angles(scenario.planner, cam.intrinsics))
    rng = np.random.default_rng(15)
    checked = 0
    for name in ("away -x", "away +y high"):
        cert = plans[mount, name].certificate
        L = cert.layout
        for k in (cert.segments[0], cert.segments[len(cert.segments) // 2], cert.segments[-1]):
            A, b = segment_rows(cert, k)
            c0 = cert.C[:, k, :].reshape(-1)
            assert np.all(A @ c0 <= b + 1e-9)
            for c in inside_samples(A, b, c0, rng, 4):
                assert np.all(A @ c <= b + 1e-9)
                yaw = rng.uniform(-np.pi, np.pi)
                e = worst_excess(cam, alpha, c.reshape(3, -1), L.durations[k], L.breaks[k], PAD,
                                 cert.pad_velocity, cert.t0, yaw, cert.geometry.keep_radius,
                                 brackets=4)
                assert e <= 0.0, (name, k, e)
                checked += 1
    assert checked >= 20


def test_bernstein_coefficients_bound_the_polynomial():
    """The convex-hull property the rows rest on, on random polynomials and subdivisions."""
    rng = np.random.default_rng(1)
    s = np.linspace(0.0, 1.0, 4001)
    for degree in (5, 7):
        for pieces in (1, 2, 3):
            for first in (False, True):
                B = fc.bernstein_matrix(degree, fc.piece_breaks(pieces, first))
                for _ in range(20):
                    c = rng.normal(size=degree + 1)
                    values = basis(degree, 0, s) @ c
                    assert np.max(values) <= np.max(B @ c) + 1e-12
                    assert np.min(values) >= np.min(B @ c) - 1e-12


def test_normals_bound_the_norm():
    """max_j n_j . v >= cos(pi / K) |v| for every horizontal v (the K-gon inside the disc)."""
    for K in (4, 8, 16):
        N = fc.normals(K)
        ang = np.linspace(0, 2 * np.pi, 10001)
        v = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        assert np.min(np.max(v @ N.T, axis=1)) >= np.cos(np.pi / K) - 1e-12


def test_offset_mount_certifies_up_to_the_switch(scenario, plans):
    """The body-over-pad end cannot be certified with the camera 0.108 m forward: the
    certified interval ends at a break before the end, above the switch height."""
    p = plans["offset", "hover"]
    assert p.certified_until < p.t0 + p.duration
    cert = p.certificate
    h_switch = fc.switch_height(cert.geometry, 0.04)
    end_height = 0.1 + scenario.planner.end_height_margin
    assert h_switch > end_height
    # At the end (level, over the pad at end height) the pad is out of the certified cone.
    cam = camera_for(scenario, "offset")
    alpha = min(planner_half_angles(scenario.planner, cam.intrinsics))
    p_C = cam.points_in_camera(PAD, PAD + [0, 0, end_height], np.eye(3))
    assert np.arctan2(np.hypot(*p_C[:2]), p_C[2]) > alpha - cert.geometry.kappa - 0.04 - 1e-9


def test_refused_start_names_its_family(scenario):
    """A start whose line of sight is already outside the cone is refused at once, naming the
    family, without a solve."""
    cam = camera_for(scenario, "centred")
    p = plan_landing(0.0, PAD + [1.6, 0.0, 1.0], [0.0, 0.0, 0.0], np.zeros(3), 0.0, PAD, 0.0,
                     np.zeros(3), scenario.planner, cam, 0.1, envelope=envelope(scenario))
    assert not p.success and p.refused_family == fc.SIGHT and p.solves == 0, p.message
    assert "line of sight" in p.message


@pytest.mark.parametrize("solver", ["osqp", "nnls"])
def test_unconverged_solve_is_refused(scenario, monkeypatch, solver):
    """The QP solver stops short (OSQP at its iteration limit; the exact solver's NNLS at its
    own, with no answer): no iterate is flown."""
    from vioquad_drake.planning import min_snap
    if solver == "osqp":
        monkeypatch.setitem(min_snap.OSQP_OPTIONS, "max_iter", 5)
        monkeypatch.setitem(min_snap.OSQP_OPTIONS, "check_termination", 1)
        monkeypatch.setitem(min_snap.OSQP_OPTIONS, "polishing", 0)
    else:
        import scipy.optimize

        def stopped(*args, **kwargs):
            raise RuntimeError("Maximum number of iterations reached")
        monkeypatch.setattr(scipy.optimize, "nnls", stopped)
    cam = camera_for(scenario, "centred")
    r0, v0 = STARTS["away -x"]
    config = dataclasses.replace(scenario.planner, qp_solver=solver)
    p = plan_landing(0.0, r0, v0, np.zeros(3), 0.0, PAD, 1.2, np.zeros(3), config,
                     cam, 0.1, envelope=envelope(scenario))
    assert not p.success and p.reference is None and p.solves >= 1
    assert ("converge" if solver == "osqp" else "inaccurate") in p.message, p.message


def test_explicit_alpha_wider_than_the_camera_is_refused(scenario):
    cam = camera_for(scenario, "centred")
    own = np.arctan(240.0 / cam.intrinsics.fy)          # across the height, principal point centred
    cfg = dataclasses.replace(scenario.planner, alpha_x=own)
    with pytest.raises(ValueError, match="planner.alpha_x"):
        planner_half_angles(cfg, cam.intrinsics)
    narrow = dataclasses.replace(scenario.planner, alpha_x=0.4)
    assert planner_half_angles(narrow, cam.intrinsics)[0] == 0.4
    assert planner_half_angles(scenario.planner, cam.intrinsics)[0] == pytest.approx(
        own - scenario.planner.fov_margin, abs=2e-3)


def test_scenario_with_an_alpha_wider_than_the_camera_is_a_scenario_error():
    from vioquad_drake.config.scenario import ScenarioError, scenario_from_text
    with pytest.raises(ScenarioError, match=r"planner.alpha_y.*0.9 rad is wider.*0.7900"):
        scenario_from_text("planner: {alpha_y: 0.9}\n")
    narrow = scenario_from_text("sensors:\n  down_camera:\n    name: down_camera\n"
                                "    width: 640\n    height: 480\n"
                                "    focal: !FocalLength {x: 554.0, y: 554.0}\n")
    cam = CameraModel.from_camera_config(narrow.sensors.down_camera)
    # fx = fy = 554: the half-angles shrink with the camera, no setting needed.
    ax, ay = planner_half_angles(narrow.planner, cam.intrinsics)
    assert ax == pytest.approx(np.arctan(240 / 554) - 0.05, abs=2e-3)
    assert ay == pytest.approx(np.arctan(320 / 554) - 0.05, abs=2e-3)


@pytest.mark.parametrize("max_climb", [2.5, 1.0])
def test_climb_rows_bound_the_flown_height(scenario, max_climb):
    """Starts whose certified plan climbed more than planner.max_climb (and were refused for
    it after the solve) get a plan that climbs no more: the reference's height sampled at
    20 kHz stays below the higher of the start and the end plus max_climb. Too small a limit
    is a refusal whose infeasibility certificate names the climb rows."""
    from vioquad_drake.bench.planner import grid_starts
    from vioquad_drake.config.planner_config import camera_half_angles
    cam = camera_for(scenario, "centred")
    starts = grid_starts(500, 15, camera_half_angles(cam.intrinsics))   # the bench's grid
    end = 0.1 + scenario.planner.end_height_margin
    for i in (125, 72):          # climbed 4.63 m and 6.55 m without the rows
        r0, v0, yaw0, pad_yaw = starts[i]
        config = dataclasses.replace(scenario.planner, max_climb=max_climb)
        p = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), config,
                         cam, 0.1, envelope=envelope(scenario), heading_symmetry=1)
        assert p.success, p.message
        ref = p.reference
        x, _ = ref.sample_many(np.linspace(ref.t0, ref.t0 + ref.duration, 20001))
        assert np.max(x[:, 2]) <= max(r0[2], PAD[2] + end) + max_climb + 1e-6
        low = dataclasses.replace(scenario.planner, max_climb=0.3)
        q = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), low, cam,
                         0.1, envelope=envelope(scenario), heading_symmetry=1)
        assert not q.success and q.reference is None
        assert "infeasible together, the climb and" in q.message, q.message
