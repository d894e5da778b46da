"""Camera faults: the statistics they claim, reproducibility, and what a dropped frame looks
like to a consumer (the previous frame and its capture time)."""

import numpy as np
import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.image_faults import (apply_image_faults, frame_dropped, frame_rng,
                                                motion_blur_kernel)


def test_noise_has_the_requested_std():
    flat = np.full((200, 300, 4), 128, dtype=np.uint8)
    out = apply_image_faults(flat, np.random.default_rng(0), 0.0, 6.0)
    assert np.std(out[..., :3].astype(float)) == pytest.approx(6.0, rel=0.05)
    assert np.all(out[..., 3] == 128)                      # alpha untouched


def test_blur_spreads_an_edge_over_its_length():
    img = np.zeros((101, 101, 4), dtype=np.uint8)
    img[:, 50:] = 255
    kernel = motion_blur_kernel(9.0, 0.0)                  # horizontal
    assert kernel.sum() == pytest.approx(1.0) and kernel.shape == (9, 9)
    import cv2
    out = cv2.filter2D(img[..., :3], -1, kernel)
    row = out[50, :, 0].astype(int)
    ramp = np.flatnonzero((row > 10) & (row < 245))
    assert 6 <= len(ramp) <= 9                             # the edge spans about 9 px


def test_dropping_is_seeded_and_at_the_requested_rate():
    drops = [frame_dropped(7, 1, k, 0.1) for k in range(5000)]
    assert np.mean(drops) == pytest.approx(0.1, abs=0.015)
    assert drops == [frame_dropped(7, 1, k, 0.1) for k in range(5000)]
    assert drops != [frame_dropped(8, 1, k, 0.1) for k in range(5000)]
    a = frame_rng(3, 0, 12).normal(size=4)
    np.testing.assert_array_equal(a, frame_rng(3, 0, 12).normal(size=4))


def test_faulty_camera_in_the_vehicle_holds_the_last_frame_when_one_is_dropped():
    from tests.closed_loop import open_loop_vehicle
    scenario = Scenario()
    scenario.sensors.stereo.enabled = False
    scenario.sensors.imu.enabled = False
    scenario.faults.dropped_frame_fraction = 0.3
    scenario.faults.image_noise_std = 4.0
    vehicle, simulator = open_loop_vehicle(scenario)
    context = simulator.get_mutable_context()
    vc = vehicle.GetMyContextFromRoot(context)
    period = 1.0 / scenario.sensors.down_camera.fps
    times = []
    for k in range(30):
        simulator.AdvanceTo(k * period + 1e-3)
        times.append(vehicle.GetOutputPort("down_image_time").Eval(vc)[0])
    times = np.array(times)
    kept = np.unique(times[times >= 0])
    expected = [k * period for k in range(30) if not frame_dropped(scenario.seed, 0, k, 0.3)]
    np.testing.assert_allclose(kept, expected, atol=1e-9)
    assert 0 < 30 - len(kept) < 20                         # some, not all, were dropped
    image = vehicle.GetOutputPort("down_image").Eval(vc)
    assert image.width() == 640 and image.height() == 480
