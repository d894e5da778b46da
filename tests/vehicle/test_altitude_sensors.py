"""SimVehicle's barometer and rangefinder: exported (as `barometer` and `rangefinder`, [value,
valid]) when enabled, with either sensor model, absent when disabled; on the vehicle they read
its height, over the (raised or moving) pad the height above the pad's top."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import Simulator

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.sim_vehicle import SimVehicle
from vioquad_drake.vehicle.world import pad_pose


def no_cameras(**pad):
    scenario = Scenario()
    scenario.sensors.down_camera_enabled = False
    scenario.sensors.stereo.enabled = False
    scenario.world.textured = scenario.world.obstacles = False
    for key, value in pad.items():
        setattr(scenario.pad, key, value)
    return scenario


def ports(vehicle):
    return {vehicle.get_output_port(i).get_name() for i in range(vehicle.num_output_ports())}


@pytest.mark.parametrize("model", ["rendered", "measurement"])
def test_exported_when_enabled_and_not_when_disabled(model):
    scenario = no_cameras()
    scenario.sensors.model = model
    s = scenario
    vehicle = SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors)
    assert {"barometer", "rangefinder"} <= ports(vehicle)
    assert vehicle.GetOutputPort("barometer").size() == 2
    assert vehicle.GetOutputPort("rangefinder").size() == 2
    s.sensors.barometer.enabled = False
    assert "barometer" not in ports(SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors))
    s.sensors.rangefinder.enabled = False
    assert not {"barometer", "rangefinder"} & ports(
        SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors))
    s.sensors.barometer.enabled = True
    assert "rangefinder" not in ports(SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors))


def fly_briefly(scenario, position, seconds=0.1 + 1e-4):
    """(z, barometer, rangefinder) just after the sample at 0.1 s (both sample then), the
    vehicle falling unpowered from `position`; noise-free sensors."""
    s = scenario
    s.sensors.barometer.noise_std = s.sensors.barometer.drift = 0.0
    rf = s.sensors.rangefinder
    rf.noise_std = rf.noise_per_metre = rf.dropout_fraction = 0.0
    vehicle = SimVehicle(s.vehicle, s.world, s.pad, sensors=s.sensors)
    simulator = Simulator(vehicle)
    context = simulator.get_mutable_context()
    vehicle.GetInputPort("control").FixValue(context, np.zeros(4))
    vehicle.GetInputPort("vehicle_command").FixValue(context, np.zeros(3))
    vehicle.SetRandomContext(context, RandomGenerator(3))
    vehicle.set_body_state(context, position)
    simulator.AdvanceTo(seconds)
    z = vehicle.GetOutputPort("true_state").Eval(context)[2]
    return (z, vehicle.GetOutputPort("barometer").Eval(context),
            vehicle.GetOutputPort("rangefinder").Eval(context))


TOL = 1e-3      # the fall in the 0.1 ms since the sample, and the plant's step


def test_on_the_vehicle_over_a_raised_pad_and_beside_it():
    z, baro, rng = fly_briefly(no_cameras(position=[4.0, 4.0, 0.3]), [4.1, 3.9, 1.5])
    assert baro[1] == 1.0 and rng[1] == 1.0
    assert baro[0] == pytest.approx(z, abs=TOL)
    assert rng[0] == pytest.approx(z - 0.3, abs=TOL)
    z, _, rng = fly_briefly(no_cameras(position=[4.0, 4.0, 0.3]), [1.0, 1.0, 1.5])
    assert rng[0] == pytest.approx(z, abs=TOL)


def test_over_a_moving_pad_the_range_is_to_its_platform_top():
    scenario = no_cameras()
    scenario.pad.motion.kind = "line"
    platform = scenario.pad.motion.platform_height
    p = pad_pose(scenario.pad, 0.0).translation()
    z, _, rng = fly_briefly(scenario, [p[0], p[1], 1.2])
    assert rng[1] == 1.0
    assert rng[0] == pytest.approx(z - platform, abs=TOL)
