"""The whole stack end to end, shortened: SimVehicle with rendered cameras and the noisy IMU,
GtsamVio, the AprilTag pad estimator, the FOV-constrained planner, PAMPC and the supervisor,
from a take-off 0.5 m from the pad. Judged against ground truth, never against the stack's own
estimates."""

import json

import numpy as np
import pytest

from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.stack.simulate import simulate


@pytest.fixture(scope="module")
def landing(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    scenario = load_scenario(DIAGRAMS_DIR / "sim_landing.yaml", [
        "vehicle.initial_position=[3.6, 3.7]", "mission.takeoff_height=1.0", "duration=20.0",
        "seed=11"])
    summary = simulate(scenario, out, progress=False)
    return summary, out


@pytest.mark.slow
def test_full_stack_lands_on_the_pad(landing):
    summary, out = landing
    modes = [m for _, m in summary["modes"]]
    assert modes[0] == "idle" and modes[-1] == "landed", modes
    assert "takeoff" in modes and "landing" in modes
    assert summary["landed"] is True
    assert summary["landing_error_m"] <= 0.05
    assert summary["touchdown_speed_mps"] <= 0.5
    assert summary["pad_in_view_fraction"] == 1.0
    # The VIO up to the touchdown, what the landing flew on (its RMS and its largest error),
    # and over the whole run: the IMU's interval means keep the gear's impact whole, so the
    # estimate does not drift on the ground after it (docs/DECISIONS.md, "VIO").
    assert summary["vio_ate_flight_rmse_m"] < 0.05
    assert summary["vio_max_error_m"] < 0.05
    assert summary["vio_ate_rmse_m"] < 0.05
    assert summary["pad_estimate_error_m"] < 0.05
    assert summary["planner_solves"] >= 2          # take-off and at least one landing plan
    events = json.loads((out / "mission_events.json").read_text())
    assert events[0]["mode"] == "takeoff"


@pytest.mark.slow
def test_flight_stays_upright_and_ends_disarmed_at_rest(landing):
    _, out = landing
    log = np.load(out / "log.npz")
    x = log["true_state"]
    R = quat_to_rotation(x[:, 6:10] / np.linalg.norm(x[:, 6:10], axis=1, keepdims=True))
    tilt = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1, 1)))
    assert tilt.max() < 45.0
    assert log["gear_contact"][-1, 0] == 1.0
    assert np.linalg.norm(x[-1, 3:6]) < 0.02           # resting
    np.testing.assert_allclose(log["rotor_thrusts"][-1], 0.0, atol=0.05)   # motors off
