"""The pad in the simulated world: its true state is the scenario's pose, a raised pad carries
the vehicle, a moving platform follows its path at the speed it was told and carries the
vehicle resting on it (pad_motion.py)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.config.scenario import PadMotionConfig, scenario_from_text
from vioquad_drake.vehicle.pad_motion import line_coordinate, path_offset
from vioquad_drake.vehicle.world import pad_pose


def pad_world(text, seconds, vehicle_on_pad=False):
    """SimVehicle (no sensors) with the scenario's pad; returns times, pad states and body
    states sampled every 0.1 s."""
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    scenario = scenario_from_text(text)
    builder = DiagramBuilder()
    vehicle = builder.AddNamedSystem("vehicle", SimVehicle(scenario.vehicle, scenario.world, scenario.pad))
    control = builder.AddSystem(ConstantVectorSource([9.81, 0.0, 0.0, 0.0]))
    command = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
    builder.Connect(control.get_output_port(), vehicle.GetInputPort("control"))
    builder.Connect(command.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    vc = vehicle.GetMyMutableContextFromRoot(context)
    if vehicle_on_pad:
        top = pad_pose(scenario.pad).translation()
        vehicle.set_body_state(vc, top + [0.0, 0.0, vehicle.params.rest_height + 0.002])
    times, pads, bodies = [], [], []
    for t in np.arange(0.0, seconds + 1e-9, 0.1):
        simulator.AdvanceTo(t)
        times.append(t)
        pads.append(vehicle.GetOutputPort("true_pad_state").Eval(vc).copy())
        bodies.append(vehicle.GetOutputPort("true_state").Eval(vc).copy())
    return np.array(times), np.array(pads), np.array(bodies), scenario, vehicle


def test_still_pad_state_is_the_scenario_pose():
    _, pads, _, scenario, _ = pad_world("pad: {position: [1.0, 2.0, 0.0], yaw: 0.5}\n", 0.2)
    np.testing.assert_allclose(pads[-1, 0:3], [1.0, 2.0, 0.0])
    np.testing.assert_allclose(pads[-1, 3:6], 0.0)
    np.testing.assert_allclose(pads[-1, 6:10], [math.cos(0.25), 0, 0, math.sin(0.25)], atol=1e-12)


def test_raised_still_pad_carries_the_vehicle():
    _, pads, bodies, _, vehicle = pad_world("pad: {position: [2.0, 2.0, 0.3]}\n", 1.0,
                                            vehicle_on_pad=True)
    assert pads[-1, 2] == pytest.approx(0.3)
    assert bodies[-1, 2] == pytest.approx(0.3 + vehicle.params.rest_height, abs=2e-3)


@pytest.mark.parametrize("kind", ["line", "circle"])
@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_moving_pad_follows_its_path_and_the_vehicle_rides_it(kind):
    text = (f"pad: {{position: [2.0, 2.0, 0.0], yaw: 0.3, motion: {{kind: {kind}, speed: 0.4, "
            "extent: 0.6, heading: 0.5, turn_accel: 1.0}}\n")
    t, pads, bodies, scenario, vehicle = pad_world(text, 5.0, vehicle_on_pad=True)
    motion = scenario.pad.motion
    expected = np.array([path_offset(motion, ti)[0] for ti in t]) + [2.0, 2.0]
    expected_v = np.array([path_offset(motion, ti)[1] for ti in t])
    np.testing.assert_allclose(pads[:, 0:2], expected, atol=0.01)
    np.testing.assert_allclose(pads[:, 3:5], expected_v, atol=0.03)
    np.testing.assert_allclose(pads[:, 2], motion.platform_height, atol=1e-3)   # A on top
    np.testing.assert_allclose(pads[:, 6:10], np.tile([math.cos(0.15), 0, 0, math.sin(0.15)],
                                                      (len(t), 1)), atol=1e-6)
    # The path itself: speed and extent as told.
    speeds = np.linalg.norm(expected_v, axis=1)
    radii = np.linalg.norm(expected - [2.0, 2.0], axis=1)
    if kind == "line":
        assert speeds.max() == pytest.approx(0.4)
        assert radii.max() == pytest.approx(0.6, abs=0.02)
        direction = (expected - [2.0, 2.0]) @ [math.cos(0.5), math.sin(0.5)]
        np.testing.assert_allclose(np.abs(direction), radii, atol=1e-9)   # on the line
    else:
        np.testing.assert_allclose(speeds[t >= 0.4], 0.4)      # after the 0.4 s run-up
        np.testing.assert_allclose(radii, 0.6)
    # The vehicle, resting on the platform, is carried along.
    rel = bodies[:, 0:2] - pads[:, 0:2]
    assert np.abs(rel - rel[0]).max() < 0.02
    np.testing.assert_allclose(bodies[10:, 2], motion.platform_height + vehicle.params.rest_height,
                               atol=3e-3)


def test_line_profile_reverses_smoothly_at_the_ends():
    """Constant speed in the middle, constant deceleration at the ends, period as computed."""
    e, v, a = 1.0, 0.5, 0.5
    t = np.linspace(0.0, 30.0, 30001)
    s, s_dot = np.array([line_coordinate(ti, e, v, a) for ti in t]).T
    assert s.max() == pytest.approx(e, abs=1e-6) and s.min() == pytest.approx(-e, abs=1e-6)
    np.testing.assert_allclose(np.gradient(s, t)[1:-1], s_dot[1:-1], atol=2e-3)
    assert np.abs(np.diff(s_dot) / np.diff(t)).max() <= a + 1e-6
    assert line_coordinate(0.0, e, v, a) == pytest.approx((-e, 0.0))     # from rest at an end
    # Too short to reach the speed: the peak is sqrt(2 a e).
    _, fast = np.array([line_coordinate(ti, 0.1, 5.0, a) for ti in t]).T
    assert np.abs(fast).max() == pytest.approx(math.sqrt(2 * a * 0.1), rel=1e-3)
    assert path_offset(PadMotionConfig(kind="still"), 3.0)[0].tolist() == [0.0, 0.0]


def test_a_path_through_the_walls_is_a_scenario_error():
    from vioquad_drake.config.loader import ScenarioError
    with pytest.raises(ScenarioError, match="pad.motion.extent"):
        pad_world("pad: {position: [8.0, 2.0, 0.0], motion: {kind: circle, extent: 1.0}}\n", 0.0)
