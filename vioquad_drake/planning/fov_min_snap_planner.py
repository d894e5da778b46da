"""`FovMinSnapPlanner`: the planner as a Drake LeafSystem over `landing_planner` and
`search_trajectory`.

Inputs `state_estimate` (13), `pad_estimate` (abstract PadEstimate), `request` (abstract
PlanRequest). Outputs `reference` (abstract Reference) and `plan_status` (abstract PlanStatus).
A periodic unrestricted update plans once each time the request's `seq` changes:

- "landing": `plan_landing` from the estimated position and velocity, the current reference's
  acceleration (and yaw rate) at that time when it has one (continuity of the commanded
  thrust), else zero, and the estimated yaw; to the pad estimate predicted to now.
- "search": the lawnmower from the estimated position, at the estimated yaw.
- "hold": hover at the estimated position and yaw.

A failed plan leaves the previous reference in place; `plan_status` says what happened.

What it has planned so far is in the Context too (`plan_record`: the plans computed and the
newest landing plan's start, for summary.json); the wall time of each plan goes to the
`diagnostics` logger (`solve_ms`, core.diagnostics).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from vioquad_drake.config.planner_config import planner_half_angles
from vioquad_drake.core.diagnostics import RunDiagnostics
from vioquad_drake.core.port_types import (GOTO, GRAVITY, KIND_HOLD, KIND_LANDING, KIND_SEARCH,
                                           KIND_TAKEOFF, STATE_SIZE, PadEstimate, PlanRequest,
                                           PlanStatus)
from vioquad_drake.core.references import HoverReference, boundary_value_reference, segment_duration
from vioquad_drake.core.rotations import quat_to_rotation, quat_to_yaw
from vioquad_drake.planning.fov_constraints import check_plan
from vioquad_drake.planning.landing_planner import plan_landing, warm_up
from vioquad_drake.planning.search_trajectory import plan_search


def start_derivatives(reference, t: float):
    """(acceleration (3,), yaw rate) of `reference` at t for a replan's start: the flat outputs
    of a flat reference (clamped before its start, extended past its end), else zero."""
    flat = getattr(reference, "flat_outputs_extended", None)
    if flat is None or reference.duration <= 0:
        return np.zeros(3), 0.0
    _, _, acc, _, _, yaw_rate = flat(np.array([t]))
    if not (np.all(np.isfinite(acc)) and np.isfinite(yaw_rate[0])):
        return np.zeros(3), 0.0
    return acc[0].copy(), float(yaw_rate[0])


@dataclasses.dataclass(frozen=True)
class PlanRecord:
    """What the planner has planned in this Context: the plans computed (search and landing,
    failed ones included) and the start time of the newest successful landing plan onto the
    pad (aborts in place excluded), None before one."""
    solves: int = 0
    last_landing_plan_t: float | None = None


@dataclasses.dataclass(frozen=True)
class _Solve:
    ms: float                             # wall time of the plan
    landing_t0: float | None = None       # a successful landing plan onto the pad: its start


class FovMinSnapPlanner(LeafSystem):
    """The FOV-constrained min-snap planner (see the module docstring)."""

    def __init__(self, planner_config, search_config, camera, rest_height: float,
                 period_sec: float = 0.02, initial_position=(0.0, 0.0, 0.0),
                 gravity: float = GRAVITY, diagnostics: RunDiagnostics | None = None,
                 envelope=None, heading_symmetry: int = 1):
        """`envelope`: the FlightEnvelope the controller imposes (config.planner_config
        .flight_envelope), None for none; `heading_symmetry`: the pad layout's rotational
        symmetry (flyability.layout_symmetry)."""
        super().__init__()
        self._envelope, self._symmetry = envelope, int(heading_symmetry)
        # Bad half-angles are bad input: refused here, not at the first plan.
        planner_half_angles(planner_config, camera.intrinsics)
        self.diagnostics = diagnostics if diagnostics is not None else RunDiagnostics()
        self._planner, self._search = planner_config, search_config
        self._camera, self._rest_height, self._gravity = camera, float(rest_height), gravity
        warm_up(planner_config)
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._pad_in = self.DeclareAbstractInputPort("pad_estimate",
                                                     AbstractValue.Make(PadEstimate()))
        self._request_in = self.DeclareAbstractInputPort("request",
                                                         AbstractValue.Make(PlanRequest()))
        initial = HoverReference(np.asarray(initial_position, dtype=float))
        self._reference = self.DeclareAbstractState(AbstractValue.Make(initial))
        self._status = self.DeclareAbstractState(AbstractValue.Make(PlanStatus()))
        self._record = self.DeclareAbstractState(AbstractValue.Make(PlanRecord()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=period_sec, offset_sec=0.0,
                                                    update=self._update)
        self.DeclareAbstractOutputPort(
            "reference", lambda: AbstractValue.Make(initial),
            lambda c, out: out.set_value(c.get_abstract_state(self._reference).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._reference)})
        self.DeclareAbstractOutputPort(
            "plan_status", lambda: AbstractValue.Make(PlanStatus()),
            lambda c, out: out.set_value(c.get_abstract_state(self._status).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._status)})

    def plan_record(self, context) -> PlanRecord:
        return context.get_abstract_state(self._record).get_value()

    def summary_fields(self, root_context) -> dict:
        """For summary.json (run_outputs): from the Context of the diagram the planner is in,
        and the plans' wall times from `diagnostics`."""
        record = self.plan_record(self.GetMyContextFromRoot(root_context))
        solve_ms = self.diagnostics.values(self, "solve_ms")
        return {"last_landing_plan_t": record.last_landing_plan_t,
                "planner_solves": record.solves,
                "planner_solve_ms_median": float(np.median(solve_ms)) if solve_ms else None}

    def _update(self, context, state):
        request = self._request_in.Eval(context)
        status = context.get_abstract_state(self._status).get_value()
        if request.seq == 0 or request.seq == status.seq:
            return
        t = context.get_time()
        current = context.get_abstract_state(self._reference).get_value()
        solves = []
        reference, new_status = self._plan_guarded(t, request, self._state_in.Eval(context),
                                                   self._pad_in.Eval(context), current, solves)
        if reference is not None:
            state.get_mutable_abstract_state(self._reference).set_value(reference)
        state.get_mutable_abstract_state(self._status).set_value(new_status)
        if solves:
            record = self.plan_record(context)
            landings = [s.landing_t0 for s in solves if s.landing_t0 is not None]
            state.get_mutable_abstract_state(self._record).set_value(PlanRecord(
                solves=record.solves + len(solves),
                last_landing_plan_t=landings[-1] if landings else record.last_landing_plan_t))
            self.diagnostics.extend(self, "solve_ms", [s.ms for s in solves])

    def plan(self, t, request, x, pad, current):
        """(new reference or None, PlanStatus): the planning step without a Context (it records
        nothing). Never raises: a failure is a status with the reason."""
        return self._plan_guarded(t, request, x, pad, current, [])

    def _plan_guarded(self, t, request, x, pad, current, solves: list):
        """`plan`, appending a `_Solve` to `solves` for each plan computed."""
        try:
            return self._plan(t, request, x, pad, current, solves)
        except Exception as e:  # noqa: BLE001 - the control loop must go on
            return None, PlanStatus(seq=request.seq, t=float(t), kind=request.kind,
                                    message=f"planner error: {type(e).__name__}: {e}")

    def _goto(self, t, request, r, v, yaw, current, base):
        """Rest-to-rest septic from the current state (velocity, acceleration) to a target."""
        if request.target is None or len(request.target) != 4:
            return None, PlanStatus(message="goto needs a target (x, y, z, yaw)", **base)
        target = np.asarray(request.target, dtype=float)
        a0, _ = start_derivatives(current, t)
        start = np.stack([r, v, a0, np.zeros(3)])
        end = np.zeros((4, 3))
        end[0] = target[0:3]
        distance = float(np.linalg.norm(target[0:3] - r))
        # Long enough to bleed off the current speed as well as to cover the distance.
        T = max(segment_duration(distance, max(request.speed, 0.05)),
                2.0 * float(np.linalg.norm(v)) / self._planner.a_max + 1.0)
        kind = KIND_TAKEOFF if request.kind == KIND_TAKEOFF else KIND_HOLD
        reference = boundary_value_reference(t, T, start, end, yaw, float(target[3]), kind)
        return reference, PlanStatus(success=True, feasible=True, message=request.kind,
                                     duration=T, **base)

    def _keep_descending(self, t, plan, r, current, pad_position, pad_velocity, config):
        """The message for keeping the landing plan being flown instead of a regeneration that
        rises more than REGEN_MAX_RISE above both the vehicle and the rest of the plan being
        flown (near the pad a narrow camera's rows can ask to climb back up at every
        regeneration, and the landing then never ends); None to fly the regeneration. Kept
        only while the current plan still holds with the newest pad estimate."""
        z = float(r[2])
        ceiling = max(z, z + _rise(current, z, t))
        rise = _rise(plan.reference, ceiling)
        if rise <= REGEN_MAX_RISE:
            return None
        valid, why = current_plan_still_valid(current, t, pad_position, pad_velocity,
                                              self._camera, config)
        if not valid:
            return None
        return (f"regeneration rises {rise:.2f} m above the vehicle and the plan being flown "
                f"(> {REGEN_MAX_RISE} m): kept the plan being flown, which {why}")

    def _plan(self, t, request, x, pad, current, solves: list):
        x = np.asarray(x, dtype=float)
        base = dict(seq=request.seq, t=float(t), kind=request.kind)
        if not np.all(np.isfinite(x)) or np.linalg.norm(x[6:10]) < 1e-6:
            return None, PlanStatus(message="state estimate not finite: kept the reference",
                                    **base)
        r, v = x[0:3], x[3:6]
        yaw = quat_to_yaw(x[6:10] / np.linalg.norm(x[6:10]))
        if request.kind == KIND_HOLD:
            return (HoverReference(r, yaw, float(t)),
                    PlanStatus(success=True, feasible=True, message="hold", **base))
        if request.kind == KIND_SEARCH:
            plan = plan_search(t, r, self._search, self._planner, yaw=yaw,
                               reverse=request.reverse, gravity=self._gravity)
            solves.append(_Solve(plan.build_ms))
            return plan.reference, PlanStatus(success=plan.success, feasible=plan.success,
                                              message=plan.message, solve_ms=plan.build_ms,
                                              duration=plan.duration, **base)
        if request.kind in (KIND_TAKEOFF, GOTO):
            return self._goto(t, request, r, v, yaw, current, base)
        if request.kind != KIND_LANDING:
            return None, PlanStatus(message=f"unknown request kind {request.kind!r}", **base)
        a0, yaw_rate0 = start_derivatives(current, t)
        config = self._planner
        if request.target is not None:
            # Landing in place: the target is the ground below, there is no pad to keep in view.
            target = np.asarray(request.target, dtype=float)
            pad_position, pad_yaw, pad_velocity = target[0:3], float(target[3]), np.zeros(3)
            config = dataclasses.replace(config, fov=False)
        elif not pad.valid:
            return None, PlanStatus(message="no pad estimate: kept the reference", **base)
        else:
            pad_position, pad_yaw, pad_velocity = pad.position_at(t), pad.yaw(), pad.v_W
        start = time.perf_counter()
        plan = plan_landing(t, r, v, a0, yaw, pad_position, pad_yaw, pad_velocity,
                            config, self._camera, self._rest_height,
                            duration=request.duration, yaw_rate0=yaw_rate0,
                            gravity=self._gravity, envelope=self._envelope,
                            heading_symmetry=self._symmetry)
        ms = (time.perf_counter() - start) * 1e3
        onto_pad = request.target is None and plan.success   # not an abort in place
        solves.append(_Solve(ms, float(plan.t0) if onto_pad else None))
        valid, message = False, plan.message
        regeneration = getattr(current, "kind", None) == KIND_LANDING
        if plan.success and request.target is None and regeneration:
            kept = self._keep_descending(t, plan, r, current, pad_position, pad_velocity, config)
            if kept is not None:
                return None, PlanStatus(success=False, feasible=True, message=kept,
                                        solve_ms=plan.build_ms + plan.solve_ms,
                                        duration=plan.duration, t_dur=plan.t_dur,
                                        refused_family="climb", current_plan_valid=True,
                                        **base)
        if plan.success:
            # The certificate rides with the reference (state in the Context), for re-checks.
            plan.reference.certificate = plan.certificate
        elif request.target is None and getattr(current, "kind", None) == KIND_LANDING:
            valid, why = current_plan_still_valid(current, t, pad_position, pad_velocity,
                                                  self._camera, config)
            message = f"{plan.message}; the plan being flown {why}"
        return plan.reference, PlanStatus(
            success=plan.success, feasible=plan.feasible, message=message,
            solve_ms=plan.build_ms + plan.solve_ms, max_fov_violation_px=plan.max_fov_violation_px,
            duration=plan.duration, t_dur=plan.t_dur, refused_family=plan.refused_family,
            current_plan_valid=valid, **base)


REGEN_MAX_RISE = 0.05   # m: a regeneration rising more above the plan being flown is not
                        # flown while that plan still keeps the pad in view


def _rise(reference, z0: float, t_from: float | None = None) -> float:
    """Highest point of `reference` from `t_from` (its start) on, above z0."""
    t_from = reference.t0 if t_from is None else max(t_from, reference.t0)
    end = reference.t0 + reference.duration
    if end <= t_from:
        return -np.inf
    times = np.linspace(t_from, end, 101)
    return float(np.max(reference.sample_many(times)[0][:, 2]) - z0)


def current_plan_still_valid(reference, t: float, pad_position, pad_velocity, camera,
                             config) -> tuple:
    """(valid, why) of the landing reference being flown, with the pad centre now at
    `pad_position`: a certified plan's rows re-evaluated with it (they are affine in the pad
    position) on the segments not yet over; any other plan by the exact projection of the
    rest of it at 100 Hz."""
    cert = getattr(reference, "certificate", None)
    if cert is not None:
        margin = cert.margin(pad_position, t)
        ok = bool(margin > 0)
        return ok, (f"{'still' if ok else 'no longer'} certifies with the new pad estimate "
                    f"(row margin {margin:.4f})")
    end = reference.t0 + reference.duration
    if end <= t:
        return False, "is over"
    times = np.linspace(t, end, max(int((end - t) * 100.0) + 1, 2))
    x, _ = reference.sample_many(times)
    pads = np.asarray(pad_position, dtype=float) + np.outer(times - t, pad_velocity)
    alpha_x, alpha_y = planner_half_angles(config, camera.intrinsics)
    excess = check_plan(camera, times, pads, x[:, 0:3], quat_to_rotation(x[:, 6:10]),
                        alpha_x, alpha_y).max_box_excess
    ok = bool(excess <= 0)
    return ok, (f"{'still keeps' if ok else 'no longer keeps'} the pad in the alpha box at 100 Hz "
                f"(largest excess {excess:.3f} rad)")
