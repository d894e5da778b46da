"""What `MavlinkVehicle` asks of PX4, as a pure step: `vehicle_command` [arm, offboard, land] and
the autopilot's state in, one setpoint and COMMAND_LONG requests out.

Phases: idle -> entering (OFFBOARD after `offboard_min_stream_s` of streaming, then ARM) ->
flying -> motors_off (zero thrust until PX4's land detector says landed, then DISARM: PX4
refuses an in-air disarm, and zero thrust is idle, not off) -> idle. `land` (or low battery)
sends NAV_LAND, which takes PX4 out of OFFBOARD; PX4 lands and disarms itself, and OFFBOARD is
not asked for again while land is held (the landing phase asks for nothing else). A land of
LAND_PRECISION asks for PRECLAND (DO_SET_MODE) until PX4 reports it, and never again once PX4
has left it (a pilot or a failsafe took over; PX4's own fallback stays in PRECLAND). If PX4
leaves OFFBOARD on its own (RC takeover, failsafe) the watchdog reports it and the phase is
`lost`: nothing asks for OFFBOARD again unless the offboard request rises again. Arming
needs a rising edge of the arm request, so a vehicle that PX4 disarmed (after a failsafe
landing) is never re-armed by a held request.
Setpoints stop when the link is down or the controller's output is older than
`setpoint_timeout_s`, so that PX4's own offboard-loss failsafe acts.
"""

import dataclasses
import math

import numpy as np


@dataclasses.dataclass
class PolicyState:
    phase: str = "idle"                  # idle, entering, flying, motors_off, landing, lost
    last_request: dict = dataclasses.field(default_factory=dict)   # name -> flight clock
    previous_command: tuple = (0.0, 0.0, 0.0)
    phase_since: float = 0.0
    low_battery: bool = False
    precland_seen: bool = False          # PX4 reported PRECLAND in this landing
    precland_left: bool = False          # ... and then another mode


@dataclasses.dataclass
class AutopilotView:
    """What the policy knows of the autopilot at `now` (the flight clock)."""
    now: float
    link_ok: bool
    armed: bool
    mode: str
    landed: bool
    battery_v: float
    streaming_for: float = 0.0           # s of setpoints sent without a PX4-visible gap
    height: float = 0.0                  # PX4's estimate, above the highest landing surface
    pending: frozenset = frozenset()     # names of commands waiting for their ACK


@dataclasses.dataclass
class PolicyOutput:
    setpoint: np.ndarray | None = None   # [tau, omega_B FLU] to send, or None
    requests: list = dataclasses.field(default_factory=list)   # "offboard" "arm" "disarm" "land"
    #                                                               "precland"
    events: list = dataclasses.field(default_factory=list)


def policy_step(state: PolicyState, view: AutopilotView, command, control, control_time: float,
                config) -> tuple:
    """One step; returns (new PolicyState, PolicyOutput). Pure: `state` is not modified."""
    s = dataclasses.replace(state, last_request=dict(state.last_request))
    out = PolicyOutput()
    now = view.now
    arm_req, off_req, land_req = (bool(c > 0.5) for c in command)
    precision = bool(command[2] > 1.5)            # LAND_PRECISION
    prev_arm, prev_off, _ = (bool(c > 0.5) for c in state.previous_command)
    s.previous_command = tuple(float(c) for c in command)

    def go(phase, text=None):
        if phase != s.phase:
            s.phase, s.phase_since = phase, now
            if text:
                out.events.append(text)

    def request(name):
        if name in view.pending:
            return
        if now - s.last_request.get(name, -math.inf) < config.command_retry_interval_s:
            return
        s.last_request[name] = now
        out.requests.append(name)

    if not view.link_ok:
        return s, out                     # no setpoints and no commands into a dead link

    low = (config.low_battery_v > 0 and math.isfinite(view.battery_v)
           and view.battery_v < config.low_battery_v)
    if low and not s.low_battery:
        s.low_battery = True
        out.events.append(f"battery {view.battery_v:.2f} V below {config.low_battery_v:.2f} V")

    if not view.armed:
        if s.phase in ("flying", "motors_off", "landing", "lost"):
            go("idle", None if view.landed else "autopilot disarmed in flight")
        if s.phase == "idle" and arm_req and not prev_arm:
            go("entering")
        if s.phase == "entering":
            if not arm_req:
                go("idle")
            elif s.low_battery:
                go("idle", "arming refused: low battery")
            elif off_req and view.mode != "offboard":
                if view.streaming_for >= config.offboard_min_stream_s:
                    request("offboard")
            else:
                request("arm")
    else:
        if s.phase == "idle" and arm_req and not prev_arm:
            go("entering")                 # armed by someone else: take it over on a request
        if s.phase == "flying":
            if not arm_req and view.height > config.motors_off_max_height:
                # Idle thrust this high up would drop the vehicle: let PX4 land it instead.
                go("landing", f"motors off asked {view.height:.2f} m above the ground: "
                              "landing with PX4")
            elif not arm_req:
                go("motors_off")
            elif land_req or s.low_battery:
                go("landing", "landing requested" if land_req else "low battery: landing")
            elif off_req and view.mode != "offboard":
                go("lost", f"autopilot left offboard for {view.mode}")
        if s.phase == "lost":
            if land_req or s.low_battery:
                go("landing")
            elif not arm_req:
                go("landing" if not view.landed else "motors_off")
            elif off_req and not prev_off:
                go("entering")
        if s.phase == "entering":
            if not arm_req:
                go("motors_off")
            elif land_req or s.low_battery:
                go("landing")              # armed and asked to land: not into OFFBOARD first
            elif off_req and view.mode != "offboard":
                if view.streaming_for >= config.offboard_min_stream_s:
                    request("offboard")
            else:
                go("flying")
        if s.phase == "motors_off":
            if view.landed:
                request("disarm")
            elif now - s.phase_since > config.motors_off_land_timeout_s:
                go("landing", "not landed after motors off: landing")
        if s.phase == "landing":
            if view.landed and not arm_req:
                request("disarm")
            elif precision:
                _precision_landing(s, view, out, request)
            elif view.mode not in ("land", "precland"):
                request("land")

    # Stream while the controller's output is fresh; idle thrust once motors are off.
    fresh = now - control_time <= config.setpoint_timeout_s and bool(np.all(np.isfinite(control)))
    if s.phase == "motors_off":
        out.setpoint = np.zeros(4)
    elif fresh:
        out.setpoint = np.asarray(control, dtype=float).copy()
    return s, out


def _precision_landing(s: PolicyState, view: AutopilotView, out: PolicyOutput, request):
    """Ask for PRECLAND until PX4 is in it (a refusal is asked again after
    command_retry_interval_s); once it has left, PX4 is landing on its own terms: watch."""
    if view.mode == "precland":
        s.precland_seen = True
    elif not s.precland_seen:
        request("precland")
    elif not s.precland_left:
        s.precland_left = True
        out.events.append(f"autopilot left precland for {view.mode}: not asked again")
