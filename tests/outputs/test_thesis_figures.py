"""Figures 5.4/5.5 (thesis_figures.py) from synthetic logs whose pixel track is known in
closed form (synthetic_runs.py)."""

import numpy as np
import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.outputs.thesis_figures import (IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG, fov_box_px,
                                                  landing_image_track, load_log, load_run,
                                                  write_figures)

from tests.synthetic_runs import (CX, CY, F, expected_track, search_scenario, synthetic_arrays,
                                  write_run_dir)


@pytest.mark.parametrize("d0", [0.3, 1.0])
def test_track_is_the_projection_of_the_true_pad(camera, d0):
    arrays = synthetic_arrays(d0)
    track = landing_image_track(arrays, camera)
    t, u, v = expected_track(d0, arrays)
    assert track.t0 == pytest.approx(4.0) and track.t1 == pytest.approx(7.1)
    np.testing.assert_allclose(track.t, t)
    np.testing.assert_allclose(track.uv[:, 0], u, atol=1e-6)
    np.testing.assert_allclose(track.uv[:, 1], v, rtol=1e-6)
    np.testing.assert_allclose(track.dist, np.abs(v - CY), rtol=1e-6, atol=1e-6)
    # Inside the image border exactly while v <= 479.5 (Drake's pixel convention).
    np.testing.assert_array_equal(track.in_view, v <= 479.5)
    assert np.any(~track.in_view) == (d0 == 1.0)
    np.testing.assert_allclose(track.t_rel, t - 4.0)


def _has_colour(png, rgb, tol=12) -> int:
    import matplotlib.image as mpimg
    img = (mpimg.imread(png)[..., :3] * 255).astype(int)
    return int(np.sum(np.all(np.abs(img - np.array(rgb)) <= tol, axis=-1)))


def test_figures_are_written_for_a_landing_run(tmp_path, camera):
    scenario = search_scenario("synthetic")
    paths = write_figures(synthetic_arrays(1.0), camera, scenario, tmp_path)
    assert paths == [tmp_path / IMAGE_PLANE_PNG, tmp_path / PIXEL_DISTANCE_PNG]
    for p in paths:
        assert p.stat().st_size > 10_000
        # The run's track is drawn (matplotlib's first colour, tab:blue) and out-of-view
        # frames are marked with it too.
        assert _has_colour(p, (31, 119, 180)) > 200


def test_no_figures_without_a_landing_on_the_pad(tmp_path, camera):
    arrays = synthetic_arrays(0.3)
    in_place = Scenario()                       # scripted, land_on "here" as hover.yaml
    in_place.mission.land_on = "here"
    assert write_figures(arrays, camera, in_place, tmp_path) == []
    t, ref = arrays["reference"]
    ref = ref.copy()
    ref[:, 0] = 0.0                             # no landing reference: no landing phase
    arrays["reference"] = (t, ref)
    assert write_figures(arrays, camera, search_scenario("x"), tmp_path) == []
    assert not list(tmp_path.glob("*.png"))


def test_fov_box_matches_the_half_angles(camera):
    k = camera.intrinsics
    # alpha = atan(half-size / f) puts the box on the image's edge pixels' outer border.
    box = fov_box_px(k, alpha_x=np.arctan(k.height / 2 / k.fy), alpha_y=np.arctan(k.width / 2 / k.fx))
    np.testing.assert_allclose(box, (CX - 320, CX + 320, CY - 240, CY + 240))
    u0, u1, v0, v1 = fov_box_px(k, 0.5925, 0.70)       # the scenario's defaults
    assert u1 - u0 == pytest.approx(2 * F * np.tan(0.70))
    assert v1 - v0 == pytest.approx(2 * F * np.tan(0.5925))


def test_a_run_directory_reads_back(tmp_path):
    arrays = synthetic_arrays(0.3)
    summary = write_run_dir(tmp_path / "run", arrays, search_scenario("synthetic"))
    back = load_log(tmp_path / "run" / "log.npz")
    assert set(back) == set(arrays)
    for name, (t, data) in arrays.items():
        np.testing.assert_array_equal(back[name][0], t)
        np.testing.assert_array_equal(back[name][1], data)
    run = load_run(tmp_path / "run")
    assert run.summary == summary and run.scenario.name == "synthetic"
    assert run.camera.intrinsics == CameraModel.from_camera_config(
        Scenario().sensors.down_camera).intrinsics
    from vioquad_drake.config.loader import ScenarioError
    with pytest.raises(ScenarioError, match="not a run directory"):
        load_run(tmp_path)
