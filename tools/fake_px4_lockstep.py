"""The fake PX4 peer's lockstep protocol (tools/fake_px4.py's `FakePx4` inherits it).

Lockstep (--lockstep): the peer's simulated clock drives the diagram, as PX4 SITL's lockstep
does with its simulator (PX4 never offers lockstep to an offboard client: this protocol is the
project's own, announced with a NAMED_VALUE_INT "VQLOCKSTEP" beside every heartbeat).
Every `--sync` seconds of simulated time it sends SYSTEM_TIME and waits until the
interface answers with a SYSTEM_TIME at least as late (the interface has run its diagram up to
there). It waits as long as the interface is alive (any message from it); after
`--lockstep-timeout` s of wall time with nothing it runs free in real time (so the failsafes
still act when the interface is gone) until it hears from it again, then waits once more; the
10 s default allows for a heartbeat thread starved while a loaded machine builds the diagram.
"""

import time


class LockstepPeer:
    """The peer's clock and its waits for the interface. Uses the peer's `t`, `lockstep`,
    `free_running`, `_anchor`, `_free_since`, `onboard_time`, `onboard_rx_wall`,
    `lockstep_timeout`, `_running`, `conn` and its `_receive`, `_send_heartbeat`, `_send_msg`,
    `say`."""

    def clock(self) -> float:
        """PX4's clock: simulated time in lockstep, else continuous wall time since start."""
        if self.lockstep and not self.free_running or self._anchor is None:
            return self.t
        return time.monotonic() - self._anchor

    def _pace(self):
        if self.lockstep and not self.free_running:
            return
        ahead = self._anchor + self.t - time.monotonic()
        if ahead > 0:
            self._receive(ahead)
        elif ahead < -0.5:                 # far behind (a slow machine): do not sprint
            self._anchor = time.monotonic() - self.t

    def _await_first_contact(self):
        next_beat = 0.0
        while self._running and self.onboard_time is None:
            if time.monotonic() >= next_beat:
                self._send_heartbeat()
                self._send_msg(self.conn.mav.system_time_send, int(time.time() * 1e6), 0)
                next_beat = time.monotonic() + 0.5
            self._receive(0.05)

    def _await_sync(self):
        """Wait for the interface to catch up. A slow interface (rendering, VIO) is waited for
        as long as it is alive (its heartbeats, sent by its receive thread, keep coming); after
        `lockstep_timeout` s without any message from it the peer runs free."""
        target_ms = int(round(self.t * 1e3))
        next_beat = time.monotonic() + 1.0
        while self._running:
            if self.onboard_time is not None and self.onboard_time >= target_ms:
                if self.free_running:
                    self.say("lockstep resumed")
                self.free_running = False
                return
            if self.free_running:
                if self.onboard_rx_wall <= self._free_since:
                    self._pace()
                    return
                # It speaks again (it was starved, not gone): wait for it to catch up.
                self.say("lockstep: the interface is back, waiting for it")
                self.free_running = False
            if time.monotonic() - self.onboard_rx_wall > self.lockstep_timeout:
                self.say(f"lockstep: nothing from the interface for {self.lockstep_timeout:g} s,"
                         " running free")
                self.free_running = True
                self._free_since = time.monotonic()
                self._anchor = time.monotonic() - self.t
                return
            if time.monotonic() >= next_beat:      # we are alive too, while we wait
                self._send_heartbeat()
                next_beat = time.monotonic() + 1.0
            self._receive(0.01)
