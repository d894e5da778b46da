"""Landing plans (bench.json's `planner_ms` and `planner`): a seeded grid of starts, the same
for each FOV method (certified, sampled, thesis, none), and the search lawnmower's time.

Starts (GRID_STARTS, --quick: QUICK_STARTS): height 0.6-3 m above the pad, the pad anywhere in
the down image (the horizontal offset up to the image edge in a random direction, level), a
velocity of up to 1.5 m/s in any direction, and a yaw difference to the pad of up to pi (the
planner told the pad has no symmetry, so the whole change is flown). Per method: the fraction
of starts with a plan, the worst excursion of the pad centre outside the image at 10 kHz (over
the certified interval for the certified method, and over the whole plan), the fraction of
plans within (4.21) at 1 kHz (thrust and body rates from flatness, the PAMPC envelope), the
median plan duration, and the wall and CPU time of each plan_landing call (build + solve +
checks), median / p95 / p99, refusals included. Wall times are inflated by the machine's load;
CPU time is the process's own. The certified methods' feasible share is given on the starts
where the sampled plan passes its 10 kHz check, and on those of them where their claim does not
already fail at the start itself (`claim_witness`: no plan can be certified from there)."""

import dataclasses
import time

import numpy as np

from vioquad_drake.bench import timing_stats

PAD = np.array([4.0, 4.0, 0.0])
GRID_STARTS, QUICK_STARTS = 500, 60
GRID_SEED = 15
METHODS = ("certified", "certified_image", "sampled", "thesis", "none")
# Also measured: the cone on Drake's OSQP instead of the exact solver (not the image
# certificate: its QPs have ten times the rows, and OSQP stopped at its iteration limit or
# broke the rows on about half of them when it was tried), and the image certificate with no
# assumed tracking / pad-estimate error and no kept disc (the claim the sampled method's
# 10 kHz check makes: the nominal pad centre).
VARIANTS = {"certified (osqp)": ("certified", {"qp_solver": "osqp"}),
            "certified_image (no assumed error)": ("certified_image",
                                                   {"fov_position_margin": 0.0,
                                                    "fov_keep_radius": 0.0})}
CHECK_HZ, ENVELOPE_HZ = 10000.0, 1000.0


def grid_starts(n: int, seed: int, half_angles) -> list:
    """n starts (r0, v0, yaw0, pad_yaw): see the module docstring. `half_angles` the camera's
    own (across the height = body x, across the width = body y), for "up to the image edge"."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        h = rng.uniform(0.6, 3.0)
        direction = rng.uniform(-np.pi, np.pi)
        yaw0 = rng.uniform(-np.pi, np.pi)
        # The image edge in that direction (body axes: x across the height, y the width).
        rel = direction - yaw0
        edge = 1.0 / max(abs(np.cos(rel)) / np.tan(half_angles[0]),
                         abs(np.sin(rel)) / np.tan(half_angles[1]))
        dist = (h - 0.05) * edge * np.sqrt(rng.uniform(0.0, 1.0))
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, 1.5) / np.linalg.norm(v)
        r0 = PAD + [-dist * np.cos(direction), -dist * np.sin(direction), h]
        pad_yaw = yaw0 + rng.uniform(-np.pi, np.pi)
        out.append((r0, v, yaw0, pad_yaw))
    return out


def outside_px(plan, camera, t_end=None) -> float:
    """Largest distance of the pad centre outside the image border, px, at CHECK_HZ."""
    from vioquad_drake.core.rotations import quat_to_rotation
    ref = plan.reference
    end = ref.t0 + ref.duration if t_end is None else t_end
    t = np.linspace(ref.t0, end, max(int((end - ref.t0) * CHECK_HZ) + 1, 2))
    x, _ = ref.sample_many(t)
    uv, depth = camera.project_many(PAD, x[:, 0:3], quat_to_rotation(x[:, 6:10]))
    w, h = camera.intrinsics.width, camera.intrinsics.height
    with np.errstate(invalid="ignore"):
        out = np.maximum.reduce([-0.5 - uv[:, 0], uv[:, 0] - (w - 0.5), -0.5 - uv[:, 1],
                                 uv[:, 1] - (h - 0.5), np.zeros(len(t))])
    return float(np.max(np.where(depth > 0, out, np.inf)))


def claim_witness(camera, r0, yaw0, pad, attitude_margin, error, radius, axes=600, rim=90,
                  seed=0) -> bool:
    """True when the certified methods' claim provably fails at the start itself, so that no
    plan can be certified from it: a point of the kept disc (its rim, shifted to a corner of
    the position error box) that projects outside the image, or behind the camera, for an
    attitude exactly `attitude_margin` from the level start's about one of `axes` random
    axes (the camera's own intrinsics and mount). A search for a witness: False is not a proof
    that the claim holds."""
    from vioquad_drake.core.rotations import quat_multiply, quat_to_rotation, yaw_to_quat
    rng = np.random.default_rng(seed)
    ax = rng.normal(size=(axes, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    q_err = np.hstack([np.full((axes, 1), np.cos(attitude_margin / 2)),
                       np.sin(attitude_margin / 2) * ax])
    R = quat_to_rotation(quat_multiply(q_err, np.tile(yaw_to_quat(yaw0), (axes, 1))))
    th = np.linspace(0.0, 2.0 * np.pi, rim, endpoint=False)
    box = error * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    ring = radius * np.stack([np.cos(th), np.sin(th), np.zeros(rim)], axis=1)
    pts = (np.asarray(pad, dtype=float) + box[:, None, :] + ring[None, :, :]).reshape(-1, 3)
    uv, depth = camera.project_many(pts[None, :, :], np.asarray(r0, dtype=float)[None, None],
                                    R[:, None, :, :])
    return bool(not np.all(camera.in_image(uv, depth)))


def within_envelope(plan, envelope) -> bool:
    """(4.21) at ENVELOPE_HZ from the reference's own flat outputs."""
    from vioquad_drake.core.flatness import flat_to_state
    ref = plan.reference
    t = np.linspace(ref.t0, ref.t0 + ref.duration, int(ref.duration * ENVELOPE_HZ) + 1)
    pos, vel, acc, jerk, yaw, yaw_rate = ref.flat_outputs(t)
    s = flat_to_state(pos, vel, acc, jerk, yaw, yaw_rate)
    return bool(np.all(s.tau >= envelope.tau_min - 1e-9) and np.all(s.tau <= envelope.tau_max + 1e-9)
                and np.all(np.abs(s.omega[:, :2]) <= envelope.omega_xy_max + 1e-9)
                and np.all(np.abs(s.omega[:, 2]) <= envelope.omega_z_max + 1e-9))


def grid(config, camera, envelope, rest_height, starts, method, overrides=None) -> dict:
    from vioquad_drake.planning.landing_planner import plan_landing, warm_up
    cfg = (dataclasses.replace(config, fov=False) if method == "none"
           else dataclasses.replace(config, fov=True, fov_method=method, **(overrides or {})))
    rows = []
    # Warm-up as the planner system does it, and one plan: first imports are not timed.
    warm_up(cfg)
    r0, v0, yaw0, pad_yaw = starts[0]
    plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), cfg, camera,
                 rest_height, envelope=envelope, heading_symmetry=1)
    for r0, v0, yaw0, pad_yaw in starts:
        wall, cpu = time.perf_counter(), time.process_time()
        plan = plan_landing(0.0, r0, v0, np.zeros(3), yaw0, PAD, pad_yaw, np.zeros(3), cfg,
                            camera, rest_height, envelope=envelope, heading_symmetry=1)
        row = {"wall_ms": (time.perf_counter() - wall) * 1e3,
               "cpu_ms": (time.process_time() - cpu) * 1e3, "success": plan.success,
               "family": plan.refused_family}
        if plan.success:
            row.update(px=outside_px(plan, camera), duration=plan.duration,
                       envelope=within_envelope(plan, envelope))
            if np.isfinite(plan.certified_until):
                row["px_certified"] = outside_px(plan, camera, plan.certified_until)
        rows.append(row)
    return rows


def summarise(rows) -> dict:
    ok = [r for r in rows if r["success"]]
    fams = {}
    for r in rows:
        if not r["success"]:
            fams[r["family"] or "other"] = fams.get(r["family"] or "other", 0) + 1
    cert = [r["px_certified"] for r in ok if "px_certified" in r]
    return {
        "starts": len(rows), "feasible_fraction": len(ok) / len(rows),
        "worst_px": max((r["px"] for r in ok), default=None),
        "worst_px_certified_interval": max(cert) if cert else None,
        "in_view_fraction": (sum(r["px"] == 0 for r in ok) / len(ok)) if ok else None,
        "envelope_fraction": (sum(r["envelope"] for r in ok) / len(ok)) if ok else None,
        "duration_median_s": float(np.median([r["duration"] for r in ok])) if ok else None,
        "wall_ms": timing_stats([r["wall_ms"] / 1e3 for r in rows]),
        "cpu_ms": timing_stats([r["cpu_ms"] / 1e3 for r in rows]),
        "refused_by_family": fams,
    }


def run(results: dict, args):
    from vioquad_drake.config.planner_config import camera_half_angles
    from vioquad_drake.config.scenario import load_scenario
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.core.paths import DEFAULT_SCENARIO
    from vioquad_drake.outputs.plan_table import scenario_envelope
    from vioquad_drake.planning.landing_planner import plan_landing
    from vioquad_drake.planning.search_trajectory import plan_search
    scenario = load_scenario(DEFAULT_SCENARIO)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    envelope = scenario_envelope(scenario)
    rest_height = 0.1
    starts = grid_starts(QUICK_STARTS if args.quick else GRID_STARTS, GRID_SEED,
                         camera_half_angles(camera.intrinsics))
    plan_landing(0.0, *starts[0][:2], np.zeros(3), 0.0, PAD, 0.0, np.zeros(3), scenario.planner,
                 camera, rest_height, envelope=envelope)              # warm-up
    out = {"starts": len(starts), "seed": GRID_SEED, "order": scenario.planner.order,
           "segments": scenario.planner.segments}
    rows = {}
    runs = {**{m: (m, None) for m in METHODS}, **VARIANTS}
    for method, (fov_method, overrides) in runs.items():
        rows[method] = grid(scenario.planner, camera, envelope, rest_height, starts, fov_method,
                            overrides)
        s = out[method] = summarise(rows[method])
        print(f"planner {method:9s} feasible {s['feasible_fraction']:6.1%}  worst "
              f"{s['worst_px'] if s['worst_px'] is not None else float('nan'):7.1f} px "
              f"(certified interval {s['worst_px_certified_interval']})  (4.21) "
              f"{s['envelope_fraction'] if s['envelope_fraction'] is not None else float('nan'):6.1%}"
              f"  T median {s['duration_median_s']:.2f} s  CPU ms median "
              f"{s['cpu_ms']['median']:.1f} p95 {s['cpu_ms']['p95']:.1f} p99 "
              f"{s['cpu_ms']['p99']:.1f}  wall p99 {s['wall_ms']['p99']:.1f}  refused "
              f"{s['refused_by_family']}")
    # Certified on the starts where the sampled plan passes the 10 kHz check, and on those of
    # them where the certified claim does not already fail at the start (`claim_witness`).
    passing = [i for i, r in enumerate(rows["sampled"]) if r["success"] and r["px"] == 0]
    out["where_sampled_passes"], out["where_the_claim_can_hold"] = {}, {}
    witnessed = {}
    for method, (_, overrides) in runs.items():
        if method.startswith("certified"):
            cfg = dataclasses.replace(scenario.planner, **(overrides or {}))
            claim = (cfg.fov_margin, cfg.fov_position_margin, cfg.fov_keep_radius)
            if claim not in witnessed:
                witnessed[claim] = {i for i in passing if claim_witness(
                    camera, starts[i][0], starts[i][2], PAD, *claim)}
                print(f"planner: the claim (attitude, position, disc) {claim} fails at the "
                      f"start itself on {len(witnessed[claim])} of the {len(passing)} starts "
                      "where the sampled plan passes the 10 kHz check")
            possible = [i for i in passing if i not in witnessed[claim]]
            ok = sum(rows[method][i]["success"] for i in passing)
            ok_possible = sum(rows[method][i]["success"] for i in possible)
            out["where_sampled_passes"][method] = ok / len(passing) if passing else None
            out["where_the_claim_can_hold"][method] = (ok_possible / len(possible)
                                                       if possible else None)
            print(f"planner {method} feasible on {ok}/{len(passing)} of the starts where the "
                  f"sampled plan passes the 10 kHz check, {ok_possible}/{len(possible)} where "
                  "the claim can hold at the start")
    walls = []
    for _ in range(5 if args.quick else 10):
        t = time.perf_counter()
        plan_search(0.0, [0.0, 0.0, scenario.search.altitude], scenario.search, scenario.planner)
        walls.append(time.perf_counter() - t)
    out["search"] = timing_stats(walls)
    results["planner_ms"] = {k: out["certified"]["wall_ms"][k] for k in ("median", "p95")}
    results["planner"] = out
