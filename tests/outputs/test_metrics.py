"""summary.json metrics on synthetic logs with answers known by hand."""

import numpy as np
import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.port_types import kind_code, mode_code
from vioquad_drake.outputs.metrics import SUMMARY_KEYS, compute_summary


def synthetic_flight():
    """Descend straight onto a pad at (4, 4, 0) at 0.3 m/s; offset 0.05 m in x at touchdown."""
    t = np.arange(0.0, 10.0, 0.01)
    X = np.zeros((len(t), 13))
    X[:, 6] = 1.0
    X[:, 0], X[:, 1] = 4.05, 4.0
    z = np.where(t < 1.0, 0.1, np.maximum(1.0 - 0.3 * (t - 4.0), 0.1))
    z = np.where((t >= 1.0) & (t < 4.0), 1.0, z)
    X[:, 2] = z
    X[:, 5] = np.gradient(z, t)
    touch = 4.0 + 0.9 / 0.3                      # z reaches 0.1 at t = 7
    contact = ((t < 1.0) | (t >= touch)).astype(float)[:, None]
    modes = np.full((len(t), 1), mode_code("idle"))
    modes[t >= 0.5] = mode_code("takeoff")
    modes[t >= 2.0] = mode_code("landing")
    modes[t >= touch + 0.1] = mode_code("landed")
    ref = np.zeros((len(t), 15))
    ref[:, 0] = np.where(t >= 4.0, kind_code("landing"), kind_code("takeoff"))
    pad = np.zeros((len(t), 13))
    pad[:, 0:2] = 4.0
    pad[:, 6] = 1.0
    frames = t[::3]
    arrays = {"true_state": (t, X), "gear_contact": (t, contact), "mode": (t, modes),
              "reference": (t, ref), "true_pad_state": (t, pad), "control": (t, np.zeros((len(t), 4))),
              "true_state_at_frames": (frames, X[::3])}
    return arrays, touch


def test_summary_from_a_known_descent():
    arrays, touch = synthetic_flight()
    scenario = Scenario()
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    s = compute_summary(arrays, scenario, camera, wall_time_s=2.0, extra={})
    assert set(s) == set(SUMMARY_KEYS)
    assert s["landed"] is True
    assert s["landing_error_m"] == pytest.approx(0.05, abs=1e-9)
    assert s["touchdown_speed_mps"] == pytest.approx(0.3, abs=1e-6)
    assert s["time_to_land_s"] == pytest.approx(touch - 0.5, abs=0.011)
    assert s["realtime_factor"] == pytest.approx(s["sim_time_s"] / 2.0)
    # Over the landing phase the pad centre is 0.05 m behind the camera point on the body x
    # axis: with image up = body forward it is below the principal point by f * 0.05 / depth.
    # Image down = body backward: v = 239.5 + f * 0.05 / depth, out of the image past 479.5.
    frames_t, frames_x = arrays["true_state_at_frames"]
    window = (frames_t >= 4.0) & (frames_t <= touch + 0.1 + 1e-9)
    depth = frames_x[window, 2] - 0.05
    expected_in_view = np.mean(239.5 + 317.07 * 0.05 / depth <= 479.5)
    assert 0.9 < expected_in_view < 1.0            # the last few cm lose the offset pad
    assert s["pad_in_view_fraction"] == pytest.approx(expected_in_view, abs=0.02)
    # Distances over the frames with the pad in the image only; the others are counted.
    inside = 239.5 + 317.07 * 0.05 / depth <= 479.5
    offset = 317.07 * 0.05 / depth[inside]
    assert s["pad_pixel_dist_max_px"] == pytest.approx(offset.max(), rel=0.02)
    assert s["pad_pixel_dist_max_px"] <= 240.0
    assert s["pad_pixel_dist_mean_px"] == pytest.approx(offset.mean(), rel=0.02)
    assert s["pad_out_of_image_frames"] == pytest.approx(np.count_nonzero(~inside), abs=1)
    assert [m for _, m in s["modes"]] == ["idle", "takeoff", "landing", "landed"]
    assert s["vio_ate_rmse_m"] is None and s["planner_solves"] is None


def test_estimate_error_is_reported_for_vio():
    arrays, _ = synthetic_flight()
    t, X = arrays["true_state"]
    E = X.copy()
    E[:, 0] += 0.03
    E[:, 1] -= 0.04
    arrays["state_estimate"] = (t, E)
    s = summary_on_vio(arrays)
    assert s["vio_ate_rmse_m"] == pytest.approx(0.05, abs=1e-9)
    assert s["vio_ate_flight_rmse_m"] == pytest.approx(0.05, abs=1e-9)


def test_flight_ate_stops_at_the_touchdown():
    """An estimate 2 cm off in flight that drifts upward at 0.2 m/s from the touchdown on: the
    run's ATE sees the drift, the flight's does not."""
    arrays, touch = synthetic_flight()
    t, X = arrays["true_state"]
    E = X.copy()
    E[:, 0] += 0.02
    E[:, 2] += np.where(t >= touch, 0.2 * (t - touch), 0.0)
    arrays["state_estimate"] = (t, E)
    s = summary_on_vio(arrays)
    assert s["vio_ate_flight_rmse_m"] == pytest.approx(0.02, abs=1e-3)
    after = t >= touch
    err = np.hypot(0.02, np.where(after, 0.2 * (t - touch), 0.0))
    assert s["vio_ate_rmse_m"] == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=1e-6)
    assert s["vio_ate_rmse_m"] > 0.1


def summary_on_vio(arrays):
    scenario = Scenario()
    scenario.estimator.kind = "vio"
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    return compute_summary(arrays, scenario, camera, 1.0, {})


def test_the_vios_largest_error_is_counted_in_flight_until_it_went_unhealthy():
    """An estimate 5 cm off in flight, thrown 0.4 m off after the touchdown at t = 7 s: the
    largest error is the flight's; going unhealthy at 5 s stops the count there."""
    arrays, touch = synthetic_flight()
    t, X = arrays["true_state"]
    E = X.copy()
    E[:, 0] += np.where(t < touch, 0.05 * t / touch, 0.4)
    arrays["vio_estimate"] = arrays["state_estimate"] = (t, E)
    health = np.zeros((len(t), 7))
    health[:, 0:2] = 1.0
    arrays["vio_health"] = (t, health)
    s = summary_on_vio(arrays)
    assert s["vio_max_error_m"] == pytest.approx(0.05, abs=1e-3)
    assert s["vio_unhealthy_t_s"] is None
    health[t >= 5.0, 1] = 0.0
    s = summary_on_vio(arrays)
    assert s["vio_unhealthy_t_s"] == pytest.approx(5.0)
    assert s["vio_max_error_m"] == pytest.approx(0.05 * 5.0 / touch, abs=1e-3)
    assert s["vio_unhealthy_error_m"] == pytest.approx(0.05 * 5.0 / touch, abs=1e-3)


def test_no_touchdown_means_not_landed():
    arrays, _ = synthetic_flight()
    t, contact = arrays["gear_contact"]
    arrays["gear_contact"] = (t, np.where(t < 1.0, 1.0, 0.0)[:, None])
    scenario = Scenario()
    s = compute_summary(arrays, scenario, CameraModel.from_camera_config(
        scenario.sensors.down_camera), 1.0, {})
    assert s["landed"] is False
    assert s["landing_error_m"] is None and s["touchdown_speed_mps"] is None


def test_pixel_statistics_leave_out_the_frames_without_the_pad_in_the_image():
    """A grazing view: the vehicle sits 0.1 m above the ground, 1 m beside the pad. The pad
    projects f * 1 / 0.05 = 6341 px from the principal point, far outside the image: no
    frame of it may enter the distances; every frame is counted as out of the image."""
    arrays, _ = synthetic_flight()
    frames_t, frames_x = arrays["true_state_at_frames"]
    grazing = frames_x.copy()
    low = frames_t >= 6.0
    grazing[low, 0] = 5.0                          # 1 m beside the pad, along body x
    grazing[low, 2] = 0.1
    arrays["true_state_at_frames"] = (frames_t, grazing)
    scenario = Scenario()
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    s = compute_summary(arrays, scenario, camera, 1.0, {})
    window = (frames_t >= 4.0) & (frames_t <= s["modes"][-1][0] + 1e-9)
    n_low = np.count_nonzero(window & low)
    assert n_low > 10
    assert s["pad_out_of_image_frames"] >= n_low
    assert s["pad_pixel_dist_max_px"] < 400.0      # the image's half-diagonal is 400 px
    in_window = np.count_nonzero(window)
    assert s["pad_in_view_fraction"] == pytest.approx(
        1.0 - s["pad_out_of_image_frames"] / in_window, abs=1e-9)


def test_touchdown_reports_the_sideways_speed_and_the_lean_at_contact():
    """The known descent, now sliding at (0.3, -0.4) m/s and rolled 12 deg about x: the lateral
    speed is 0.5 m/s, the 3D speed sqrt(0.5^2 + 0.3^2), the tilt 12 deg."""
    arrays, _ = synthetic_flight()
    t, X = arrays["true_state"]
    X = X.copy()
    X[:, 3], X[:, 4] = 0.3, -0.4
    roll = np.radians(12.0)
    X[:, 6:10] = [np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0]
    arrays["true_state"] = (t, X)
    scenario = Scenario()
    s = compute_summary(arrays, scenario, CameraModel.from_camera_config(
        scenario.sensors.down_camera), 1.0, {})
    assert s["touchdown_lateral_speed_mps"] == pytest.approx(0.5, abs=1e-9)
    assert s["touchdown_speed_mps"] == pytest.approx(np.hypot(0.5, 0.3), abs=1e-6)
    assert s["touchdown_tilt_deg"] == pytest.approx(12.0, abs=1e-6)


def test_a_leg_scraping_the_ground_at_lift_off_is_not_the_touchdown():
    """One log sample of gear contact just after lift-off (a leg dipping as the vehicle leans
    into a wind, 5 mm above its rest height): the touchdown is still the landing's."""
    arrays, touch = synthetic_flight()
    t, contact = arrays["gear_contact"]
    _, X = arrays["true_state"]
    X[(t >= 1.0) & (t < 1.5), 2] = 0.105            # lifting off slowly
    scraped = contact.copy()
    scraped[np.argmin(abs(t - 1.2))] = 1.0
    arrays["gear_contact"] = (t, scraped)
    scenario = Scenario()
    s = compute_summary(arrays, scenario, CameraModel.from_camera_config(
        scenario.sensors.down_camera), 1.0, {})
    assert s["time_to_land_s"] == pytest.approx(touch - 0.5, abs=0.011)
    assert s["landing_error_m"] == pytest.approx(0.05, abs=1e-9)
