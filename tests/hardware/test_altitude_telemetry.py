"""PX4's altitude sensors on the MAVLink path: DISTANCE_SENSOR (downward, cm, its range limits and
signal quality) and ALTITUDE (altitude_local) become MavlinkVehicle's `rangefinder` and
`barometer` ([value, valid], valid only while fresh), and against the PX4-semantics peer they
show the resting vehicle's height."""

import collections

import numpy as np
import pytest

from vioquad_drake.hardware.mavlink_common import mavlink
from vioquad_drake.hardware.px4_telemetry import LinkTelemetry, distance_reading
from vioquad_drake.hardware.mavlink_vehicle import (ALTITUDE_SENSOR_MAX_AGE_S, LatchConfig,
                                                    latch_altitude_sensors)

from tests.px4_peer_harness import hover_scenario, link_and_peer, vehicle_on_link

R = mavlink


def distance_msg(cm, orientation=R.MAV_SENSOR_ROTATION_PITCH_270, quality=100):
    return R.MAVLink_distance_sensor_message(1000, 10, 800, cm, R.MAV_DISTANCE_SENSOR_LASER, 0,
                                             orientation, 4, 0.03, 0.03, [0, 0, 0, 0], quality)


def test_a_downward_distance_sensor_in_cm_within_its_limits_is_valid():
    assert distance_reading(distance_msg(153)) == (pytest.approx(1.53), True)
    assert distance_reading(distance_msg(153, quality=0)) == (pytest.approx(1.53), True)
    assert distance_reading(distance_msg(153, quality=1))[1] is False    # PX4's "invalid"
    assert distance_reading(distance_msg(5))[1] is False                  # under 10 cm
    assert distance_reading(distance_msg(801))[1] is False                # over 8 m
    assert distance_reading(distance_msg(153, orientation=R.MAV_SENSOR_ROTATION_NONE)) is None


def test_latched_values_are_valid_only_while_fresh_and_finite():
    tel = LinkTelemetry()
    np.testing.assert_array_equal(latch_altitude_sensors(tel, 5.0, False, 0.1), np.zeros(4))
    tel.altitude.append((4.9, 1.4, True, 4.92))             # (stamp, value, valid, arrival)
    tel.distance.append((4.95, 1.52, True, 4.96))
    np.testing.assert_allclose(latch_altitude_sensors(tel, 5.0, False, 0.1), [1.5, 1, 1.52, 1])
    stale = 4.96 + ALTITUDE_SENSOR_MAX_AGE_S + 0.01
    np.testing.assert_array_equal(latch_altitude_sensors(tel, stale, False, 0.1), np.zeros(4))
    # lockstep: a sample stamped after the diagram's time is not used yet
    tel.altitude.append((5.0, float("nan"), False, 5.0))     # PX4 without a height
    tel.distance.append((5.0, 0.0, False, 5.0))              # an invalid reading
    np.testing.assert_array_equal(latch_altitude_sensors(tel, 5.0, False, 0.1), np.zeros(4))
    np.testing.assert_allclose(latch_altitude_sensors(tel, 4.97, True, 0.1), [1.5, 1, 1.52, 1])
    # real time: stamped long ago (a peer behind real time) but just arrived: fresh
    late = LinkTelemetry()
    late.distance.append((4.0, 1.6, True, 5.2))
    np.testing.assert_allclose(latch_altitude_sensors(late, 5.3, False, 0.1)[2:4], [1.6, 1])


@pytest.mark.realtime
@pytest.mark.timeout(40)
def test_the_vehicle_ports_show_the_peers_distance_sensor_and_altitude():
    # resting, the body origin is 0.1 m up: a rangefinder reaching down to 5 cm sees it
    scenario = hover_scenario("sensors.rangefinder.min_range=0.05")
    with link_and_peer(scenario) as (link, peer):
        rest = peer.params.rest_height
        latch = LatchConfig(peer.spawn.copy(), 7.0, rest, lambda x, y: 0.0)
        simulator, vehicle = vehicle_on_link(scenario, link, latch)        # never armed
        simulator.Initialize()
        context = vehicle.GetMyContextFromRoot(simulator.get_context())
        seen = collections.defaultdict(list)
        for k in range(1, 31):
            simulator.AdvanceTo(0.5 + 0.05 * k)
            for name in ("barometer", "rangefinder"):
                seen[name].append(vehicle.GetOutputPort(name).Eval(context).copy())
        baro, rng = np.array(seen["barometer"]), np.array(seen["rangefinder"])
        z = peer.true_state()[2]
        assert z == pytest.approx(rest, abs=0.01)
        config = scenario.sensors
        # valid while the 10 Hz messages come (a loaded machine may stall the peer's thread)
        assert np.mean(baro[:, 1]) > 0.9
        assert np.all(baro[baro[:, 1] == 0.0, 0] == 0.0)
        # ~15 ALTITUDE readings in 1.5 s: their mean, plus the drift of 2 s
        assert baro[baro[:, 1] == 1.0, 0].mean() == pytest.approx(
            z, abs=4 * config.barometer.noise_std / 3 + 4 * config.barometer.drift * 2.0)
        assert np.mean(rng[:, 1]) > 0.85                      # and 1 % dropouts
        sigma = config.rangefinder.noise_std + config.rangefinder.noise_per_metre * z
        good = rng[rng[:, 1] == 1.0, 0]
        assert good.mean() == pytest.approx(z, abs=4 * sigma)
        assert np.all(np.abs(good - z) < 6 * sigma + 0.01)       # cm resolution
        peer.stop()                                               # nothing comes any more
        simulator.AdvanceTo(simulator.get_context().get_time() + ALTITUDE_SENSOR_MAX_AGE_S + 0.3)
        for name in ("barometer", "rangefinder"):
            np.testing.assert_array_equal(vehicle.GetOutputPort(name).Eval(context), [0.0, 0.0])
