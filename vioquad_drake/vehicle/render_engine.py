"""Which engine renders the cameras (`sensors.render_engine`: auto | gl | vtk), and the one
place the engines are made, with the same lights and sky for both.

`gl` is Drake's RenderEngineGl: GLX on an X display. `auto` takes it when a display can be
had: $DISPLAY when an X client can open it, else an `Xvfb` binary on PATH, which is started
for this process on a free display number (`-displayfd`, `-nolisten tcp`: local sockets only)
and exported as $DISPLAY, so that worker processes share it; otherwise `auto` is `vtk`
(RenderEngineVtk, EGL without a display). `gl` without a display is a MissingDependencyError.
Both shade textured meshes (the pad's OBJ/MTL/PNG, the world's walls) from the same two
directional lights; their pixels differ slightly, what the consumers extract does not (see
docs/DECISIONS.md, "Rendering").

Xvfb is stopped by the kernel when this process ends (PR_SET_PDEATHSIG), not from an atexit
hook: Drake's GL contexts still talk to the server while the interpreter shuts down, and a
server gone before them makes Xlib exit(1), replacing the process's exit code. It is reaped
by init then. One process has one answer: the first resolution is kept.

VTK and GL in one process (tests and `vioquad bench` compare them): a VTK engine made while a
display is in use renders through GLX, since an EGL context current on the thread makes GLX's
MakeCurrent fail (BadAccess, which Xlib turns into an exit); a VTK engine already made with
EGL before any display therefore rules GL out for the rest of the process.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import subprocess
import sys
import threading
import warnings
from dataclasses import dataclass

from pydrake.geometry import (LightParameter, MakeRenderEngineGl, MakeRenderEngineVtk,
                              RenderEngineGlParams, RenderEngineVtkParams, Rgba)

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.core.child_process import die_with_parent, from_a_lasting_thread
from vioquad_drake.core.errors import MissingDependencyError

ENGINES = ("auto", "gl", "vtk")
SKY = Rgba(0.78, 0.86, 0.95, 1.0)
ENGINE_CLASS = {"gl": "RenderEngineGl", "vtk": "RenderEngineVtk"}


def world_lights() -> list:
    """The world's lighting, fixed in the world so that shading does not change with the view
    (brightness constancy for the VIO's tracker): two oblique lights from opposite sides, so
    that the ground and every wall and box face are lit (each light costs ~5 ms per stereo
    frame in VTK; a camera headlight alone is cheaper but leaves the ground black in the
    forward cameras)."""
    return [LightParameter(type="directional", frame="world", direction=[sx, sy, -0.6],
                           intensity=1.0) for sx, sy in ((0.8, 0.5), (-0.8, -0.5))]


def vtk_params(backend: str = "") -> RenderEngineVtkParams:
    return RenderEngineVtkParams(default_clear_color=[SKY.r(), SKY.g(), SKY.b()],
                                 lights=world_lights(), backend=backend)


def gl_params() -> RenderEngineGlParams:
    return RenderEngineGlParams(default_clear_color=SKY, lights=world_lights())


@dataclass
class _Process:
    """What this process decided: `display` (":N") once one is in use, whether Xvfb was
    started for it, the resolution of `auto`, whether an EGL VTK engine exists, and the GL
    engine the others are cloned from."""
    display: str | None = None
    xvfb: subprocess.Popen | None = None
    tried: bool = False
    auto: str | None = None
    egl_vtk: bool = False
    announced: bool = False
    gl_template: object = None     # the RenderEngineGl every GL engine is cloned from


_process = _Process()
_lock = threading.RLock()


def display_usable(name: str) -> bool:
    """An X client can open display `name` (XOpenDisplay through libX11)."""
    path = ctypes.util.find_library("X11")
    if not name or path is None:
        return False
    x11 = ctypes.CDLL(path)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(name.encode())
    if not handle:
        return False
    x11.XCloseDisplay(handle)
    return True


def start_xvfb(binary: str = "Xvfb", timeout: float = 10.0) -> tuple[subprocess.Popen, str]:
    """Start Xvfb on the first free display number (it writes the number on a pipe once it
    listens); returns (process, ":N"). Raises RuntimeError if it does not come up."""
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen(
            # -noreset: by default the server resets when its last client leaves, and
            # refuses connections meanwhile (our probe is such a client).
            [binary, "-displayfd", str(write_fd), "-nolisten", "tcp", "-noreset", "-screen",
             "0", "1280x1024x24"], pass_fds=(write_fd,), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
    except OSError as e:
        os.close(read_fd)
        os.close(write_fd)
        raise RuntimeError(f"could not start {binary}: {e}") from None
    os.close(write_fd)
    text = b""
    timer = threading.Timer(timeout, proc.kill)   # a server that hangs is not waited for
    timer.start()
    try:
        while not text.endswith(b"\n"):   # read to the newline: an early close kills Xvfb
            chunk = os.read(read_fd, 64)
            if not chunk:
                break
            text += chunk
    finally:
        timer.cancel()
        os.close(read_fd)
    if not text.strip().isdigit():
        proc.kill()
        proc.wait()
        raise RuntimeError(f"{binary} did not report a display (exit code {proc.returncode})")
    return proc, ":" + text.decode().strip()


def _stop_xvfb_quietly():
    # Xvfb outlives the interpreter by design (see the module docstring): not a leak.
    warnings.filterwarnings("ignore", message=r"subprocess \d+ is still running")


def find_display() -> str | None:
    """The X display this process renders GL on, set up on first call: $DISPLAY if usable,
    else a started Xvfb, else None."""
    with _lock:
        if _process.tried:
            return _process.display
        _process.tried = True
        current = os.environ.get("DISPLAY", "")
        if current and display_usable(current):
            _process.display = current
        elif shutil.which("Xvfb"):
            try:
                proc, name = from_a_lasting_thread(start_xvfb)   # outlives a worker thread
            except RuntimeError as e:
                print(f"rendering: {e}; using VTK", file=sys.stderr)
                return None
            if not display_usable(name):
                proc.terminate()
                proc.wait()
                return None
            import atexit
            atexit.register(_stop_xvfb_quietly)
            _process.display, _process.xvfb = name, proc
            os.environ["DISPLAY"] = name
        return _process.display


def resolve_engine(choice: str) -> str:
    """`sensors.render_engine` -> "gl" or "vtk" for this process (printed once)."""
    if choice not in ENGINES:
        raise ScenarioError(f"key 'sensors.render_engine': expected one of {list(ENGINES)}, "
                            f"got {choice!r}")
    with _lock:
        if choice == "vtk":
            kind = "vtk"
        elif choice == "gl":
            if _process.egl_vtk and _process.display is None:
                raise MissingDependencyError(
                    "sensors.render_engine 'gl': this process already renders with VTK on "
                    "EGL, beside which GLX contexts cannot be made (use auto or vtk)")
            if find_display() is None:
                raise MissingDependencyError(
                    "sensors.render_engine 'gl' needs an X display: $DISPLAY is unset or "
                    "cannot be opened and there is no Xvfb on PATH (apt-get install xvfb), "
                    "or use auto / vtk")
            kind = "gl"
        else:
            if _process.auto is None:
                usable = not (_process.egl_vtk and _process.display is None)
                _process.auto = "gl" if usable and find_display() is not None else "vtk"
            kind = _process.auto
        if not _process.announced:
            _process.announced = True
            print(f"rendering: {describe(kind)}", file=sys.stderr)
        return kind


def describe(kind: str) -> str:
    """One line: the engine and where it renders."""
    if kind == "gl":
        where = (f"Xvfb {_process.display} started for this run" if _process.xvfb is not None
                 else f"display {_process.display}")
        return f"{ENGINE_CLASS[kind]} ({where})"
    backend = "GLX" if _process.display is not None else "EGL"
    return f"{ENGINE_CLASS[kind]} ({backend})"


def make_render_engine(kind: str):
    """A new engine of `kind` ("gl" or "vtk") with the world's lights. A GL engine is a clone
    of one made once per process: clones share its texture and mesh libraries (a clone is what
    SceneGraph itself makes for every Context, each with its own GL state), so the pad's and
    the world's textures are decoded and uploaded once per process, not once per diagram
    (0.8 s of each rendered diagram's build here); a file changed on disk is seen by the next
    process. VTK's clones share nothing: made anew."""
    if kind == "gl":
        if find_display() is None:
            raise MissingDependencyError("RenderEngineGl needs an X display (see "
                                         "sensors.render_engine)")
        with _lock:
            if _process.gl_template is None:
                _process.gl_template = MakeRenderEngineGl(gl_params())
            return _process.gl_template.Clone()
    if kind != "vtk":
        raise ValueError(f"render engine kind: expected 'gl' or 'vtk', got {kind!r}")
    with _lock:
        backend = "GLX" if _process.display is not None else ""
        if not backend:
            _process.egl_vtk = True
    return MakeRenderEngineVtk(vtk_params(backend))


def engine_report(kind: str | None) -> dict:
    """What summary.json and bench.json say about the rendering: `render_engine` ("gl",
    "vtk" or None without cameras) and `render_display` (the display, or None: EGL)."""
    if kind is None:
        return {"render_engine": None, "render_display": None}
    return {"render_engine": kind,
            "render_display": _process.display if kind == "gl" or _process.display else None}
