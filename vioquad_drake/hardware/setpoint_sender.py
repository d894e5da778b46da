"""The fixed-rate setpoint stream of a real-time flight, independent of the diagram.

The diagram's offboard policy offers its newest setpoint (or none) with the flight-clock time it
was computed for; a thread sends the newest offer at `setpoint_rate_hz`, whatever the diagram is
doing (a slow plan, a VIO keyframe, a loaded CPU). What it sends is decided by `sender_step`:

- the newest offer is younger than `stall_handover_s`: send it (again, if the diagram is slow:
  PX4 would fly the last setpoint anyway, and the stream stays above its 2 Hz);
- an offer of nothing (the policy withholds: link down, no fresh control): send nothing;
- the diagram has offered nothing new for `stall_handover_s` while PX4 is in OFFBOARD: hand the
  vehicle to the autopilot (`stall_handover_mode`: hold or land), say so and stop sending the
  stale setpoint, before PX4's own offboard-loss failsafe (COM_OF_LOSS_T, 1 s by default) would act.
  `stall_handover_s` must be below COM_OF_LOSS_T.

The thread asks for a higher scheduling priority (nice -10, where permitted): it is the one
part that must run on time; the diagram behind it may lag and skip ahead (`stack.fly`).

In lockstep there is no wall clock to keep up with: the diagram sends itself (deterministic).
"""

import dataclasses
import os
import threading
import time

import numpy as np

from vioquad_drake.hardware.mavlink_link import mavlink
from vioquad_drake.hardware.px4_modes import MAIN_AUTO, SUB_AUTO_LOITER

HANDOVER_COMMANDS = {   # stall_handover_mode -> (MAV_CMD, params)
    "hold": (mavlink.MAV_CMD_DO_SET_MODE,
             (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAIN_AUTO, SUB_AUTO_LOITER)),
    "land": (mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, float("nan"), float("nan"),
                                        float("nan"), float("nan"))),
}


@dataclasses.dataclass(frozen=True)
class Offer:
    stamp: float                          # the flight clock the diagram computed it for
    setpoint: tuple | None                # (thrust [0, 1], rates FRD) or None: send nothing


def sender_step(now: float, offer: Offer | None, offboard_armed: bool, handed_over: bool,
                config) -> str:
    """"send", "withhold" or "handover" for the newest offer at `now` (pure)."""
    if offer is None:
        return "withhold"
    if now - offer.stamp >= config.stall_handover_s:
        return "handover" if offboard_armed and not handed_over else "withhold"
    return "send" if offer.setpoint is not None else "withhold"


class SetpointSender:
    """The sending thread over a started MavlinkLink (real time only)."""

    def __init__(self, link, config):
        self.link, self.config = link, config
        self._lock = threading.Lock()
        self._offer = None
        self.handovers = []                  # (flight clock, text)
        self._handed_over = False
        self._running = False
        self._thread = None

    def offer(self, stamp: float, setpoint):
        """The diagram's newest setpoint for flight time `stamp` ((thrust, rates) or None)."""
        with self._lock:
            if self._offer is None or stamp >= self._offer.stamp:
                self._offer = Offer(float(stamp), None if setpoint is None else
                                    (float(setpoint[0]), tuple(float(r) for r in setpoint[1])))

    def start(self):
        self._running = True
        self._thread = threading.Thread(target=self._run, name="setpoint-sender", daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _offboard_armed(self) -> bool:
        tel = self.link.telemetry
        return bool(tel.armed and tel.mode == "offboard")

    def _run(self):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), -10)
        except (OSError, AttributeError) as e:
            self.link.event(f"setpoint sender: normal priority ({e.__class__.__name__})")
        period = 1.0 / self.config.setpoint_rate_hz
        next_send = time.monotonic()
        while self._running:
            with self._lock:
                offer = self._offer
            now = self.link.now()
            offboard = self._offboard_armed()
            if not offboard:
                self._handed_over = False        # a new OFFBOARD episode may hand over again
            decision = sender_step(now, offer, offboard, self._handed_over, self.config)
            if decision == "handover":
                self._hand_over(now - offer.stamp)
            elif decision == "send":
                thrust, rates = offer.setpoint
                self.link.send_setpoint(offer.stamp, thrust, rates)
            # A fixed grid: a late wake-up sends at once, and never sends a burst to catch up.
            next_send += period
            wait = next_send - time.monotonic()
            if wait < -period:
                next_send = time.monotonic() + period
                wait = period
            time.sleep(max(wait, 0.0))

    def _hand_over(self, age: float):
        self._handed_over = True
        mode = self.config.stall_handover_mode
        command, params = HANDOVER_COMMANDS[mode]
        text = (f"the diagram is {age:.2f} s behind (stall_handover_s "
                f"{self.config.stall_handover_s:g}): handed over to PX4 ({mode})")
        self.handovers.append((round(self.link.now(), 3), text))
        self.link.event(text)
        self.link.command(command, params, name=f"{mode} (handover)")


def setpoint_stream_figures(sent) -> dict:
    """The stream as PX4 saw it (the sends on PX4's clock: the wall clock in real time, the
    simulated one in lockstep, where the wall clock says nothing PX4 sees): mean rate, the
    lowest rate over any 1 s window and the longest gap."""
    sent = np.asarray(sent, dtype=float)
    if len(sent) < 2:
        return {"setpoint_rate_hz": None, "setpoint_rate_min_1s_hz": None,
                "setpoint_gap_max_s": None}
    in_window = np.searchsorted(sent, sent + 1.0) - np.arange(len(sent))
    full = sent + 1.0 <= sent[-1]
    return {"setpoint_rate_hz": float((len(sent) - 1) / (sent[-1] - sent[0])),
            "setpoint_rate_min_1s_hz": float(np.min(in_window[full])) if np.any(full) else None,
            "setpoint_gap_max_s": float(np.max(np.diff(sent)))}
