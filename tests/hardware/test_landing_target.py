"""The pad estimate to PX4 as LANDING_TARGET, as PX4's receiver reads it (position_valid, the
absolute position in MAV_FRAME_LOCAL_NED), and a landing handed to PX4's precision landing."""

import time
import types

import numpy as np
import pytest

from tests.hardware.test_odometry_covariance import free_port
from vioquad_drake._data.tools.px4_commander import Commander, Px4Params
from vioquad_drake.config.scenario import MavlinkConfig
from vioquad_drake.hardware.mavlink_link import MavlinkLink, mavlink, open_connection
from vioquad_drake.hardware.mavlink_vehicle import COMMANDS, landing_target_ned


def test_landing_target_in_px4s_local_frame_through_pymavlink():
    # Pad centre at W (2, 3, 0.1) (ENU); PX4's origin where the vehicle rested, (0, 0, 0.2):
    # 3 m north, 2 m east, 0.1 m below it.
    p_N = landing_target_ned([2.0, 3.0, 0.1], [0.0, 0.0, 0.2])
    np.testing.assert_allclose(p_N, [3.0, 2.0, 0.1])
    port = free_port()
    receiver = open_connection(f"udpin:127.0.0.1:{port}", 1, 1)
    link = MavlinkLink(MavlinkConfig(), url=f"udpout:127.0.0.1:{port}")
    try:
        link.send_landing_target(2.5, p_N, [1.0, 0.0, 0.0, 0.0])
        msg, deadline = None, time.monotonic() + 5.0
        while msg is None and time.monotonic() < deadline:
            msg = receiver.recv_match(type="LANDING_TARGET", blocking=True, timeout=0.5)
        assert msg is not None
        assert msg.position_valid == 1 and msg.frame == mavlink.MAV_FRAME_LOCAL_NED
        assert msg.time_usec == 2_500_000
        np.testing.assert_allclose([msg.x, msg.y, msg.z], [3.0, 2.0, 0.1], atol=1e-6)
    finally:
        link.conn.close()
        receiver.close()


def _command(commander, command, params, t=1.0):
    msg = types.SimpleNamespace(command=command, **{f"param{i + 1}": p
                                                    for i, p in enumerate(params)})
    return commander.handle_command(t, msg)


@pytest.mark.parametrize("name, mode", [("land", "land"), ("precland", "precland")])
def test_a_landing_handed_to_px4_is_land_or_its_precision_landing(name, mode):
    """`precland` is the PRECLAND flight mode (DO_SET_MODE AUTO / PRECLAND), which PX4 (the
    peer's commander) flies in the required mode."""
    commander = Commander(Px4Params(), thrust_map=None, gains=None, rest_height=0.1)
    assert _command(commander, *COMMANDS[name]) == mavlink.MAV_RESULT_ACCEPTED
    assert commander.mode == mode
    if mode == "precland":
        assert commander.precland.required


def test_nav_land_with_a_precision_land_mode_is_a_normal_landing_as_px4s_commander_has_it():
    """PX4's commander takes MAV_CMD_NAV_LAND as AUTO_LAND ("Landing at current position");
    PRECISION_LAND_MODE (param2) is read from mission items only."""
    commander = Commander(Px4Params(), thrust_map=None, gains=None, rest_height=0.1)
    nan = float("nan")
    assert _command(commander, mavlink.MAV_CMD_NAV_LAND,
                    (0.0, 2.0, 0.0, nan, nan, nan, nan)) == mavlink.MAV_RESULT_ACCEPTED
    assert commander.mode == "land" and commander.precland is None


def test_precland_is_refused_without_a_local_position():
    """PX4's mode requirements: AUTO_PRECLAND needs a local position."""
    commander = Commander(Px4Params(), thrust_map=None, gains=None, rest_height=0.1)
    commander.local_position_ok = False
    assert (_command(commander, *COMMANDS["precland"])
            == mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
    assert commander.mode == "hold" and "precland refused" in commander.log[-1][1]
