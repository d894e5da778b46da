"""summary.json from a run's logs (docs/DESIGN.md, "Outputs of a run"): every key, null where a part
does not apply. Geometry metrics use the true state and the true pad, never detections."""

import numpy as np

from vioquad_drake.core.port_types import KIND_LANDING, MODES, kind_code, mode_code
from vioquad_drake.core.rotations import quat_to_rotation

SUMMARY_KEYS = (
    "scenario", "seed", "sim_time_s", "wall_time_s", "realtime_factor", "landed",
    "landing_error_m", "touchdown_speed_mps", "touchdown_lateral_speed_mps", "touchdown_tilt_deg",
    "time_to_land_s", "pad_in_view_fraction",
    "pad_pixel_dist_mean_px", "pad_pixel_dist_max_px", "pad_out_of_image_frames",
    "pad_estimate_error_m", "vio_ate_rmse_m", "vio_ate_flight_rmse_m",
    "vio_ate_se3_rmse_m", "vio_ate_posyaw_rmse_m", "planner_solves", "planner_solve_ms_median",
    "controller_solve_ms_median", "controller_solve_ms_p99", "render_engine", "render_display",
    "vio_bias_jumps", "vio_unhealthy_t_s", "vio_unhealthy_error_m", "vio_max_error_m",
    "fallback_time_s", "modes")


def _interp_rows(t_query, t, data):
    t_query = np.atleast_1d(t_query)
    if len(t) == 0:
        return np.full((len(t_query), data.shape[1] if data.ndim == 2 else 1), np.nan)
    return np.stack([np.interp(t_query, t, data[:, i]) for i in range(data.shape[1])], axis=1)


def mode_changes(t, modes) -> list:
    out = []
    previous = None
    for ti, m in zip(t, modes[:, 0].astype(int)):
        if m != previous:
            out.append([round(float(ti), 3), MODES[m]])
            previous = m
    return out


def first_time(t, mask):
    idx = np.flatnonzero(mask)
    return (float(t[idx[0]]), int(idx[0])) if len(idx) else (None, None)


CLEAR_HEIGHT_M = 0.2   # above its take-off height: the vehicle has left the ground for good


def touchdown(arrays, takeoff_time):
    """(time, index) of the first gear contact after the vehicle, having taken off, rose
    CLEAR_HEIGHT_M above where it started: a leg scraping the ground as the vehicle leans into
    a wind while lifting off is not a touchdown."""
    t, contact = arrays["gear_contact"]
    if takeoff_time is None or len(t) == 0:
        return None, None
    t_x, X = arrays["true_state"]
    z0 = float(np.interp(takeoff_time, t_x, X[:, 2]))
    t_clear, _ = first_time(t_x, (t_x > takeoff_time) & (X[:, 2] > z0 + CLEAR_HEIGHT_M))
    if t_clear is None:
        return None, None
    return first_time(t, (t > t_clear) & (contact[:, 0] > 0.5))


def pad_image_track(arrays, camera_model, t_start, t_end):
    """The true pad centre in the down image over the camera frames of [t_start, t_end]:
    (times (n,), pixels (n, 2), depth (n,)), or None."""
    if t_start is None or "true_state_at_frames" not in arrays:
        return None
    t, X = arrays["true_state_at_frames"]
    sel = (t >= t_start) & (t <= t_end)
    if not np.any(sel):
        return None
    pad_t, pad = arrays["true_pad_state"]
    pad_p = _interp_rows(t[sel], pad_t, pad[:, 0:3])
    R = quat_to_rotation(X[sel, 6:10] / np.linalg.norm(X[sel, 6:10], axis=1, keepdims=True))
    uv, depth = camera_model.project_many(pad_p, X[sel, 0:3], R)
    return t[sel], uv, depth


def landing_window(arrays, sim_time: float):
    """(first landing plan, or the hand-off to PX4's precision landing; cut-off or end): the
    landing phase."""
    t_ref, ref = arrays["reference"]
    start, _ = (first_time(t_ref, ref[:, 0].astype(int) == kind_code(KIND_LANDING))
                if len(t_ref) else (None, None))
    t_mode, modes = arrays["mode"]
    if start is None and len(t_mode):
        start, _ = first_time(t_mode, modes[:, 0].astype(int) == mode_code("px4_precland"))
    cutoff, _ = (first_time(t_mode, np.isin(modes[:, 0].astype(int),
                                            [mode_code("landed"), mode_code("aborted")]))
                 if len(t_mode) else (None, None))
    return start, (cutoff if cutoff is not None else sim_time)


def image_metrics(arrays, camera_model, t_start, t_end):
    """(in-view fraction, mean and max pixel distance to the principal point, frames with the
    pad outside the image). The distances are over the frames with the pad inside the image
    only: a pad behind the camera or beyond the image edge has no pixel distance (a grazing
    view near the ground would put it at thousands of pixels); those frames are counted."""
    track = pad_image_track(arrays, camera_model, t_start, t_end)
    if track is None:
        return None, None, None, None
    _, uv, depth = track
    in_view = np.asarray(camera_model.in_image(uv, depth), dtype=bool)
    dist = camera_model.pixel_distance_to_principal_point(uv[in_view])
    return (float(np.mean(in_view)),
            float(np.mean(dist)) if len(dist) else None,
            float(np.max(dist)) if len(dist) else None,
            int(np.count_nonzero(~in_view)))


def vio_health_summary(t_err, err, t_h, health, t_touchdown=None) -> dict:
    """The VIO's health over a run (log.npz `vio_health`, VIO_HEALTH_COLUMNS): bias jumps
    detected, the first time it went unhealthy after having been healthy (None: never) and
    its position error then, and its largest position error before that and before the
    touchdown (on the ground with the motors off the estimate no longer steers anything, and
    the impact can throw it off by decimetres)."""
    healthy = health[:, 1] > 0.5
    out = {"vio_bias_jumps": int(health[-1, 3]) if len(health) else 0,
           "vio_unhealthy_t_s": None, "vio_unhealthy_error_m": None, "vio_max_error_m": None}
    was = np.flatnonzero(healthy)
    if len(was):
        later = np.flatnonzero(~healthy[was[0]:])
        t_bad = float(t_h[was[0] + later[0]]) if len(later) else None
        before = t_err <= (t_bad if t_bad is not None else np.inf)
        if t_touchdown is not None:
            before &= t_err < t_touchdown
        finite = before & np.isfinite(err)
        if np.any(finite):
            out["vio_max_error_m"] = float(np.max(err[finite]))
        if t_bad is not None:
            out["vio_unhealthy_t_s"] = t_bad
            out["vio_unhealthy_error_m"] = float(_interp_rows(t_bad, t_err, err[:, None])[0][0])
    return out


def lands_on_pad(scenario) -> bool:
    """Pad metrics apply unless a scripted mission lands in place (hover.yaml)."""
    return not (scenario.mission.kind == "scripted" and scenario.mission.land_on == "here")


def compute_summary(arrays, scenario, camera_model, wall_time_s: float, extra: dict) -> dict:
    summary = {k: None for k in SUMMARY_KEYS}
    t_mode, modes = arrays["mode"]
    t_state, X = arrays["true_state"]
    sim_time = float(t_state[-1]) if len(t_state) else 0.0
    summary.update(scenario=scenario.name, seed=scenario.seed, sim_time_s=sim_time,
                   wall_time_s=wall_time_s,
                   realtime_factor=sim_time / wall_time_s if wall_time_s > 0 else None,
                   modes=mode_changes(t_mode, modes) if len(t_mode) else [])
    mode_idx = modes[:, 0].astype(int) if len(t_mode) else np.zeros(0, dtype=int)
    takeoff_time, _ = first_time(t_mode, mode_idx == mode_code("takeoff"))
    landed_mode, _ = first_time(t_mode, mode_idx == mode_code("landed"))
    t_touch, i_touch = touchdown(arrays, takeoff_time)
    if t_touch is not None:
        pad_t, pad = arrays["true_pad_state"]
        i_before = max(i_touch - 1, 0)
        t_c, _ = arrays["gear_contact"]
        p_body = _interp_rows(t_touch, t_state, X[:, 0:3])[0]
        p_pad = _interp_rows(t_touch, pad_t, pad[:, 0:3])[0]
        # The last airborne sample: the speed at which the gear met the surface.
        v_body = _interp_rows(t_c[i_before], t_state, X[:, 3:6])[0]
        v_pad = _interp_rows(t_c[i_before], pad_t, pad[:, 3:6])[0]
        if lands_on_pad(scenario):
            summary["landing_error_m"] = float(np.linalg.norm(p_body[:2] - p_pad[:2]))
        summary["touchdown_speed_mps"] = float(np.linalg.norm(v_body - v_pad))
        # What tips a vehicle over in wind: sliding sideways and leaning at contact.
        summary["touchdown_lateral_speed_mps"] = float(np.linalg.norm((v_body - v_pad)[:2]))
        q = _interp_rows(t_c[i_before], t_state, X[:, 6:10])[0]
        summary["touchdown_tilt_deg"] = float(np.degrees(np.arccos(np.clip(
            quat_to_rotation(q / np.linalg.norm(q))[2, 2], -1.0, 1.0))))
        summary["time_to_land_s"] = float(t_touch - takeoff_time)
    t_contact, contact = arrays["gear_contact"]
    summary["landed"] = bool(landed_mode is not None and t_touch is not None
                             and len(contact) and contact[-1, 0] > 0.5)
    landing_start, landing_end = landing_window(arrays, sim_time)
    if lands_on_pad(scenario):
        (summary["pad_in_view_fraction"], summary["pad_pixel_dist_mean_px"],
         summary["pad_pixel_dist_max_px"], summary["pad_out_of_image_frames"]) = image_metrics(
            arrays, camera_model, landing_start, landing_end)
    if "state_estimate" in arrays and scenario.estimator.kind != "ground_truth":
        # the VIO's own estimate where it is logged (state_estimate is the fallback's when
        # the VIO was unhealthy)
        t_e, E = arrays["vio_estimate" if "vio_estimate" in arrays else "state_estimate"]
        truth = _interp_rows(t_e, t_state, X[:, 0:3])
        err = np.linalg.norm(E[:, 0:3] - truth, axis=1)
        finite = err[np.isfinite(err)]
        summary["vio_ate_rmse_m"] = float(np.sqrt(np.mean(finite ** 2))) if len(finite) else None
        # the same up to the touchdown: what the landing flew on (the impact can throw the
        # estimate off afterwards, when it no longer steers anything)
        if t_touch is not None:
            flight = err[(t_e < t_touch) & np.isfinite(err)]
            summary["vio_ate_flight_rmse_m"] = (float(np.sqrt(np.mean(flight ** 2)))
                                                if len(flight) else None)
        if "vio_health" in arrays:
            summary.update(vio_health_summary(t_e, err, *arrays["vio_health"], t_touch))
    if "state_source" in arrays and takeoff_time is not None:
        t_s, source = arrays["state_source"]
        flying = t_s >= takeoff_time
        if t_touch is not None:
            flying &= t_s < t_touch
        off = flying & (source[:, 0] != 0)
        summary["fallback_time_s"] = float(np.sum(np.diff(t_s, append=t_s[-1])[off])) \
            if len(t_s) else 0.0
    step_ms = np.asarray(extra.get("controller_step_s", []), dtype=float) * 1e3
    if len(step_ms):
        summary["controller_solve_ms_median"] = float(np.median(step_ms))
        summary["controller_solve_ms_p99"] = float(np.percentile(step_ms, 99))
    t_plan = extra.get("last_landing_plan_t")
    if t_plan is not None and "pad_estimate" in arrays and len(arrays["pad_estimate"][0]):
        t_p, P = arrays["pad_estimate"]
        estimate = _interp_rows(t_plan, t_p, P[:, 0:3])[0]
        pad_t, pad = arrays["true_pad_state"]
        truth = _interp_rows(t_plan, pad_t, pad[:, 0:3])[0]
        if np.all(np.isfinite(estimate)):
            summary["pad_estimate_error_m"] = float(np.linalg.norm(estimate - truth))
    # the aligned ATEs over the VIO's frames (outputs/vio_trajectory.py)
    for key in ("planner_solves", "planner_solve_ms_median", "vio_ate_se3_rmse_m",
                "vio_ate_posyaw_rmse_m", "render_engine", "render_display"):
        if extra.get(key) is not None:
            summary[key] = extra[key]
    return summary
