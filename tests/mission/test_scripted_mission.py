"""ScriptedMission and touchdown detection: transitions with synthetic inputs, then a real
landing on the known pad in closed loop."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.core.port_types import GRAVITY, MODES
from vioquad_drake.mission.scripted_mission import ScriptedMission, landing_end_state
from vioquad_drake.mission.touchdown import TouchdownParams, touchdown_step


def state(p, v=(0, 0, 0)):
    return np.concatenate([p, v, [1, 0, 0, 0], [0, 0, 0]]).astype(float)


class Harness:
    """The mission alone in a Simulator, its inputs fixed by the test."""

    def __init__(self, scenario):
        self.system = ScriptedMission(scenario.mission, scenario.planner, scenario.pad, rest_height=0.1)
        self.simulator = Simulator(self.system)
        self.context = self.simulator.get_mutable_context()
        self.set_inputs(state([0, 0, 0.1]), [GRAVITY, 0, 0, 0])

    def set_inputs(self, x, u):
        self.system.GetInputPort("state_estimate").FixValue(self.context, x)
        self.system.GetInputPort("control").FixValue(self.context, np.asarray(u, dtype=float))

    def step(self, t):
        """Run the 50 Hz updates up to and including time t."""
        self.simulator.AdvanceTo(t + 1e-6)

    @property
    def mode(self):
        return MODES[int(self.system.GetOutputPort("mode").Eval(self.context)[0])]

    @property
    def armed(self):
        return self.system.GetOutputPort("vehicle_command").Eval(self.context)[0] > 0.5

    @property
    def reference(self):
        return self.system.GetOutputPort("reference").Eval(self.context)


def test_transitions_through_a_scripted_flight():
    scenario = Scenario()
    scenario.mission.takeoff_delay = 0.0
    scenario.mission.hover_time = 1.0
    scenario.mission.waypoints = [[1.0, 0.0, 1.5]]
    h = Harness(scenario)
    assert h.mode == "idle" and not h.armed
    h.step(0.0)
    assert h.mode == "takeoff" and h.armed and h.reference.kind == "takeoff"
    ref = h.reference
    np.testing.assert_allclose(ref.sample(ref.t_end)[0][0:3], [0, 0, 1.5], atol=1e-9)
    h.set_inputs(state([0, 0, 1.5]), [GRAVITY, 0, 0, 0])
    h.step(ref.t_end + 0.03)
    assert h.mode == "hover"
    h.step(ref.t_end + 0.5)
    assert h.mode == "hover"                          # still inside hover_time
    h.step(ref.t_end + 1.1)
    assert h.mode == "waypoints" and h.reference.kind == "search"
    wp = h.reference
    h.set_inputs(state([1, 0, 1.5]), [GRAVITY, 0, 0, 0])
    h.step(wp.t_end + 0.03)
    assert h.mode == "landing" and h.reference.kind == "landing"
    landing = h.reference
    end = landing.sample(landing.t_end)[0]
    # The landing end: above the pad by h_r + 0.05, descending at v_land.
    np.testing.assert_allclose(end[0:3], [4.0, 4.0, 0.1 + 0.05], atol=1e-9)
    np.testing.assert_allclose(end[3:6], [0, 0, -0.3], atol=1e-9)
    # Descending, thrust at hover: no touchdown.
    h.set_inputs(state([4, 4, 0.3], [0, 0, -0.3]), [GRAVITY, 0, 0, 0])
    h.step(landing.t_end + 0.98)
    assert h.mode == "landing" and h.armed
    # Gear contact: stopped, controller pulling down below hover for 0.1 s -> disarm.
    h.set_inputs(state([4, 4, 0.1005], [0, 0, 0.0]), [0.8 * GRAVITY, 0, 0, 0])
    h.step(landing.t_end + 1.06)
    assert h.mode == "landing"                       # at most 0.08 s of contact: not yet
    h.step(landing.t_end + 1.12)
    assert h.mode == "landed" and not h.armed


def test_touchdown_needs_the_hold_time():
    params = TouchdownParams(rest_height=0.1)
    timer, touched = 0.0, False
    for _ in range(4):
        timer, touched = touchdown_step(timer, 0.02, 0.0, 0.5 * GRAVITY, 0.12, params)
    assert not touched
    timer, touched = touchdown_step(timer, 0.02, 0.0, 0.5 * GRAVITY, 0.12, params)
    assert touched
    # A bounce resets the timer.
    timer, touched = touchdown_step(timer, 0.02, 0.2, 0.5 * GRAVITY, 0.12, params)
    assert timer == 0.0 and not touched


def test_hovering_with_low_thrust_is_not_a_touchdown():
    """At altitude, still and with thrust briefly below hover, the motors stay on."""
    params = TouchdownParams(rest_height=0.1)
    timer = 0.0
    for _ in range(50):
        timer, touched = touchdown_step(timer, 0.02, 0.0, 0.8 * GRAVITY, 1.45, params)
        assert not touched


def test_touchdown_height_backup():
    params = TouchdownParams(rest_height=0.1)
    timer = 0.0
    for _ in range(5):   # thrust at hover (no contact signature), but at rest height
        timer, touched = touchdown_step(timer, 0.02, -0.1, GRAVITY, 0.104, params)
    assert touched
    timer, touched = touchdown_step(0.0, 0.02, -0.1, GRAVITY, 0.2, params)
    assert not touched


def test_landing_end_state_rides_a_moving_pad():
    end = landing_end_state([1, 2, 0.3], 0.1, 0.05, 0.3, pad_velocity=[0.2, -0.1, 0.0])
    np.testing.assert_allclose(end[0], [1, 2, 0.45])
    np.testing.assert_allclose(end[1], [0.2, -0.1, -0.3])
    np.testing.assert_allclose(end[2:], 0.0)


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_lands_on_the_known_pad_in_closed_loop():
    from vioquad_drake.stack.build import build_diagram
    scenario = Scenario()
    scenario.name = "land_test"
    scenario.controller.kind = "geometric"
    scenario.estimator.kind = "ground_truth"
    scenario.sensors.down_camera_enabled = False
    scenario.sensors.stereo.enabled = False
    scenario.sensors.imu.enabled = False
    scenario.vehicle.initial_position = [3.2, 3.5]
    scenario.mission.takeoff_height = 1.0
    scenario.mission.hover_time = 0.2
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    simulator.AdvanceTo(16.0)
    context = simulator.get_context()
    vehicle = built.systems["vehicle"]
    vc = vehicle.GetMyContextFromRoot(context)
    x = vehicle.GetOutputPort("true_state").Eval(vc)
    mode = MODES[int(built.ports["mode"].Eval(built.systems["mission"]
                                            .GetMyContextFromRoot(context))[0])]
    assert mode == "landed"
    assert np.linalg.norm(x[0:2] - [4.0, 4.0]) < 0.02
    assert x[2] == pytest.approx(vehicle.params.rest_height, abs=2e-3)
    assert not vehicle.GetOutputPort("vehicle_status").Eval(vc).armed
    assert vehicle.GetOutputPort("gear_contact").Eval(vc)[0] == 1.0
