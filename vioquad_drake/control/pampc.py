"""`Pampc`: perception-aware nonlinear MPC (4.20)-(4.21) by real-time iteration on OSQP.

Inputs `state_estimate` (13), `reference` (Reference), `pad_estimate` (PadEstimate, optional);
outputs `control` (4) [tau, omega_B] and `horizon` (3 (N+1), the predicted positions, for the
visualisation). A periodic discrete update at the scenario's rate runs K Gauss-Newton
iterations (`pampc_rti`): `iterations` from the previous solution shifted to the current time
(one reaches the converged NLP's cost within 1e-6 there, docs/PERFORMANCE.md; 3 by default),
`cold_start_iterations` from the reference when there is no previous solution. The same
system with the perception weight at zero is the plain MPC (controller.kind "mpc"); PAMPC
applies its perception term only on a landing reference with the pad seen.

Safety: a failed or non-finite QP, or a non-finite estimate, keeps the shifted previous
solution for `hold_steps` steps, then commands hover; the output is always finite and inside
the bounds (4.21).

Optionally (`disturbance_time_constant` > 0) a first-order observer estimates a constant
acceleration disturbance (wind, thrust-map error) from the estimate's velocity against the
model's prediction, and the NLP predicts with it (offset-free MPC).

State: everything a step depends on is in the Context, the OSQP warm start (multipliers and
rho) included, so that a copy of a Context steps as the original would. Wall times (`step_s`,
`iteration_s`, `linearisation_s`, `jacobian_s`, seconds) and the steps that did not solve
(`failures`: (t, reason)) go to the `diagnostics` logger (core.diagnostics).
"""

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.control.pampc_problem import (NU, NX, PampcProblem, horizon_data, initial_guess,
                                                 shift_solution, update_disturbance)
from vioquad_drake.control.pampc_rti import RtiSolver
from vioquad_drake.core.diagnostics import RunDiagnostics
from vioquad_drake.core.port_types import (CONTROL_SIZE, GRAVITY, KIND_LANDING, KIND_TAKEOFF,
                                           STATE_SIZE, PadEstimate, hover_control)
from vioquad_drake.core.references import HoverReference
from vioquad_drake.core.rotations import quat_to_rotation

MAX_DISTURBANCE = 3.0    # m/s^2, the most the disturbance observer may attribute to wind


def level_hover_command(q, problem: PampcProblem, k_level: float = 3.0) -> np.ndarray:
    """Hover thrust and body rates that turn the thrust axis back to vertical, yaw held."""
    b = quat_to_rotation(q)[2, :]          # world up in the body: row 2 of R_WB
    omega = k_level * np.cross([0.0, 0.0, 1.0], b)
    omega[2] = 0.0
    tau = GRAVITY / max(float(b[2]), 0.5)
    return problem.clip_input(np.concatenate([[tau], omega]))


def perception_active(reference, pad, t: float, hold_s: float) -> bool:
    """The perception term applies on a landing reference while the pad is seen (or was,
    within `hold_s`: one missed detection must not switch the cost on and off)."""
    if pad is None or reference.kind != KIND_LANDING or not pad.valid:
        return False
    return bool(pad.visible or (np.isfinite(pad.t_last) and t - pad.t_last <= hold_s))


class Pampc(LeafSystem):
    """See the module docstring. `perception=False` gives the MPC mode."""

    def __init__(self, config, tau_max: float, camera, perception: bool = True,
                 hold_steps: int = 10, perception_hold_s: float = 0.5,
                 osqp_settings: dict | None = None, disturbance_time_constant: float = None,
                 diagnostics: RunDiagnostics | None = None):
        super().__init__()
        self.diagnostics = diagnostics if diagnostics is not None else RunDiagnostics()
        self.problem = PampcProblem.from_config(config, tau_max, camera, perception)
        self.solver = RtiSolver(self.problem, osqp_settings)
        self.perception = perception
        self._iterations = int(config.iterations)
        self._cold_iterations = int(config.cold_start_iterations)
        self._period = 1.0 / config.rate_hz
        self._hold_steps = int(hold_steps)
        self._perception_hold_s = float(perception_hold_s)
        tc = (config.disturbance_time_constant if disturbance_time_constant is None
              else disturbance_time_constant)
        self._disturbance_tc = float(tc)            # 0: the plain model (2.1)
        N = self.problem.horizon
        self._nx, self._nu = NX * (N + 1), NU * N
        self._state_in = self.DeclareVectorInputPort("state_estimate", STATE_SIZE)
        self._reference_in = self.DeclareAbstractInputPort(
            "reference", AbstractValue.Make(HoverReference([0.0, 0.0, 0.0])))
        self._pad_in = self.DeclareAbstractInputPort("pad_estimate",
                                                     AbstractValue.Make(PadEstimate()))
        # [x_bar (10 (N+1)), u_bar (4 N), control (4), failures, solved (0/1), t of the solution,
        #  disturbance acceleration (3), last finite estimate (10), its time (NaN: none)]
        initial = np.zeros(self._nx + self._nu + CONTROL_SIZE + 3 + 3 + NX + 1)
        initial[-1] = np.nan
        initial[self._nx + self._nu:self._nx + self._nu + CONTROL_SIZE] = hover_control()
        self._c0 = self._nx + self._nu
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self._warm = self.DeclareDiscreteState(BasicVector(self.solver.warm_start_state()))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._period, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort(
            "control", CONTROL_SIZE,
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).get_value()[
                    self._c0:self._c0 + CONTROL_SIZE]),
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "horizon", 3 * (N + 1),
            lambda context, out: out.SetFromVector(
                context.get_discrete_state(self._state).get_value()[:self._nx]
                .reshape(N + 1, NX)[:, 0:3].ravel()),
            prerequisites_of_calc={self.xd_ticket()})

    def disturbance_estimate(self, context) -> np.ndarray:
        """The observer's acceleration disturbance a_W (3), zero when it is off."""
        o = self._c0 + 7
        return context.get_discrete_state(self._state).get_value()[o:o + 3].copy()

    def _observe(self, accel, x_before, t_before, s, estimate, t, reference):
        """The disturbance observer's step. It holds zero through a take-off: on the ground
        (or disarmed) the commands do not act, and that is no wind."""
        if reference.kind == KIND_TAKEOFF:
            return np.zeros(3)
        since = t - t_before
        if not (np.isfinite(t_before) and 0.0 < since <= 5 * self._period):
            return accel
        return update_disturbance(accel, x_before, s[self._c0:self._c0 + CONTROL_SIZE],
                                  estimate, since, self._disturbance_tc, MAX_DISTURBANCE)

    def _pad(self, context):
        return self._pad_in.Eval(context) if self._pad_in.HasValue(context) else None

    def _update(self, context, discrete_state):
        start = time.perf_counter()
        pb = self.problem
        N = pb.horizon
        t = context.get_time()
        s = context.get_discrete_state(self._state).get_value()
        x_prev = s[:self._nx].reshape(N + 1, NX)
        u_prev = s[self._nx:self._c0].reshape(N, NU)
        failures, solved, t_prev = int(s[self._c0 + 4]), s[self._c0 + 5] > 0.5, s[self._c0 + 6]
        o = self._c0 + 7
        accel, x_before, t_before = s[o:o + 3].copy(), s[o + 3:o + 3 + NX], s[o + 3 + NX]
        elapsed = t - t_prev
        warm = solved and 0.0 <= elapsed < N * pb.dt
        if warm:
            x_guess, u_guess = shift_solution(pb, x_prev, u_prev, elapsed, accel)
        estimate = np.asarray(self._state_in.Eval(context), dtype=float)[:NX].copy()
        norm_q = np.linalg.norm(estimate[6:10]) if np.all(np.isfinite(estimate)) else 0.0

        reason = None
        if norm_q < 0.5:
            reason = "non-finite state estimate"
        else:
            estimate[6:10] /= norm_q
            reference = self._reference_in.Eval(context)
            if self._disturbance_tc > 0.0:
                accel = self._observe(accel, x_before, t_before, s, estimate, t, reference)
            pad = self._pad(context)
            data = horizon_data(pb, reference, t, pad,
                                self.perception and perception_active(
                                    reference, pad, t, self._perception_hold_s), accel)
            if not warm:
                x_guess, u_guess = initial_guess(pb, estimate, data)
            if np.dot(estimate[6:10], x_guess[0, 6:10]) < 0.0:
                estimate[6:10] *= -1.0         # the same attitude, on the solution's side
            self.solver.set_warm_start_state(context.get_discrete_state(self._warm).get_value())
            result = self.solver.solve(estimate, x_guess, u_guess, data,
                                       self._iterations if warm else self._cold_iterations)
            discrete_state.get_mutable_vector(self._warm).SetFromVector(
                self.solver.warm_start_state())
            d = self.diagnostics
            d.extend(self, "iteration_s", result.iteration_times)
            d.extend(self, "linearisation_s", result.linearisation_times)
            d.extend(self, "jacobian_s", result.jacobian_times)
            if result.ok:
                x_new, u_new = result.x, result.u
            else:
                reason = result.status

        if reason is None:
            failures, control = 0, u_new[0]
        else:
            self.diagnostics.record(self, "failures", (t, reason))
            failures += 1
            if warm and failures <= self._hold_steps:
                x_new, u_new, control = x_guess, u_guess, u_guess[0]
            else:
                solved = False
                x_new, u_new = x_prev, u_prev
                control = (level_hover_command(estimate[6:10], pb) if reason !=
                           "non-finite state estimate" else hover_control())
        control = pb.clip_input(control)
        if not np.all(np.isfinite(control)):
            control, solved = pb.clip_input(hover_control()), False
        if reason is None:
            solved = True
        if norm_q >= 0.5:
            x_before, t_before = estimate, t
        observer = np.concatenate([accel, x_before, [t_before]])
        s_new = np.concatenate([x_new.ravel(), u_new.ravel(), control,
                                [failures, 1.0 if solved else 0.0, t]])
        if not np.all(np.isfinite(s_new)):
            s_new = np.concatenate([s[:self._c0], control, [failures, 0.0, t]])
        s_new = np.concatenate([s_new, observer])
        discrete_state.get_mutable_vector(self._state).SetFromVector(s_new)
        self.diagnostics.record(self, "step_s", time.perf_counter() - start)
