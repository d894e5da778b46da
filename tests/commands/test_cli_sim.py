"""`vioquad sim` end to end on hover.yaml: outputs, summary keys, and the recorded replay."""

import base64
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from vioquad_drake.outputs.metrics import SUMMARY_KEYS


# Every test here reads one `vioquad sim` of hover.yaml in a subprocess (7 CPU-s): make
# test-fast leaves them out.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def hover_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("hover")
    html = out / "replay.html"
    result = subprocess.run(
        [sys.executable, "-m", "vioquad_drake", "sim", "diagrams/hover.yaml", "--out", str(out),
         "--html", str(html), "--seed", "3"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return out, result


def test_summary_has_every_key(hover_run):
    out, _ = hover_run
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == set(SUMMARY_KEYS)
    assert summary["scenario"] == "hover" and summary["seed"] == 3
    assert summary["landed"] is True
    assert 0 < summary["touchdown_speed_mps"] <= 0.5
    assert [m for _, m in summary["modes"]] == ["idle", "takeoff", "hover", "landing", "landed"]
    # Parts that hover.yaml does not have are null, not invented.
    for key in ("vio_ate_rmse_m", "planner_solves", "pad_estimate_error_m", "landing_error_m",
                "pad_in_view_fraction"):
        assert summary[key] is None
    assert summary["realtime_factor"] > 0


def test_log_holds_the_flight(hover_run):
    out, _ = hover_run
    log = np.load(out / "log.npz")
    t, x = log["true_state_t"], log["true_state"]
    assert x.shape[1] == 13 and len(t) > 100
    assert abs(x[:, 2].max() - 1.5) < 0.02                 # it went to 1.5 m
    assert list(log["true_state_columns"][:3]) == ["x", "y", "z"]
    assert (out / "flight.png").stat().st_size > 10_000
    assert "hover" in (out / "scenario.yaml").read_text()


def test_progress_only_on_a_terminal(hover_run, tmp_path):
    """Piped (as in CI and campaigns), no progress lines; with stderr on a terminal they are
    there, on stderr only."""
    _, result = hover_run
    assert "real-time factor" not in result.stderr + result.stdout
    import os
    import pty
    controller, terminal = pty.openpty()
    try:
        tty_run = subprocess.run(
            [sys.executable, "-m", "vioquad_drake", "sim", "diagrams/hover.yaml", "--out",
             str(tmp_path / "tty"), "--duration", "1.5"], stdout=subprocess.PIPE,
            stderr=terminal, text=True, timeout=300)
        os.close(terminal)
        seen = b""
        while True:
            try:
                chunk = os.read(controller, 4096)
            except OSError:                      # EIO: the terminal's other end is closed
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(controller)
    assert tty_run.returncode == 0
    assert b"real-time factor" in seen
    assert "real-time factor" not in tty_run.stdout


def test_replay_holds_the_recording(hover_run):
    out, _ = hover_run
    html = (out / "replay.html").read_text()
    blobs = [base64.b64decode(b) for b in re.findall(
        r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html)]
    animations = [b for b in blobs if b"set_animation" in b]
    assert len(animations) == 1
    animation = animations[0]
    assert b"quadrotor/base_link" in animation              # the vehicle moves in the replay
    assert b"/overlay/trail_true" in animation              # the flown path grows with time
    assert b"/overlay/reference" in animation
    # One keyframe per published frame of the vehicle: at 30 fps over > 10 s, hundreds.
    assert animation.count(b"time") > 300
