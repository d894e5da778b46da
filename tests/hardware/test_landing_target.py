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


@pytest.mark.parametrize("name, mode", [("land", "land"), ("precland", "precland")])
def test_a_landing_handed_to_px4_is_land_or_its_precision_landing(name, mode):
    """land_mode precland sends NAV_LAND with PRECISION_LAND_MODE 2 (required), which PX4
    (the peer's commander) flies as AUTO_PRECLAND."""
    command, params = COMMANDS[name]
    commander = Commander(Px4Params(), thrust_map=None, gains=None, rest_height=0.1)
    msg = types.SimpleNamespace(command=command, **{f"param{i + 1}": p
                                                    for i, p in enumerate(params)})
    assert commander.handle_command(1.0, msg) == mavlink.MAV_RESULT_ACCEPTED
    assert commander.mode == mode
    if mode == "precland":
        assert commander.precland.required
