"""The search-and-land flow of Figure 4.2 as a pure state machine (no Context): the
`LandingSupervisor` LeafSystem calls `supervisor_step` at a fixed rate.

Nominal flow: idle (estimator ready) -> takeoff -> search -> (pad seen) plan_landing ->
landing (regenerate at 0.6 of the plan while the thesis's t_dur > 0.6 s) -> touchdown ->
disarm -> landed. Failure paths, after PX4's precision landing:
- an infeasible FOV check or a failed plan: a recovery (`_recover`). Moving faster than
  SLOW_DOWN_SPEED with the pad in view: slow_down (brake to a stop along the way, plan again
  from rest: the lower-speed re-entry; from speed the plan's deceleration is what tilts the
  camera off the pad); otherwise recenter (hover above the pad estimate, holding position
  into any wind, then plan again). `max_retries` refusals in a row abort; a landing
  plan accepted after a recovery starts the count again (the time limit bounds the whole);
- the pad lost for longer than `pad_lost_timeout` during the landing: regain_view (climb), then
  plan again, up to `max_retries` times; then abort_land (land in place) -> aborted;
- the search finished without a pad: fly it again (reversed) `search.repeats` times, then abort;
- the state source on the pad-relative pose (VIO unhealthy, pad in view): continue the landing
  as fallback_pad_relative; on dead reckoning only: with an autopilot whose own estimate is
  healthy (`autopilot_land`, `vehicle.estimate_ok`) autopilot_land (vehicle_command's land:
  PX4 lands in place on its estimate, not on the failed VIO), else fallback_descend (level,
  slow descent in place); both -> aborted.
- `final_descent` px4_precland (a MAVLink vehicle): no landing plans. In the search, the pad in
  view for PRECLAND_SIGHTING_S with a converged estimate hands the descent to PX4
  (`_hand_to_px4`): px4_precland asks for PX4's precision landing, PX4 flies on the
  LANDING_TARGET the vehicle keeps sending, and the mission only watches (`_watch_px4`) until
  PX4's land detector says landed. PX4 refusing or leaving PRECLAND is an event, nothing more.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vioquad_drake.core.port_types import (GOTO, KIND_LANDING, KIND_SEARCH, KIND_TAKEOFF,
                                           PadEstimate, PlanRequest, PlanStatus, VehicleStatus)
from vioquad_drake.core.references import segment_duration
from vioquad_drake.core.rotations import quat_to_yaw
from vioquad_drake.mission.touchdown import TouchdownParams, touchdown_step
from vioquad_drake.planning.time_allocation import thesis_duration

# State sources (StateSourceSwitch's `source` output).
SOURCE_PRIMARY, SOURCE_PAD_RELATIVE, SOURCE_INERTIAL, SOURCE_NOT_READY = 0, 1, 2, 3

FRESH_DETECTION_S = 0.2        # a pad detection newer than this counts as "in view"
ARRIVAL_SLACK_S = 0.5          # after a goto's planned end, before acting on it
PAD_LOST_MIN_HEIGHT = 0.2      # below this camera height the pad may fill the image: no retry
RECHECK_S = 0.1                # while searching, re-check feasibility this often
RECENTER_AFTER_S = 1.0         # infeasible this long (or out of view again): recentre
RECENTER_SPEED = 0.5           # m/s, the goto above the pad
MOVING_PAD_SPEED = 0.05        # m/s: a pad estimated faster than this is moving
MOVING_PAD_REPLAN_S = 0.5      # and its landing plan is regenerated at least this often
REGEN_MIN_DESCENT = 0.05       # m: near a plan's end, regenerate only after coming down this much
SLOW_DOWN_SPEED = 0.3          # m/s horizontal: above it a refused plan brakes first
SLOW_DOWN_DECEL = 1.5          # m/s^2: the stop is where this deceleration would end
PRECLAND_PAD_STD_M = 0.05      # px4_precland: the pad position's std below this is converged
PRECLAND_SIGHTING_S = 0.3      # and the pad in view this long (~10 frames): not a lone frame
PRECLAND_ACCEPT_S = 2.0        # PX4 not in precland this long after the request: an event
FINAL_PLANNER, FINAL_PX4_PRECLAND = "planner", "px4_precland"


@dataclasses.dataclass
class SupervisorConfig:
    takeoff_height: float
    takeoff_speed: float
    search_altitude: float
    search_repeats: int
    pad_lost_timeout: float
    max_retries: int
    climb_height: float
    regen_fraction: float
    regen_min_tdur: float
    s_base: float
    mu: float
    camera_p_BC: np.ndarray
    touchdown: TouchdownParams
    start_delay: float = 1.0   # at rest on the ground before take-off (VIO initialisation)
    time_limit: float = 1e9
    autopilot_land: bool = False   # an autopilot (PX4 over MAVLink) can land on its own estimate
    final_descent: str = FINAL_PLANNER   # or FINAL_PX4_PRECLAND: PX4 flies the descent

    @classmethod
    def from_configs(cls, mission, planner, search, rest_height: float,
                     camera_p_BC, autopilot_land: bool = False) -> "SupervisorConfig":
        """From the MissionConfig, PlannerConfig and SearchConfig sections."""
        m, p = mission, planner
        return cls(takeoff_height=m.takeoff_height, takeoff_speed=m.takeoff_speed,
                   search_altitude=search.altitude,
                   search_repeats=search.repeats, pad_lost_timeout=m.pad_lost_timeout,
                   max_retries=m.max_retries, climb_height=m.climb_height,
                   regen_fraction=p.regen_fraction, regen_min_tdur=p.regen_min_tdur,
                   s_base=p.s_base, mu=p.mu, camera_p_BC=np.asarray(camera_p_BC, dtype=float),
                   touchdown=TouchdownParams(rest_height=rest_height),
                   start_delay=m.takeoff_delay, time_limit=m.time_limit,
                   autopilot_land=autopilot_land, final_descent=m.final_descent)


@dataclasses.dataclass
class SupervisorMemory:
    mode: str = "idle"
    mode_since: float = 0.0
    request: PlanRequest = dataclasses.field(default_factory=PlanRequest)
    armed: bool = False
    land: bool = False               # vehicle_command's land: the autopilot lands on its own
    precision_land: bool = False     # ... with its precision landing (px4_precland)
    px4_mode: str = ""               # px4_precland: PX4's mode last seen
    px4_precland_seen: bool = False  # PX4 has reported precland since the hand-off
    px4_refusal_logged: bool = False
    sighting_since: float | None = None   # first step of the current sighting of the pad
    retries: int = 0                 # climbs to regain a lost pad, this landing
    recoveries: int = 0              # refused plans in a row (slow_down, recenter)
    search_passes: int = 0
    touchdown_timer: float = 0.0
    plan_t: float = 0.0              # start of the reference being flown
    plan_duration: float = 0.0
    plan_start_z: float = 0.0        # the vehicle's height when it began to fly that reference
    plan_ok: bool = False            # a reference from a successful plan is being flown
    awaiting: bool = False           # the newest request has not been answered yet
    landing_started: float | None = None
    infeasible_since: float | None = None   # first failed FOV check of this sighting
    last_check: float = -np.inf
    last_pad_time: float = -np.inf   # newest fresh detection seen
    log: tuple = ()                  # (t, mode, why) of every change, and events (same mode)


@dataclasses.dataclass
class SupervisorInputs:
    t: float
    x: np.ndarray                    # state estimate (13)
    pad: PadEstimate
    plan: PlanStatus
    vehicle: VehicleStatus
    tau_command: float
    source: int = SOURCE_PRIMARY


def pad_in_view(inp: SupervisorInputs) -> bool:
    return bool(inp.pad.valid and inp.pad.visible and inp.t - inp.pad.t_last < FRESH_DETECTION_S)


def camera_height_above_pad(inp: SupervisorInputs, cfg: SupervisorConfig) -> float:
    """Camera-to-pad depth h for a level vehicle, from the estimates."""
    pad_z = inp.pad.position_at(inp.t)[2] if inp.pad.valid else 0.0
    return float(inp.x[2] + cfg.camera_p_BC[2] - pad_z)


def _set_mode(mem: SupervisorMemory, t: float, mode: str, why: str) -> None:
    if mode != mem.mode:
        mem.mode, mem.mode_since = mode, t
        mem.log = mem.log + ((round(t, 3), mode, why),)


def _event(mem: SupervisorMemory, t: float, why: str) -> None:
    """Something to record that does not change the mode."""
    mem.log = mem.log + ((round(t, 3), mem.mode, why),)


def _request(mem: SupervisorMemory, t: float, kind: str, keep_flying: bool = False,
             **kwargs) -> None:
    """Ask the planner for a new reference; `keep_flying`: the current one stays valid."""
    mem.request = PlanRequest(seq=mem.request.seq + 1, kind=kind, time=t, **kwargs)
    mem.awaiting = True
    mem.plan_ok = mem.plan_ok and keep_flying


def _plan_arrived(mem: SupervisorMemory, inp: SupervisorInputs):
    """None while waiting; True / False when the newest request was answered."""
    if not mem.awaiting or inp.plan.seq != mem.request.seq:
        return None
    mem.awaiting = False
    if inp.plan.success:
        mem.plan_ok, mem.plan_t, mem.plan_duration = True, inp.plan.t, inp.plan.duration
        mem.plan_start_z = float(inp.x[2])
    return bool(inp.plan.success)


def _goto(mem, inp, kind, target_xyz, speed=0.5):
    yaw = quat_to_yaw(inp.x[6:10])
    _request(mem, inp.t, kind, target=(float(target_xyz[0]), float(target_xyz[1]),
                                       float(target_xyz[2]), yaw), speed=speed)


def _reference_done(mem, inp) -> bool:
    return mem.plan_ok and inp.t >= mem.plan_t + mem.plan_duration + ARRIVAL_SLACK_S


def _abort(mem, inp, cfg, why):
    p = inp.x[0:3]
    _request(mem, inp.t, KIND_LANDING, target=(float(p[0]), float(p[1]), 0.0,
                                                quat_to_yaw(inp.x[6:10])))
    _set_mode(mem, inp.t, "abort_land", why)


def _plan_landing(mem, inp, why):
    _request(mem, inp.t, KIND_LANDING)
    _set_mode(mem, inp.t, "plan_landing", why)


def _recenter(mem, inp, cfg, why):
    mem.infeasible_since = None
    pad = inp.pad.position_at(inp.t)
    # A moving pad: aim where it will be when the vehicle gets there (the goto's duration).
    eta = segment_duration(float(np.linalg.norm(pad[0:2] - inp.x[0:2])), RECENTER_SPEED)
    pad = inp.pad.position_at(inp.t + eta)
    altitude = max(float(inp.x[2]), pad[2] + cfg.search_altitude)
    _goto(mem, inp, GOTO, [pad[0], pad[1], altitude], RECENTER_SPEED)
    _set_mode(mem, inp.t, "recenter", why)


def _slow_down(mem, inp, cfg, why):
    p, v = inp.x[0:3], np.array([inp.x[3], inp.x[4], 0.0])
    stop = p + v * float(np.linalg.norm(v)) / (2.0 * SLOW_DOWN_DECEL)
    _goto(mem, inp, GOTO, stop, RECENTER_SPEED)
    _set_mode(mem, inp.t, "slow_down", why)


def _recover(mem, inp, cfg, why):
    """After a landing plan was refused: brake first when moving fast with the pad in view,
    else recentre above the pad estimate."""
    speed = float(np.linalg.norm(inp.x[3:5]))
    if speed > SLOW_DOWN_SPEED and pad_in_view(inp):
        _slow_down(mem, inp, cfg, f"{why} (at {speed:.2f} m/s: stop, plan again from rest)")
    else:
        _recenter(mem, inp, cfg, why)


def _retry_or_abort(mem, inp, cfg, next_step, why, counter: str = "retries"):
    setattr(mem, counter, getattr(mem, counter) + 1)
    if getattr(mem, counter) > cfg.max_retries:
        _abort(mem, inp, cfg, f"{why}; {cfg.max_retries} retries used")
    else:
        next_step(mem, inp, cfg, why)


def _climb(mem, inp, cfg, why):
    p = inp.x[0:3]
    _goto(mem, inp, GOTO, [p[0], p[1], p[2] + cfg.climb_height])
    _set_mode(mem, inp.t, "regain_view", why)


def _check_touchdown(mem, inp, cfg, dt, terminal: str) -> bool:
    height = float(inp.x[2] - (inp.pad.position_at(inp.t)[2] if inp.pad.valid and
                               terminal == "landed" else 0.0))
    mem.touchdown_timer, touched = touchdown_step(
        mem.touchdown_timer, dt, float(inp.x[5]), inp.tau_command, height, cfg.touchdown,
        landed_flag=bool(inp.vehicle.landed and inp.vehicle.armed and mem.mode != "takeoff"))
    if touched:
        mem.armed = False
        _set_mode(mem, inp.t, terminal, "touchdown: motors off")
    return touched


def pad_position_std(pad: PadEstimate) -> float:
    """The pad estimate's largest position std (m), inf when it has none."""
    var = np.diag(np.asarray(pad.covariance, dtype=float))[3:6]
    return float(np.sqrt(np.max(var))) if pad.valid and np.all(np.isfinite(var)) else np.inf


def _ready_for_px4(mem, inp) -> bool:
    """px4_precland: the pad is seen (a fresh detection, for PRECLAND_SIGHTING_S) and its
    estimate converged, so that the LANDING_TARGET PX4 is about to fly on means something."""
    return bool(pad_in_view(inp) and mem.sighting_since is not None
                and inp.t - mem.sighting_since >= PRECLAND_SIGHTING_S
                and pad_position_std(inp.pad) <= PRECLAND_PAD_STD_M)


def _hand_to_px4(mem, inp, cfg):
    """Ask PX4 for its precision landing. The one plan asked for is a hold where a brake would
    stop: should PX4 refuse and stay in OFFBOARD it follows our setpoints, and those then hold
    the vehicle over the pad rather than fly the rest of the search."""
    p, v = inp.x[0:3], np.array([inp.x[3], inp.x[4], 0.0])
    _goto(mem, inp, GOTO, p + v * float(np.linalg.norm(v)) / (2.0 * SLOW_DOWN_DECEL),
          RECENTER_SPEED)
    mem.land = mem.precision_land = True
    mem.px4_mode = inp.vehicle.mode
    _set_mode(mem, inp.t, "px4_precland",
              f"pad in view {inp.t - mem.sighting_since:.2f} s, estimate std "
              f"{100 * pad_position_std(inp.pad):.1f} cm: PX4's precision landing")


def _watch_px4(mem, inp, cfg, arrived):
    """px4_precland: PX4 flies; record what it does and end when its land detector says landed
    (or it disarmed). Nothing here takes the vehicle back (PX4 lands on its own whatever
    mode it goes to) and nothing is planned: the vehicle asks for PRECLAND again while PX4
    refuses, and LANDING_TARGET goes out while the pad is seen."""
    t, vehicle = inp.t, inp.vehicle
    if arrived is False:
        _event(mem, t, f"hold plan failed ({inp.plan.message}): should PX4 stay in OFFBOARD "
                       "the previous reference goes on")
    if vehicle.mode != mem.px4_mode:
        if vehicle.mode == "precland":
            mem.px4_precland_seen = True
            _event(mem, t, "PX4 in precland")
        elif mem.px4_precland_seen:
            _event(mem, t, f"PX4 left precland for {vehicle.mode}: watching, PX4 lands on its own")
        else:
            _event(mem, t, f"PX4 in {vehicle.mode}")
        mem.px4_mode = vehicle.mode
    elif (not mem.px4_precland_seen and not mem.px4_refusal_logged
          and t - mem.mode_since > PRECLAND_ACCEPT_S):
        mem.px4_refusal_logged = True
        _event(mem, t, f"PX4 not in precland {PRECLAND_ACCEPT_S:g} s after the request (still "
                       f"{vehicle.mode}): holding, asking again")
    pad = inp.pad.position_at(t) if inp.pad.valid else None
    off = "" if pad is None else (f", {np.linalg.norm(inp.x[0:2] - pad[0:2]):.2f} m from the "
                                  "pad estimate")
    if vehicle.landed:
        mem.armed = False
        _set_mode(mem, t, "landed", f"PX4's land detector: landed{off}")
    elif not vehicle.armed:
        # PX4 disarms only once landed; a disarm in the air is a kill or a crash.
        height = float(inp.x[2] - (pad[2] if pad is not None else 0.0))
        on_ground = height < cfg.touchdown.rest_height + cfg.touchdown.contact_window
        mem.armed = False
        _set_mode(mem, t, "landed" if on_ground else "aborted",
                  f"PX4 disarmed {'on the ground' if on_ground else 'in the air'}{off}")


def _search_again(mem, inp, cfg):
    """A search pass flown to its end without a pad: again (reversed), or abort."""
    mem.search_passes += 1
    if mem.search_passes > cfg.search_repeats:
        _abort(mem, inp, cfg, "search finished without a pad")
    else:
        _request(mem, inp.t, KIND_SEARCH, reverse=bool(mem.search_passes % 2))
        _set_mode(mem, inp.t, "search", "search again")


def _autopilot_land(mem, inp, cfg) -> bool:
    """Hand the landing to the autopilot (land in place on its own estimate), if it can."""
    if not (cfg.autopilot_land and inp.vehicle.estimate_ok):
        return False
    mem.land = True
    _set_mode(mem, inp.t, "autopilot_land",
              "no state estimate: the autopilot lands on its own estimate")
    return True


def supervisor_step(mem: SupervisorMemory, inp: SupervisorInputs, cfg: SupervisorConfig,
                    dt: float) -> SupervisorMemory:
    """One step of the mission; returns the new memory (the argument is not modified)."""
    mem = dataclasses.replace(mem)
    t = inp.t
    if pad_in_view(inp):
        mem.last_pad_time = inp.pad.t_last
        mem.sighting_since = t if mem.sighting_since is None else mem.sighting_since
    else:
        mem.sighting_since = None
    arrived = _plan_arrived(mem, inp)
    mode = mem.mode
    if mode in ("landed", "aborted"):
        return mem
    if mode == "idle":
        if t >= cfg.start_delay and inp.source == SOURCE_PRIMARY:
            mem.armed = True
            p = inp.x[0:3]
            _goto(mem, inp, KIND_TAKEOFF, [p[0], p[1], cfg.takeoff_height], cfg.takeoff_speed)
            _set_mode(mem, t, "takeoff", "estimator ready")
        return mem
    if mode == "px4_precland":    # PX4 flies on its own estimate: our sources do not matter
        _watch_px4(mem, inp, cfg, arrived)
        return mem
    # The state source overrides the flow: a dead estimate is never flown on.
    if inp.source == SOURCE_INERTIAL and mode not in ("fallback_descend", "autopilot_land"):
        if not _autopilot_land(mem, inp, cfg):
            _set_mode(mem, t, "fallback_descend", "no state estimate: level, descend slowly")
        return mem
    if mode == "fallback_descend":
        # The autopilot's estimate became healthy (or was first reported) during the descent.
        if not _autopilot_land(mem, inp, cfg):
            _check_touchdown(mem, inp, cfg, dt, "aborted")
        return mem
    if mode == "autopilot_land":
        # Held whatever PX4's estimate does now: should it fail too, PX4's own failsafe descent
        # acts in LAND, and nothing here could do better on dead reckoning.
        if not inp.vehicle.armed and inp.vehicle.landed:
            mem.armed = False      # PX4 landed and disarmed itself (COM_DISARM_LAND)
            _set_mode(mem, t, "aborted", "autopilot landed and disarmed")
        else:
            _check_touchdown(mem, inp, cfg, dt, "aborted")
        return mem
    if inp.source == SOURCE_PAD_RELATIVE and mode not in ("fallback_pad_relative", "abort_land"):
        _set_mode(mem, t, "fallback_pad_relative", "VIO unhealthy: flying on the pad-relative pose")
        _request(mem, t, KIND_LANDING)
        return mem
    if t > cfg.time_limit and mode not in ("abort_land",):
        _abort(mem, inp, cfg, "time limit")
        return mem

    if mode == "takeoff":
        if arrived is False:
            _abort(mem, inp, cfg, f"take-off plan failed: {inp.plan.message}")
        elif _reference_done(mem, inp):
            _request(mem, t, KIND_SEARCH, reverse=False)
            _set_mode(mem, t, "search", "at altitude")
    elif mode == "search" and cfg.final_descent == FINAL_PX4_PRECLAND:
        if _ready_for_px4(mem, inp):
            _hand_to_px4(mem, inp, cfg)
        elif mem.plan_ok and not mem.awaiting and t >= mem.plan_t + mem.plan_duration:
            _search_again(mem, inp, cfg)
    elif mode == "search":
        checking = mem.request.kind == KIND_LANDING
        if checking and arrived is True:
            mem.retries = mem.recoveries = 0
            mem.landing_started = t
            _set_mode(mem, t, "landing", "pad detected, landing plan feasible")
        elif checking and arrived is False and mem.infeasible_since is None:
            mem.infeasible_since = t      # keep searching: the pad may come into the FOV box
        elif pad_in_view(inp) and not mem.awaiting:
            if mem.infeasible_since is not None and t - mem.infeasible_since > RECENTER_AFTER_S:
                _recenter(mem, inp, cfg, "FOV check infeasible while searching")
            elif t - mem.last_check >= RECHECK_S:
                mem.last_check = t
                _request(mem, t, KIND_LANDING, keep_flying=True)
        elif (mem.infeasible_since is not None and not mem.awaiting
              and t - mem.last_pad_time > RECENTER_AFTER_S):
            _recenter(mem, inp, cfg, "pad seen but infeasible, now out of view")
        elif mem.plan_ok and not mem.awaiting and t >= mem.plan_t + mem.plan_duration:
            _search_again(mem, inp, cfg)
    elif mode == "plan_landing" and not mem.plan_ok:
        if arrived is False:   # the plan came back without a reference
            _retry_or_abort(mem, inp, cfg, _recover, f"no landing plan: {inp.plan.message}",
                            "recoveries")
    elif mode in ("plan_landing", "landing", "fallback_pad_relative"):
        if mode == "plan_landing":
            _set_mode(mem, t, "landing", "landing plan")
            mem.recoveries = 0   # recovered: the next refusal has its retries again
            if mem.landing_started is None:
                mem.landing_started = t
        elif mode == "fallback_pad_relative" and inp.source == SOURCE_PRIMARY:
            _set_mode(mem, t, "landing", "VIO healthy again")
        height = camera_height_above_pad(inp, cfg)
        if arrived is False:
            if (not inp.plan.current_plan_valid and mode == "landing"
                    and height > PAD_LOST_MIN_HEIGHT):
                # No new plan, and the one being flown no longer keeps the pad in view with
                # the newest estimate (a moving pad turned back, a gust): recentre, plan again.
                _retry_or_abort(mem, inp, cfg, _recover,
                                f"regeneration failed: {inp.plan.message}", "recoveries")
                return mem
            # The current plan is still valid (or too low to matter): fly on, and try again
            # at regen_fraction of what is left of it.
            mem.plan_t, mem.plan_duration = t, max(mem.plan_t + mem.plan_duration - t, 0.0)
        if _check_touchdown(mem, inp, cfg, dt, "landed"):
            return mem
        lost = t - mem.last_pad_time > cfg.pad_lost_timeout
        if lost and height > PAD_LOST_MIN_HEIGHT and mode != "fallback_pad_relative":
            _retry_or_abort(mem, inp, cfg, _climb, "pad lost")
            return mem
        t_dur = thesis_duration(height, float(inp.x[5]), cfg.s_base, cfg.mu)
        due = t - mem.plan_t >= cfg.regen_fraction * mem.plan_duration
        if inp.pad.valid and np.linalg.norm(inp.pad.v_W[0:2]) > MOVING_PAD_SPEED:
            # A moving pad's constant-velocity prediction holds for a short while only (it
            # turns at the ends of its path): replan often.
            due = due or t - mem.plan_t >= MOVING_PAD_REPLAN_S
        # Near its end, only if the plan being flown has brought the vehicle down: a narrow
        # camera's regenerations near the pad first hold height, and regenerating each at 0.6
        # of its 1.35 s, before the vehicle had followed its descent, held it at 0.35-0.58 m
        # for 60 s. Then the plan is flown to its end.
        left = mem.plan_t + mem.plan_duration - t
        came_down = mem.plan_start_z - float(inp.x[2]) >= REGEN_MIN_DESCENT
        if (not mem.awaiting and due and t_dur > cfg.regen_min_tdur
                and (left > cfg.regen_min_tdur or came_down) and not lost):
            # Regenerate with the newest pad estimate, flying the current plan meanwhile.
            _request(mem, t, KIND_LANDING, keep_flying=True)
    elif mode == "slow_down":
        if arrived is False:
            _abort(mem, inp, cfg, f"slow_down plan failed: {inp.plan.message}")
        elif _reference_done(mem, inp):
            if pad_in_view(inp):
                _plan_landing(mem, inp, "stopped, the pad in view")
            else:
                _recenter(mem, inp, cfg, "stopped, the pad out of view")
    elif mode in ("recenter", "regain_view"):
        if arrived is False:
            _abort(mem, inp, cfg, f"{mode} plan failed: {inp.plan.message}")
        elif pad_in_view(inp) and (mode == "regain_view" or _reference_done(mem, inp)):
            _plan_landing(mem, inp, "pad in view again" if mode == "regain_view" else "recentred")
        elif _reference_done(mem, inp) and t - mem.last_pad_time > cfg.pad_lost_timeout + 2.0:
            _abort(mem, inp, cfg, f"{mode}: pad not found again")
    elif mode == "abort_land":
        _check_touchdown(mem, inp, cfg, dt, "aborted")
    return mem
