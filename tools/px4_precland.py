"""PX4's precision landing (navigator `PrecLand`, the AUTO_PRECLAND mode) for tools/fake_px4.py,
as PX4's documentation and its navigator (precland.cpp) describe it. Positions are W (the
peer's world), the target is what LANDING_TARGET (position_valid, MAV_FRAME_LOCAL_NED) last
said; it is valid until PLD_BTOUT after that message.

States (PX4's PrecLandState): start (activation, and after each loss: at most 1 + PLD_MAX_SRCH
starts) -> a valid target seen: horizontal_approach (above the target at the altitude it
began at; within PLD_HACC_RAD on both axes for 2 s: descend; 10 s without: fallback; the
target is lost only once the vehicle is where it was last seen) -> descend_above_target (at
MPC_LAND_SPEED over the newest target) -> done (landed). Lost in the descent (PLD_BTOUT without
a target; within PLD_FAPPR_ALT of it, 0.5 s): start again where it is, or the final approach
(land on the last target) that near it. A start without a target: the opportunistic mode falls
back at once; the required mode (the PRECLAND flight mode) holds its start point for 2 s and
searches: climb to PLD_SRCH_ALT above home; a target seen there: stop within 1 m, settle 1 s,
approach; nothing for PLD_SRCH_TOUT: fallback, a normal landing where it is. PX4 reports the
AUTO_PRECLAND mode in every state (its fallback is no mode change).
"""

import dataclasses

import numpy as np

START_POINT_WAIT_S = 2.0         # at the start point without a target, then search
APPROACH_SETTLE_S = 2.0          # within PLD_HACC_RAD this long before descending
SEARCH_SETTLE_S = 1.0            # a target seen in the search: this long, then approach
APPROACH_TIMEOUT_S = 10.0        # horizontal approach at most this long, then fallback
NEAR_TARGET_TIMEOUT_S = 0.5      # within PLD_FAPPR_ALT of the target, older than this: lost
ACCEPTANCE_RADIUS_M = 10.0       # NAV_ACC_RAD's default: the start point is reached


@dataclasses.dataclass
class PrecLandParams:
    PLD_BTOUT: float = 5.0       # s without a target measurement: target lost
    PLD_HACC_RAD: float = 0.2    # m: start descending when this close above the target
    PLD_FAPPR_ALT: float = 0.1   # m: lost this close above the target: the final approach
    PLD_SRCH_ALT: float = 10.0   # m above home: search altitude
    PLD_SRCH_TOUT: float = 10.0  # s: search this long, then fall back (0: no search)
    PLD_MAX_SRCH: int = 3        # starts again after a loss before falling back


class PrecLand:
    """One precision landing; `step` gives (position setpoint W, descend speed or 0)."""

    def __init__(self, params: PrecLandParams, land_speed: float, home_z: float,
                 required: bool = True):
        self.p, self.land_speed, self.home_z, self.required = params, land_speed, home_z, required
        self.state = None
        self.starts = 0                     # PX4's _search_cnt
        self.target = None                  # (t, position W) of the newest measurement
        self.fresh = False                  # one arrived since the last step (PX4's "updated")
        self.since = 0.0
        self.reached_at = None              # PX4's _point_reached_time
        self.acquired_at = None             # PX4's _target_acquired_time
        self.hold = None                    # the position setpoint of start, search, fallback
        self.log = []                       # (t, text)

    def on_target(self, t: float, position_W):
        self.target = (t, np.asarray(position_W, dtype=float))
        self.fresh = True

    def visible(self, t: float) -> bool:
        return self.target is not None and t - self.target[0] <= self.p.PLD_BTOUT

    def _go(self, t, state, text=""):
        self.state, self.since, self.reached_at = state, t, None
        self.log.append((round(t, 3), f"precland: {state}" + (f" ({text})" if text else "")))

    def _start(self, t, position, text="") -> bool:
        """PX4's switch_to_state_start: False once the starts are used up."""
        if self.starts > self.p.PLD_MAX_SRCH:
            return False
        self.starts += 1
        self.hold = np.array(position, dtype=float)
        self._go(t, "start", f"{text}; start {self.starts} of {1 + self.p.PLD_MAX_SRCH}"
                 if text else "")
        return True

    def _fallback(self, t, position, text):
        self.hold = np.array(position, dtype=float)
        self._go(t, "fallback", text)

    def _approach(self, t, position, fresh) -> bool:
        """PX4's switch_to_state_horizontal_approach: a new measurement of a valid target."""
        if not (fresh and self.visible(t)):
            return False
        self.hold = np.array(position, dtype=float)      # its z: the approach altitude
        self._go(t, "horizontal_approach")
        return True

    def _above(self, position) -> bool:
        d = np.abs(self.target[1][0:2] - position[0:2])
        return bool(np.all(d < self.p.PLD_HACC_RAD))

    def step(self, t: float, position_W, landed: bool = False):
        """Returns (setpoint W, descend speed m/s: 0 holds the setpoint's altitude)."""
        position = np.asarray(position_W, dtype=float)
        fresh, self.fresh = self.fresh, False
        if self.state is None:                              # PX4's on_activation
            self._start(t, position)
        if landed and self.state != "done":
            self._go(t, "done")
        if self.state == "start":
            if self._approach(t, position, fresh):
                return self.step_approach(t, position, fresh)
            if not self.required:
                self._fallback(t, position, "no target at the start (opportunistic)")
            elif np.linalg.norm(position[0:2] - self.hold[0:2]) < ACCEPTANCE_RADIUS_M:
                self.reached_at = t if self.reached_at is None else self.reached_at
                if t - self.reached_at > START_POINT_WAIT_S:
                    if self.p.PLD_SRCH_TOUT > 0:
                        self.hold[2] = self.home_z + self.p.PLD_SRCH_ALT
                        self.acquired_at = None
                        self._go(t, "search", "climbing to the search altitude")
                    else:
                        self._fallback(t, position, "no target, no search (PLD_SRCH_TOUT 0)")
        if self.state == "horizontal_approach":
            return self.step_approach(t, position, fresh)
        if self.state == "descend_above_target":
            near = self.visible(t) and position[2] - self.target[1][2] < self.p.PLD_FAPPR_ALT
            if (t - self.target[0] < NEAR_TARGET_TIMEOUT_S) if near else self.visible(t):
                return np.array([*self.target[1][0:2], position[2]]), self.land_speed
            if near:
                self.hold = np.array([*self.target[1][0:2], position[2]])
                self._go(t, "final_approach", "target lost near it")
            elif not self._start(t, position, "target lost in the descent"):
                self._fallback(t, position, "target lost, starts used up")
        if self.state == "search":
            if fresh and self.visible(t) and self.acquired_at is None:
                self.acquired_at = t                        # stop climbing, within 1 m
                self.hold[2] = min(position[2] + 1.0, self.hold[2])
            if (self.acquired_at is not None and t - self.acquired_at > SEARCH_SETTLE_S
                    and self._approach(t, position, fresh)):
                return self.step_approach(t, position, fresh)
            if self.state == "search" and t - self.since > self.p.PLD_SRCH_TOUT:
                self._fallback(t, position, "search timed out")
        if self.state in ("final_approach", "fallback"):
            return np.array([*self.hold[0:2], position[2]]), self.land_speed
        if self.state == "done":
            return position, 0.0
        return self.hold.copy(), 0.0

    def step_approach(self, t, position, fresh):
        """horizontal_approach: above the (last seen) target at the approach altitude."""
        if self._above(position) and not self.visible(t):
            # Where it was last seen and it is not there: start again where we are.
            if not self._start(t, position, "target lost in the approach"):
                self._fallback(t, position, "target lost, starts used up")
            return self.step(t, position)
        if fresh and self._above(position):
            self.reached_at = t if self.reached_at is None else self.reached_at
            if t - self.reached_at > APPROACH_SETTLE_S:
                self._go(t, "descend_above_target")
                return np.array([*self.target[1][0:2], position[2]]), self.land_speed
        if t - self.since > APPROACH_TIMEOUT_S:
            self._fallback(t, position, "horizontal approach took too long")
            return np.array([*self.hold[0:2], position[2]]), self.land_speed
        return np.array([*self.target[1][0:2], self.hold[2]]), 0.0
