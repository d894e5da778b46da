"""The render engine choice: RenderEngineGl and RenderEngineVtk see the same textured pad (the
pad estimator's detector finds the same tags, corners within a pixel of each other and of the
camera model's projection); `auto` is VTK and `gl` an error where no display can be had; an
Xvfb started for a run ends with it and leaves the run's exit code alone. GL-only tests skip
where no display can be had (no $DISPLAY, no Xvfb)."""

import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.core.paths import resolve
from vioquad_drake.estimation.pad.tag_detection import AprilTag3Backend, to_gray
from vioquad_drake.vehicle import render_engine
from vioquad_drake.vehicle.render_rig import RenderRig
from vioquad_drake.vehicle.world import pad_pose

from tests.vehicle.test_sensors import detect as aruco_detect, worst_corner_error

REPO = Path(__file__).resolve().parents[2]


def gl_available() -> bool:
    return render_engine.find_display() is not None


needs_gl = pytest.mark.skipif(
    not (os.environ.get("DISPLAY") or shutil.which("Xvfb")),
    reason="no X display can be had here ($DISPLAY unset, no Xvfb on PATH): VTK only")


def run_python(code: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, cwd=REPO, timeout=300)


def env_without_display() -> dict:
    """This environment with no display to be had: DISPLAY unset, no Xvfb on PATH."""
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    python_dir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([python_dir, "/nonexistent"])
    return env


def test_without_a_display_auto_is_vtk_and_gl_is_a_clear_error():
    env = env_without_display()
    auto = run_python("from vioquad_drake.vehicle.render_engine import resolve_engine\n"
                      "print(resolve_engine('auto'))", env)
    assert auto.returncode == 0, auto.stderr
    assert auto.stdout.strip() == "vtk"
    assert "RenderEngineVtk (EGL)" in auto.stderr       # said once, which engine
    gl = run_python("from vioquad_drake.vehicle.render_engine import resolve_engine\n"
                    "resolve_engine('gl')", env)
    assert gl.returncode != 0
    assert "MissingDependencyError" in gl.stderr and "'gl' needs an X display" in gl.stderr


def test_an_unknown_engine_is_a_scenario_error():
    from vioquad_drake.config.scenario import scenario_from_text
    from vioquad_drake.config.loader import ScenarioError
    with pytest.raises(ScenarioError, match="render_engine"):
        scenario_from_text("sensors: {render_engine: opengl}\n")


def listening_tcp_ports() -> set:
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] == "0A":                       # LISTEN
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="no Xvfb on PATH")
def test_a_started_xvfb_listens_locally_only_and_ends_with_the_run_keeping_its_exit_code():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    code = ("import os, sys\n"
            "from vioquad_drake.vehicle import render_engine as r\n"
            "assert r.resolve_engine('gl') == 'gl'\n"
            "engine = r.make_render_engine('gl')\n"
            "assert os.environ['DISPLAY'] == r._process.display\n"
            "from tests.vehicle.test_render_engine import listening_tcp_ports\n"
            "n = int(r._process.display[1:])\n"
            "print(r._process.xvfb.pid, r._process.display, 6000 + n in listening_tcp_ports(),"
            " flush=True)\n"
            "sys.exit(3)\n")
    result = run_python(code, env)
    assert result.returncode == 3, result.stderr     # not Xlib's exit(1) at shutdown
    pid, display, tcp = result.stdout.split()
    assert display.startswith(":") and tcp == "False"   # X over TCP would be port 6000 + N
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:       # gone, or exited and awaiting init's reaping
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1][0]
        except (FileNotFoundError, ProcessLookupError):
            return
        if state == "Z":
            return
        time.sleep(0.2)
    pytest.fail(f"Xvfb {pid} still running 30 s after the run ended")


@pytest.fixture(scope="module")
def rigs():
    if not gl_available():
        pytest.skip("no X display can be had here: VTK only")
    out = {}
    for kind in ("gl", "vtk"):
        scenario = Scenario()
        scenario.sensors.imu.enabled = False
        scenario.sensors.render_engine = kind
        out[kind] = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
    return out


POSES = {   # body poses above the pad: (position, roll-pitch-yaw)
    "above_1m": ((4.0, 4.0, 1.05), (0.0, 0.0, 0.3)),
    "tilted_2m": ((4.2, 3.9, 2.0), (math.radians(12.0), 0.0, 1.0)),
    "low_off_centre": ((3.8, 4.3, 0.55), (0.0, 0.0, -0.4)),
}


def detect(rgba, decimate=1.0):
    return {d.tag_id: d.corners for d in AprilTag3Backend(threads=1).detect(to_gray(rgba),
                                                                             decimate)}


@needs_gl
@pytest.mark.parametrize("name", list(POSES))
def test_gl_and_vtk_give_the_tag_detector_the_same_tags(rigs, name):
    position, rpy = POSES[name]
    X_WB = RigidTransform(RollPitchYaw(rpy), position)
    assert rigs["gl"].vehicle.render_engine == "gl"
    assert rigs["vtk"].vehicle.render_engine == "vtk"
    images = {kind: rig.render("down", X_WB) for kind, rig in rigs.items()}
    gl = images["gl"][..., :3].astype(float)
    assert gl.std() > 20 and gl.mean() > 40      # textured, lit: not a black or blank frame
    found = {kind: detect(image) for kind, image in images.items()}
    assert len(found["gl"]) >= 4, f"{name}: GL frame shows tags {sorted(found['gl'])}"
    # Every tag resolved well enough to decode reliably (sides >= 20 px) in one is in the
    # other; a tag of ~13 px is found by one engine or the other, as by chance.
    def resolved(corners):
        return min(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)) >= 20.0
    for a, b in (("gl", "vtk"), ("vtk", "gl")):
        big = {i for i, c in found[a].items() if resolved(c)}
        assert big <= set(found[b]), f"{name}: {a} decodes {sorted(big - set(found[b]))}, {b} not"
    common = set(found["gl"]) & set(found["vtk"])
    worst = max(float(np.abs(found["gl"][i] - found["vtk"][i]).max()) for i in common)
    assert worst < 1.0, f"{name}: a corner moved {worst:.2f} px between the engines"


@needs_gl
def test_gl_tag_corners_are_where_the_camera_model_projects_them(rigs):
    """Geometry, not agreement: GL's corners of well-resolved tags within 0.5 px of the pinhole
    projection of the layout, with the detector tests/vehicle/test_sensors.py checks VTK's
    with (OpenCV's AprilTag refinement: AprilTag 3's own corners scatter up to ~0.7 px)."""
    rig = rigs["gl"]
    pad = rig.vehicle.world.pad_config
    layout = load_pad_layout(resolve(pad.layout), pad.size)
    X_WA = pad_pose(pad)
    camera = rig.camera_models["down"]
    position, rpy = POSES["above_1m"]
    X_WB = RigidTransform(RollPitchYaw(rpy), position)
    found = aruco_detect(to_gray(rig.render("down", X_WB)))
    checked, worst = worst_corner_error(found, layout, X_WA, camera, X_WB)
    assert checked >= 3
    assert worst < 0.5


@needs_gl
def test_gl_renders_the_textured_walls_in_the_forward_cameras(rigs):
    """The world's textured walls and ground through GL: the forward image is as bright as
    VTK's (the same lights; within 5 %) and textured over every 94 x 96 px block (GL filters
    the textures less: its local contrast is higher, ~58 against VTK's ~35)."""
    import cv2
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.0, 0.0, 1.5])
    grey = {kind: cv2.cvtColor(rig.render("stereo_left", X_WB), cv2.COLOR_RGBA2GRAY)
            for kind, rig in rigs.items()}
    assert grey["gl"].mean() == pytest.approx(grey["vtk"].mean(), rel=0.05)
    laplacian = np.abs(cv2.Laplacian(grey["gl"], cv2.CV_32F))
    blocks = laplacian.reshape(5, 96, 8, 94).mean(axis=(1, 3))
    assert blocks.min() > 2.0, f"a block of the GL image is flat: {blocks.round(1)}"


@needs_gl
def test_gl_engines_cloned_from_the_process_template_render_what_a_new_engine_renders(
        monkeypatch):
    """make_render_engine('gl') clones one engine made per process (textures loaded once): a
    rig on an engine made for it alone, then one cloned from a new template (which loads the
    textures), then, that one gone, one cloned again (which finds them loaded) render the same
    pixels in the down and the forward cameras, at poses that see the pad and the walls."""
    import gc

    from pydrake.geometry import MakeRenderEngineGl
    from vioquad_drake.vehicle import sensors as sensors_module
    if not gl_available():
        pytest.skip("no X display can be had here: VTK only")
    scenario = Scenario()
    scenario.sensors.imu.enabled = False
    scenario.sensors.render_engine = "gl"
    poses = [RigidTransform(RollPitchYaw(POSES["low_off_centre"][1]), POSES["low_off_centre"][0]),
             RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.0, 0.0, 1.5])]

    def images():
        rig = RenderRig(scenario.vehicle, scenario.world, scenario.pad, scenario.sensors)
        assert rig.vehicle.render_engine == "gl"
        return [rig.render(camera, X_WB) for X_WB in poses
                for camera in ("down", "stereo_left")]

    with monkeypatch.context() as m:
        m.setattr(sensors_module, "make_render_engine",
                  lambda kind: MakeRenderEngineGl(render_engine.gl_params()))
        alone = images()
    monkeypatch.setattr(render_engine._process, "gl_template", None)
    first = images()
    gc.collect()
    again = images()
    assert render_engine._process.gl_template is not None
    for a, b, c in zip(alone, first, again):
        assert a[..., :3].std() > 10               # a textured view, not a blank frame
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="no Xvfb on PATH")
def test_an_xvfb_started_from_a_worker_thread_outlives_that_thread():
    """The server dies with the thread that started it (PR_SET_PDEATHSIG): resolved on a
    short-lived thread, it must still serve renders after that thread ended."""
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    code = ("import threading, time\n"
            "from vioquad_drake.vehicle import render_engine as r\n"
            "t = threading.Thread(target=r.resolve_engine, args=('gl',)); t.start(); t.join()\n"
            "time.sleep(1.0)\n"
            "assert r._process.xvfb.poll() is None, 'Xvfb ended with its thread'\n"
            "assert r.display_usable(r._process.display)\n"
            "r.make_render_engine('gl')\n"
            "print('ok')\n")
    result = run_python(code, env)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
