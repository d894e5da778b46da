"""SITL over MAVLink: `vioquad fly diagrams/sitl_landing.yaml` in lockstep with
tools/fake_px4.py in its own process (the render-only world that makes SITL's camera images is
tested in test_render_world.py)."""

import json

import numpy as np
import pytest

from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR

# The scripted mission to the pad's known pose with the geometric controller, on PX4's
# estimate, no cameras: the full search-and-land of sitl_landing.yaml takes ~30 s simulated
# with rendering and PAMPC, minutes of wall time on this machine (see docs/HARDWARE.md).
SHORT_SITL = ["vehicle.mavlink.url=udpin:127.0.0.1:0", "vehicle.initial_position=[3.3, 3.6]",
              "mission.kind=scripted", "mission.land_on=pad", "controller.kind=geometric",
              "mission.takeoff_height=1.0", "mission.hover_time=0.5", "duration=20.0",
              "sensors.down_camera_enabled=false", "sensors.stereo.enabled=false"]


@pytest.mark.slow
@pytest.mark.timeout(300)      # lockstep: as slow as the machine
def test_lockstep_sitl_landing_ends_on_the_pad(tmp_path):
    """The scripted mission on PX4's estimate lands on the pad's known pose; the error is from
    the peer's HIL_STATE_QUATERNION (1e-7 deg: about 1 cm resolution)."""
    from vioquad_drake.stack.fly import fly
    scenario = load_scenario(DIAGRAMS_DIR / "sitl_landing.yaml", SHORT_SITL)
    summary, report = fly(scenario, tmp_path, spawn_peer=True, progress=False)
    assert report["lockstep"] and report["truth"] == "HIL_STATE_QUATERNION"
    assert summary["landed"]
    assert summary["landing_error_m"] <= 0.10
    assert summary["touchdown_speed_mps"] <= 0.5
    peer_log = (tmp_path / "peer.log").read_text()
    assert "running free" not in peer_log                   # every step waited for the diagram
    assert "disarmed (commanded)" in peer_log
    modes = [m for _, m in summary["modes"]]
    assert modes[-1] == "landed"
    # The truth (HIL_STATE_QUATERNION) and PX4's estimate (LOCAL_POSITION_NED + the origin)
    # describe the same flight: the peer's estimate is its truth.
    log = np.load(tmp_path / "log.npz")
    t_est, est = log["state_estimate_t"], log["state_estimate"]
    t_true, truth = log["true_state_t"], log["true_state"]
    airborne = (t_true > 2.0) & (t_true < t_true[-1] - 3.0)
    for i in range(3):
        gap = np.abs(np.interp(t_true[airborne], t_est, est[:, i]) - truth[airborne, i])
        assert np.percentile(gap, 95) < 0.03, (i, gap.max())
    assert json.loads((tmp_path / "fly.json").read_text())["link_lost_at"] is None
    # The setpoint stream on PX4's clock (simulated in lockstep), as the interface reports it
    # and as the peer counted it: the 50 Hz of setpoint_rate_hz, whatever the wall clock did.
    assert report["setpoint_rate_hz"] >= 45.0 and report["setpoint_gap_max_s"] < 0.1
    seen = [line for line in peer_log.splitlines() if "setpoints while armed" in line][-1]
    assert float(seen.split(",")[1].split("Hz")[0]) >= 45.0
