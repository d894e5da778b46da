"""vehicle_command's LAND_PRECISION (the mission's px4_precland) in the offboard policy: PX4's
PRECLAND is asked for (not NAV_LAND), again after a refusal, never again once PX4 has left it;
setpoints stay finite for an OFFBOARD that refused."""

import numpy as np

from tests.hardware.test_mavlink_vehicle import CFG, HOVER, flying_state, step, view
from vioquad_drake.core.port_types import LAND_PRECISION

PRECLAND = [1.0, 1.0, LAND_PRECISION]
AIR = dict(armed=True, landed=False)


def test_a_precision_landing_asks_for_precland_until_px4_is_in_it():
    s, out = step(flying_state(), view(1.0, mode="offboard", **AIR), PRECLAND)
    assert s.phase == "landing" and out.requests == ["precland"]
    s, out = step(s, view(1.02, mode="offboard", pending={"precland"}, **AIR), PRECLAND)
    assert out.requests == []                                # waiting for the ACK
    # Refused (TEMPORARILY_REJECTED: no longer pending, still OFFBOARD): the controller's
    # setpoints go on, and PRECLAND is asked again after the retry interval only.
    s, out = step(s, view(1.1, mode="offboard", **AIR), PRECLAND)
    assert out.requests == [] and np.all(np.isfinite(out.setpoint))
    np.testing.assert_array_equal(out.setpoint, HOVER)
    s, out = step(s, view(1.0 + CFG.command_retry_interval_s + 0.01, mode="offboard", **AIR),
                  PRECLAND)
    assert out.requests == ["precland"]


def test_once_px4_has_left_precland_it_is_not_asked_again():
    s, _ = step(flying_state(), view(1.0, mode="offboard", **AIR), PRECLAND)
    requests, events = [], []
    for k, mode in enumerate(["precland"] * 20 + ["land"] * 100):
        s, out = step(s, view(1.1 + 0.05 * k, mode=mode, **AIR), PRECLAND)
        requests += out.requests
        events += out.events
    assert requests == []
    assert events == ["autopilot left precland for land: not asked again"]
    # Landed: motors off (the mission's arm falls) is a disarm.
    s, out = step(s, view(8.0, mode="land", armed=True, landed=True), [0.0, 1.0, LAND_PRECISION])
    assert out.requests == ["disarm"]


def test_land_mode_precland_still_asks_land_for_the_autopilots_own_landing():
    """LAND_AUTOPILOT (autopilot_land, low battery) is the policy's "land" request, which the
    vehicle sends as vehicle.mavlink.land_mode says."""
    s, out = step(flying_state(), view(1.0, mode="offboard", **AIR), [1.0, 1.0, 1.0])
    assert out.requests == ["land"]
