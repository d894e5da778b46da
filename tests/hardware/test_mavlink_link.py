"""The receive thread's sleep: it must never spin (a spinning thread holds the GIL against the
simulator's Python callbacks, which stalled lockstep flights)."""

from vioquad_drake.hardware.mavlink_link import receive_wait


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
