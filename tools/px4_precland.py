"""PX4's precision landing (navigator `PrecLand`, the AUTO_PRECLAND mode) for tools/fake_px4.py,
as PX4's documentation and parameters describe it. Positions are W (the peer's world), the
target is what LANDING_TARGET (position_valid, MAV_FRAME_LOCAL_NED) last said.

Phases: start -> horizontal_approach (to above the target at the current altitude; once within
PLD_HACC_RAD for 2 s) -> descend_above_target (at MPC_LAND_SPEED, tracking the target) -> done.
A target is visible while LANDING_TARGET keeps coming: older than PLD_BTOUT it is lost. Lost
during the descent below PLD_FAPPR_ALT: final_approach (land without horizontal positioning);
higher up, or lost in the approach: start again, which in the required mode (the PRECLAND
flight mode) is a search: climb to PLD_SRCH_ALT above home and wait up to PLD_SRCH_TOUT for the
target; at most PLD_MAX_SRCH searches, then fallback (a normal landing where it is). In the
opportunistic mode (a land command asking for precision landing) a missing target at the start
is a normal landing at once.
"""

import dataclasses
import math

import numpy as np

APPROACH_SETTLE_S = 2.0          # PX4 hovers this long within PLD_HACC_RAD before descending


@dataclasses.dataclass
class PrecLandParams:
    PLD_BTOUT: float = 5.0       # s without a target measurement: target lost
    PLD_HACC_RAD: float = 0.2    # m: start descending when this close above the target
    PLD_FAPPR_ALT: float = 0.1   # m: below this a lost target still allows the final approach
    PLD_SRCH_ALT: float = 10.0   # m above home: search altitude
    PLD_SRCH_TOUT: float = 10.0  # s: search this long, then fall back
    PLD_MAX_SRCH: int = 3        # searches before falling back


class PrecLand:
    """One precision landing; `step` gives (position setpoint W, descend speed or 0)."""

    def __init__(self, params: PrecLandParams, land_speed: float, home_z: float,
                 required: bool = True):
        self.p, self.land_speed, self.home_z, self.required = params, land_speed, home_z, required
        self.state = "start"
        self.target = None                  # (t, position W)
        self.searches = 0
        self.since = 0.0
        self.reached_at = None
        self.hold = None                    # position held in search / approach altitude
        self.log = []                       # (t, text)

    def on_target(self, t: float, position_W):
        self.target = (t, np.asarray(position_W, dtype=float))

    def visible(self, t: float) -> bool:
        return self.target is not None and t - self.target[0] <= self.p.PLD_BTOUT

    def _go(self, t, state, text=""):
        if state != self.state:
            self.state, self.since, self.reached_at = state, t, None
            self.log.append((round(t, 3), f"precland: {state}" + (f" ({text})" if text else "")))

    def _start(self, t, position):
        """PX4's switch_to_state_start: approach a visible target, else search (required) or
        fall back (opportunistic)."""
        self.hold = np.array(position, dtype=float)
        if self.visible(t):
            self._go(t, "horizontal_approach")
        elif self.required and self.searches < self.p.PLD_MAX_SRCH:
            self.searches += 1
            self.hold[2] = self.home_z + self.p.PLD_SRCH_ALT
            self._go(t, "search", f"{self.searches} of {self.p.PLD_MAX_SRCH}")
        else:
            self._go(t, "fallback", "no target" if self.required or self.searches else
                     "no target at the start (opportunistic)")

    def step(self, t: float, position_W, height: float):
        """`height`: above the ground under the vehicle (the land detector's). Returns
        (setpoint W, descend speed m/s: 0 holds the setpoint's altitude)."""
        position = np.asarray(position_W, dtype=float)
        if self.state == "start":
            self._start(t, position)
        if self.state == "horizontal_approach":
            if not self.visible(t):
                self._start(t, position)
            else:
                target = np.array([*self.target[1][0:2], self.hold[2]])
                close = np.linalg.norm(position[0:2] - target[0:2]) <= self.p.PLD_HACC_RAD
                self.reached_at = (self.reached_at or t) if close else None
                if self.reached_at is not None and t - self.reached_at >= APPROACH_SETTLE_S:
                    self._go(t, "descend_above_target")
                else:
                    return target, 0.0
        if self.state == "descend_above_target":
            if self.visible(t):
                return np.array([*self.target[1][0:2], position[2]]), self.land_speed
            if height < self.p.PLD_FAPPR_ALT:
                self.hold = position.copy()
                self._go(t, "final_approach", "target lost near the ground")
            else:
                self._go(t, "start", "target lost")
                self._start(t, position)
        if self.state == "search":
            if self.visible(t):
                self._go(t, "horizontal_approach", "target found")
                self.hold = np.array([*position[0:2], position[2]])
                return self.step(t, position, height)
            if t - self.since > self.p.PLD_SRCH_TOUT:
                self._go(t, "fallback", "search timed out")
            else:
                return self.hold, 0.0
        if self.state in ("final_approach", "fallback"):
            if self.hold is None or not math.isfinite(self.hold[0]):
                self.hold = position.copy()
            return np.array([*self.hold[0:2], position[2]]), self.land_speed
        return position, 0.0
