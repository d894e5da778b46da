"""Pampc's cost per step at N = 20, K = 3, measured inside a running diagram: the planner's
default landing plan (1.5 m above the pad, 0.5 m off it) flown by Pampc around
QuadrotorRateModel, once with the perception term (PAMPC) and once without (MPC). Reports the
step (`controller_step_ms`, bench.json's key, PAMPC), the RTI iteration and the
shares of the Jacobians and of building the QP in it; then, for states taken along the flown path, the
same NLP solved to convergence by SNOPT through Drake's MathematicalProgram (IPOPT once, unless
--quick), its solve time and the ratio to the RTI step, and the RTI's cost gap to it."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, LogVectorOutput, MatrixGain

from vioquad_drake.bench import timing_stats
from vioquad_drake.core.camera_model import CameraModel
from vioquad_drake.core.port_types import PadEstimate
from vioquad_drake.vehicle.world import pad_pose

_START_OFFSET = np.array([-0.4, -0.3, 1.5])     # from the pad, as the PAMPC tests


def _fly(scenario, camera, tau_max, reference, pad, x0, perception: bool):
    from vioquad_drake.control.pampc import Pampc
    from vioquad_drake.vehicle.quadrotor_rate_model import QuadrotorRateModel
    builder = DiagramBuilder()
    model = builder.AddSystem(QuadrotorRateModel(initial_state=x0))
    controller = builder.AddSystem(Pampc(scenario.controller.pampc, tau_max, camera,
                                         perception=perception))
    estimate = builder.AddSystem(MatrixGain(np.vstack([np.eye(10), np.zeros((3, 10))])))
    builder.Connect(model.get_output_port(), estimate.get_input_port())
    builder.Connect(estimate.get_output_port(), controller.GetInputPort("state_estimate"))
    for port, value in (("reference", reference), ("pad_estimate", pad)):
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(source.get_output_port(), controller.GetInputPort(port))
    builder.Connect(controller.GetOutputPort("control"), model.get_input_port())
    log = LogVectorOutput(model.get_output_port(), builder, 1.0 / scenario.controller.pampc.rate_hz)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(reference.t_end)
    states = log.FindLog(simulator.get_context())
    return controller, states.sample_times(), states.data().T


def _print(key, stats):
    print(f"{key:28s} {stats['median']:8.2f} ms median {stats['p95']:8.2f} ms p95 "
          f"{stats['p99']:8.2f} ms p99   (n={stats['n']})")


def run(results: dict, args):
    from vioquad_drake.config.scenario import Scenario
    from vioquad_drake.control.pampc_problem import horizon_data, initial_guess, trajectory_cost
    from vioquad_drake.control.pampc_reference_nlp import solve_reference_nlp
    from vioquad_drake.control.pampc_rti import RtiSolver
    from vioquad_drake.planning.landing_planner import plan_landing
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle

    scenario = Scenario()
    params = SimVehicle(scenario.vehicle, scenario.world, scenario.pad).params   # tau_max, h_r
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    X_WA = pad_pose(scenario.pad)
    start = X_WA.translation() + _START_OFFSET
    plan = plan_landing(0.0, start, np.zeros(3), np.zeros(3), 0.0, X_WA.translation(),
                        scenario.pad.yaw, np.zeros(3), scenario.planner, camera,
                        params.rest_height)
    if not plan.success:
        print(f"controller bench skipped: no landing plan ({plan.message})")
        return
    reference = plan.reference
    pad = PadEstimate(X_WA=X_WA, t_last=0.0, visible=True, valid=True)
    x0 = np.concatenate([start, np.zeros(3), [1.0, 0.0, 0.0, 0.0]])
    repeats = 1 if args.quick else 3
    pampc_steps, mpc_steps, iterations, linearisations, jacobians = [], [], [], [], []
    for _ in range(repeats):
        pampc, times, states = _fly(scenario, camera, params.tau_max, reference, pad, x0,
                                     perception=True)
        mpc, _, _ = _fly(scenario, camera, params.tau_max, reference, pad, x0,
                         perception=False)
        d = pampc.diagnostics
        pampc_steps += d.values(pampc, "step_s")
        mpc_steps += mpc.diagnostics.values(mpc, "step_s")
        iterations += d.values(pampc, "iteration_s")
        linearisations += d.values(pampc, "linearisation_s")
        jacobians += d.values(pampc, "jacobian_s")
    cfg = scenario.controller.pampc
    results["controller_step_ms"] = timing_stats(pampc_steps)
    results["controller_mpc_step_ms"] = timing_stats(mpc_steps)
    results["controller_iteration_ms"] = timing_stats(iterations)
    results["controller_jacobian_share"] = float(np.sum(jacobians) / np.sum(iterations))
    results["controller_qp_build_share"] = float(np.sum(linearisations) / np.sum(iterations))
    results["controller_horizon"] = int(cfg.horizon)
    results["controller_iterations_per_step"] = int(cfg.iterations)
    _print("controller_step_ms", results["controller_step_ms"])
    _print("controller_mpc_step_ms", results["controller_mpc_step_ms"])
    _print("controller_iteration_ms", results["controller_iteration_ms"])
    print(f"{'controller_jacobian_share':28s} {results['controller_jacobian_share']:8.2f}   "
          f"(RK4 and projection Jacobians and residuals, of an RTI iteration; "
          f"N = {cfg.horizon}, K = {cfg.iterations})")
    print(f"{'controller_qp_build_share':28s} {results['controller_qp_build_share']:8.2f}   "
          f"(the same plus the QP's assembly; the rest is OSQP's update and solve)")

    # The converged NLP at states along the flown path, against a K-iteration RTI there.
    problem = pampc.problem
    solver = RtiSolver(problem)
    picks = np.linspace(0, len(times) - 10, 3 if args.quick else 8).astype(int)
    nlp_times, gaps = [], []
    for k in picks:
        data = horizon_data(problem, reference, times[k], pad, True)
        x_hat = states[k]
        guess = initial_guess(problem, x_hat, data)
        rti = solver.solve(x_hat, *guess, data, cfg.cold_start_iterations)
        optimum = solve_reference_nlp(problem, x_hat, data, solver="snopt")
        nlp_times.append(optimum.solve_time_s)
        if rti.ok and optimum.success:
            gaps.append(trajectory_cost(problem, x_hat, rti.u, data) / optimum.cost - 1.0)
    results["controller_nlp_ms"] = timing_stats(nlp_times)
    results["controller_nlp_solver"] = "snopt"
    results["controller_nlp_to_step_ratio"] = float(
        results["controller_nlp_ms"]["median"] / results["controller_step_ms"]["median"])
    results["controller_rti_cost_gap_max"] = float(np.max(gaps)) if gaps else None
    _print("controller_nlp_ms (snopt)", results["controller_nlp_ms"])
    print(f"{'controller_nlp_to_step_ratio':28s} {results['controller_nlp_to_step_ratio']:8.0f}x  "
          f"(converged NLP / one RTI step)")
    if gaps:
        print(f"{'controller_rti_cost_gap_max':28s} {100 * np.max(gaps):8.1e} %  "
              f"(cold-started K = {cfg.cold_start_iterations} RTI vs converged NLP, "
              f"{len(gaps)} states)")
    if not args.quick:
        data = horizon_data(problem, reference, times[picks[1]], pad, True)
        ipopt = solve_reference_nlp(problem, states[picks[1]], data, solver="ipopt")
        results["controller_nlp_ipopt_ms"] = 1e3 * ipopt.solve_time_s
        print(f"{'controller_nlp_ipopt_ms':28s} {1e3 * ipopt.solve_time_s:8.0f} ms     "
              f"(one solve, {'converged' if ipopt.success else 'not converged'})")
