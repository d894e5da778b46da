"""bench/realtime.py's per-camera render CPU per simulated second: fps times CPU ms per
frame, for the engine that ran."""

import pytest

from vioquad_drake.bench import realtime
from vioquad_drake.config.scenario import Scenario


def test_render_cpu_per_simulated_second_is_fps_times_cpu_per_frame():
    sensors = Scenario().sensors
    sensors.stereo.camera.fps = 20.0
    frames = {"down": {"cpu_median": 10.0}, "stereo_left": {"cpu_median": 30.0},
              "stereo_right": {"cpu_median": 31.0}}
    results = {"camera_frame_ms": {"1": {"vtk": frames, "gl": frames}}}
    per_camera = realtime.camera_render_cpu(results, "vtk", sensors)
    assert per_camera == pytest.approx({"down": 300.0, "stereo_left": 600.0,
                                        "stereo_right": 620.0})
