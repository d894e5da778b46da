"""bench/cameras.py's pieces: the lawnmower poses stay over the search area, a child process
returns its function's value and a failing one is an error with its stderr, the async
variant makes every camera async with GL and only the down camera with VTK."""

import numpy as np
import pytest

from vioquad_drake.bench import cameras


def test_lawnmower_poses_cover_the_search_lines_level_at_altitude():
    poses = cameras.lawnmower_poses(40, altitude=1.5)
    p = np.array([X.translation() for X in poses])
    assert p[:, 0].min() >= 0.0 and p[:, 0].max() <= 4.0
    assert set(np.round(p[:, 1]).astype(int)) == {0, 1, 2, 3, 4}
    np.testing.assert_allclose(p[:, 2], 1.5)
    for X in poses:   # level: the body z axis is the world's
        np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, 1], atol=1e-12)


def test_a_child_returns_its_result_and_a_failing_child_raises_with_its_stderr():
    assert cameras.run_child("async_overrides", ["gl"], cameras.with_threads(1)) == \
        cameras.async_overrides("gl")
    with pytest.raises(RuntimeError, match="bench child async_overrides failed"):
        cameras.run_child("async_overrides", [], cameras.with_threads(1))


def test_async_overrides_follow_what_the_engine_allows():
    d = cameras.ASYNC_DELAY
    assert cameras.async_overrides("gl") == [f"sensors.down_camera.output_delay={d}",
                                             f"sensors.stereo.camera.output_delay={d}"]
    assert cameras.async_overrides("vtk") == [f"sensors.down_camera.output_delay={d}"]
    assert 0 < d < 1 / 30.0          # RgbdSensorAsync needs output_delay < 1 / fps
