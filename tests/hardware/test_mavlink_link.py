"""The receive thread's sleep: it must never spin (a spinning thread holds the GIL against the
simulator's Python callbacks, which stalled lockstep flights)."""

import pytest

from vioquad_drake.config.scenario import MavlinkConfig
from vioquad_drake.hardware.mavlink_link import MavlinkLink, receive_wait


def test_receive_wait_ignores_a_stale_timesync_deadline_when_timesync_is_off():
    now = 100.0
    # Lockstep: TIMESYNC is never sent, so its deadline stays where it started, in the past.
    assert receive_wait(now, now + 0.5, now - 50.0, now + 1.0, timesync_on=False) == 0.02
    # Real time: a due TIMESYNC is sent at once.
    assert receive_wait(now, now + 0.5, now - 0.001, now + 3.0, timesync_on=True) == 0.0


def test_receive_wait_is_the_nearest_deadline_capped_at_20_ms():
    now = 5.0
    assert abs(receive_wait(now, now + 0.004, now + 0.1, now + 1.0, True) - 0.004) < 1e-12
    assert receive_wait(now, now + 1.0, now + 0.2, now + 3.0, True) == 0.02


def test_a_setpoint_older_than_max_age_when_it_would_go_out_is_dropped():
    import socket

    from vioquad_drake.hardware.mavlink_link import open_connection
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    receiver = open_connection(f"udpin:127.0.0.1:{port}", 1, 1)
    link = MavlinkLink(MavlinkConfig(), url=f"udpout:127.0.0.1:{port}")
    try:
        now = link.now()
        assert not link.send_setpoint(now - 0.25, 0.5, (0.0, 0.0, 0.0), max_age=0.2)
        assert not link.send_setpoint(now, float("nan"), (0.0, 0.0, 0.0), max_age=0.2)
        assert link.send_setpoint(link.now() - 0.1, 0.5, (0.1, 0.0, 0.0), max_age=0.2)
        msg = receiver.recv_match(type="SET_ATTITUDE_TARGET", blocking=True, timeout=5.0)
        assert msg is not None and msg.body_roll_rate == pytest.approx(0.1)
        assert receiver.recv_match(type="SET_ATTITUDE_TARGET", blocking=True, timeout=0.3) is None
        assert len(link.setpoint_ages) == 1 and 0.1 <= link.setpoint_ages[0] <= 0.2
    finally:
        link.conn.close()
        receiver.close()
