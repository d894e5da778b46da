"""The fixed-rate setpoint sender: it streams the diagram's newest setpoint whatever the diagram
is doing, and hands the vehicle to PX4 when the diagram stalls past stall_handover_s. The
clock the sender judges ages by is a fake one: nothing here depends on how fast the test
machine is."""

import threading
import time

import pytest

from vioquad_drake.config.mavlink_config import MavlinkConfig
from vioquad_drake.hardware.mavlink_link import Telemetry, mavlink
from vioquad_drake.hardware.setpoint_sender import Offer, SetpointSender, sender_step

CFG = MavlinkConfig()          # stall_handover_s 0.7 s, below PX4's COM_OF_LOSS_T of 1 s
HOVER = (0.5, (0.0, 0.0, 0.0))


def test_a_slow_diagram_still_gets_its_newest_setpoint_sent():
    offer = Offer(10.0, HOVER)
    assert sender_step(10.0, offer, True, False, CFG) == "send"
    # 0.5 s without a new offer (a slow plan): PX4 would fly the last setpoint anyway.
    assert sender_step(10.5, offer, True, False, CFG) == "send"
    assert sender_step(10.0, Offer(10.0, None), True, False, CFG) == "withhold"
    assert sender_step(10.0, None, True, False, CFG) == "withhold"


def test_a_stall_past_the_budget_hands_over_once_and_only_in_offboard():
    offer = Offer(10.0, HOVER)
    assert sender_step(10.001 + CFG.stall_handover_s, offer, True, False, CFG) == "handover"
    assert sender_step(10.001 + CFG.stall_handover_s, offer, True, True, CFG) == "withhold"
    # On the ground, not in OFFBOARD: nothing to hand over, and nothing stale goes out.
    assert sender_step(10.001 + CFG.stall_handover_s, offer, False, False, CFG) == "withhold"
    assert CFG.stall_handover_s < 1.0, "must act before PX4's offboard-loss failsafe"


class FakeLink:
    """What the sender uses of MavlinkLink, with a clock the test moves."""

    def __init__(self):
        self.t = 0.0
        self.telemetry = Telemetry(armed=True, mode="offboard")
        self.sent, self.commands, self.events = [], [], []
        self.lock = threading.Lock()

    def now(self):
        return self.t

    def send_setpoint(self, t, thrust, rates):
        with self.lock:
            self.sent.append((t, thrust, tuple(rates)))

    def command(self, command, params, name=""):
        self.commands.append((command, params, name))

    def event(self, text):
        self.events.append(text)

    def wait_sends(self, n, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if len(self.sent) >= n:
                    return list(self.sent)
            time.sleep(0.005)
        pytest.fail(f"the sender sent fewer than {n} setpoints")


@pytest.mark.timeout(30)
def test_the_thread_streams_the_newest_offer_and_hands_over_on_a_stall():
    link = FakeLink()
    sender = SetpointSender(link, CFG).start()
    try:
        sender.offer(0.0, (0.4, (0.0, 0.0, 0.0)))
        first = len(link.wait_sends(3))
        # The diagram is busy: no new offer, the clock moves 0.5 s; the same setpoint goes on.
        link.t = 0.5
        sent = link.wait_sends(first + 3)
        assert all(s[1] == 0.4 for s in sent)
        # A newer offer replaces it; an older one arriving late does not.
        sender.offer(0.6, (0.6, (0.1, 0.0, 0.0)))
        sender.offer(0.55, (0.9, (0.0, 0.0, 0.0)))
        n = len(link.sent)
        sent = link.wait_sends(n + 3)
        assert sent[-1][0:2] == (0.6, 0.6) and all(s[1] != 0.9 for s in sent)
        # The diagram stalls: at stall_handover_s the sender asks PX4 to hold, says so, and
        # stops sending.
        link.t = 0.6 + CFG.stall_handover_s + 0.01
        deadline = time.monotonic() + 10.0
        while not link.commands and time.monotonic() < deadline:
            time.sleep(0.005)
        command, params, name = link.commands[0]
        assert command == mavlink.MAV_CMD_DO_SET_MODE and name == "hold (handover)"
        assert len(sender.handovers) == 1 and "handed over to PX4 (hold)" in link.events[-1]
        n = len(link.sent)
        time.sleep(0.1)
        assert len(link.sent) == n and len(link.commands) == 1
    finally:
        sender.stop()
