"""Lockstep is the project peer's own protocol: selected explicitly, announced by the peer
(NAMED_VALUE_INT VQLOCKSTEP), refused against anything that does not announce it (PX4 SITL
never offers lockstep to an offboard client), and a lockstep peer is refused in real time.
And the stall handover must come before PX4's COM_OF_LOSS_T, read from the autopilot."""

import pytest

from vioquad_drake.core.errors import LinkError
from vioquad_drake.stack.fly import check_lockstep_protocol

from tests.px4_peer_harness import link_and_peer

pytestmark = pytest.mark.realtime      # the peer and the link in real time


@pytest.mark.timeout(60)
def test_lockstep_with_the_peer_that_announces_it():
    with link_and_peer(lockstep=True) as (link, peer):
        check_lockstep_protocol(link, lockstep=True)
        assert link.lockstep_announced


@pytest.mark.timeout(60)
def test_lockstep_is_refused_against_an_autopilot_that_does_not_announce_it():
    with link_and_peer(lockstep=False) as (link, peer):     # as PX4 SITL: real time, silent
        link.lockstep = True
        with pytest.raises(LinkError, match="vehicle.mavlink.lockstep.*does not announce"):
            check_lockstep_protocol(link, lockstep=True, wait_s=1.5)


@pytest.mark.timeout(60)
def test_real_time_is_refused_against_a_lockstep_peer():
    with link_and_peer(lockstep=True) as (link, peer):
        check_lockstep_protocol(link, lockstep=True)
        link.lockstep = False
        with pytest.raises(LinkError, match="runs the project's lockstep protocol"):
            check_lockstep_protocol(link, lockstep=False)


@pytest.mark.timeout(60)
def test_a_stall_handover_later_than_px4s_offboard_loss_failsafe_is_refused():
    from vioquad_drake.stack.fly import check_handover_budget
    from tests.px4_peer_harness import Px4Params
    with link_and_peer(peer_kwargs={"params": Px4Params(COM_OF_LOSS_T=0.5)}) as (link, peer):
        with pytest.raises(LinkError, match=r"stall_handover_s': 0.7 s .*COM_OF_LOSS_T \(0.5 s\)"):
            check_handover_budget(link, link.config)
    with link_and_peer() as (link, peer):                  # PX4's default, 1 s: fine
        check_handover_budget(link, link.config)
        assert link.params["COM_OF_LOSS_T"] == 1.0


@pytest.mark.timeout(60)
def test_in_real_time_the_autopilots_clock_is_followed_through_timesync():
    """The peer's clock starts at its own boot; the link's TIMESYNC offset must be the true
    one (both clocks are readable in this process) to within the round trip it measured, and
    telemetry stamps map onto our clock with it."""
    from tests.px4_peer_harness import wait_for
    with link_and_peer() as (link, peer):
        anchor = peer._anchor
        link.timesync.clear()
        assert wait_for(lambda: len(link.timesync) >= 5, 20.0)
        if peer._anchor != anchor:
            pytest.skip("the peer fell behind real time and moved its clock (a loaded machine)")
        true_offset = link._boot - peer._anchor          # autopilot clock - ours
        worst_rtt = max(rtt for rtt, _ in link.timesync[-20:])
        assert abs(link.clock_offset - true_offset) <= worst_rtt / 2 + 1e-3
        t_autopilot = peer.clock()
        assert abs(link.to_ours(t_autopilot, arrival=0.0) - (t_autopilot - true_offset)) \
            <= worst_rtt / 2 + 1e-3


@pytest.mark.timeout(60)
def test_a_peer_that_ran_free_waits_again_once_the_interface_speaks():
    """An interface starved for longer than --lockstep-timeout (a loaded machine building its
    diagram) is not gone: when it speaks again the peer stops and waits for it to catch up,
    instead of running ahead in real time for the rest of the flight."""
    import time

    from vioquad_drake.hardware.mavlink_common import local_port, open_connection
    from tests.px4_peer_harness import FakePx4, hover_scenario, wait_for
    onboard = open_connection("udpin:127.0.0.1:0", 1, 191)       # a raw, silent interface
    peer = FakePx4(hover_scenario(), url=f"udpout:127.0.0.1:{local_port(onboard)}",
                   lockstep=True, lockstep_timeout=1.0).start()
    try:
        assert onboard.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0) is not None
        onboard.mav.system_time_send(0, 0)               # first contact, then silence
        assert wait_for(lambda: peer.free_running, 5.0)
        assert wait_for(lambda: peer.t > 0.3, 5.0)       # free: its clock runs on
        onboard.mav.heartbeat_send(18, 8, 0, 0, 0)       # alive again, still at t = 0
        assert wait_for(lambda: not peer.free_running, 2.0)
        held = peer.t
        time.sleep(0.4)                                  # well inside the 1 s timeout
        assert peer.t - held <= 0.011                   # waiting for the interface
        onboard.mav.system_time_send(0, int((held + 0.2) * 1e3))
        assert wait_for(lambda: peer.t >= held + 0.19, 5.0)
    finally:
        peer.stop()
        onboard.close()
