"""How many RTI iterations per PAMPC step: K = 1, 2, 3 on the same landing plan (the planner's
default one, 1.5 m above the pad and 0.5 m off it, as bench/controller flies), perception on.

1. Warm-started closed loop on the rate model (2.1), as `Pampc` steps it: each 1/rate_hz the
   previous solution shifted by one period (`shift_solution`) is the guess, OSQP's multipliers
   carry over, K Gauss-Newton iterations, the first input applied for a period (RK4 in 4 sub
   steps). At 8 states along the way the RTI's cost (its inputs on their own rollout) against
   the converged NLP's (SNOPT) from the same state: the cost gap. Also the tracking RMS, the
   running cost (node 0's stage cost, averaged over the steps) and the CPU ms of a step.
2. The same plan flown by `Pampc` (controller.pampc.iterations = K) around SimVehicle, the
   rigid body with motor lag and the rate loop: tracking RMS and the largest error.
"""

import dataclasses
import time

import numpy as np

_START_OFFSET = np.array([-0.4, -0.3, 1.5])     # from the pad, as bench/controller


def _setup():
    from vioquad_drake.config.scenario import Scenario
    from vioquad_drake.core.camera_model import CameraModel
    from vioquad_drake.core.port_types import PadEstimate
    from vioquad_drake.planning.landing_planner import plan_landing
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    from vioquad_drake.vehicle.world import pad_pose
    scenario = Scenario()
    vehicle = SimVehicle(scenario.vehicle, scenario.world, scenario.pad)
    camera = CameraModel.from_camera_config(scenario.sensors.down_camera)
    X_WA = pad_pose(scenario.pad)
    start = X_WA.translation() + _START_OFFSET
    plan = plan_landing(0.0, start, np.zeros(3), np.zeros(3), 0.0, X_WA.translation(),
                        scenario.pad.yaw, np.zeros(3), scenario.planner, camera,
                        vehicle.params.rest_height)
    pad = PadEstimate(X_WA=X_WA, t_last=0.0, visible=True, valid=True)
    return scenario, vehicle.params, camera, plan, start, pad


def warm_loop(scenario, tau_max, camera, reference, start, pad, iterations: int,
              gap_points: int = 8) -> dict:
    """Part 1 of the module docstring for one K."""
    from vioquad_drake.control.pampc_problem import (PampcProblem, horizon_data, initial_guess,
                                                     model_step, shift_solution, stage_costs,
                                                     trajectory_cost)
    from vioquad_drake.control.pampc_reference_nlp import solve_reference_nlp
    from vioquad_drake.control.pampc_rti import RtiSolver
    cfg = scenario.controller.pampc
    pb = PampcProblem.from_config(cfg, tau_max, camera, True)
    solver = RtiSolver(pb)
    period = 1.0 / cfg.rate_hz
    steps = int(reference.duration / period)
    picks = set(np.linspace(5, steps - 10, gap_points).astype(int))
    x = np.concatenate([start, np.zeros(3), [1.0, 0.0, 0.0, 0.0]])
    prev = None
    errors, running, cpu, gaps, failures = [], [], [], [], 0
    for k in range(steps):
        t = k * period
        data = horizon_data(pb, reference, t, pad, True)
        begin = time.thread_time()
        guess = shift_solution(pb, *prev, period) if prev else initial_guess(pb, x, data)
        result = solver.solve(x, *guess, data, iterations)
        cpu.append(time.thread_time() - begin)
        failures += not result.ok
        prev = (result.x, result.u) if result.ok else guess
        u0 = pb.clip_input(prev[1][0])
        if k in picks:
            optimum = solve_reference_nlp(pb, x, data, solver="snopt")
            if optimum.success:
                gaps.append(trajectory_cost(pb, x, result.u, data) / optimum.cost - 1.0)
        running.append(stage_costs(pb, result.x, result.u, data)[0])
        errors.append(np.linalg.norm(x[0:3] - data.x_ref[0, 0:3]))
        for _ in range(4):
            x = model_step(x, u0, period / 4)
        x[6:10] /= np.linalg.norm(x[6:10])
    errors = np.array(errors)
    return dict(iterations=iterations, steps=steps, failures=int(failures),
                tracking_rms_m=float(np.sqrt(np.mean(errors ** 2))),
                running_cost=float(np.mean(running)),
                cost_gap_median=float(np.median(gaps)) if gaps else None,
                cost_gap_max=float(np.max(gaps)) if gaps else None,
                step_cpu_ms=float(1e3 * np.median(cpu)))


def sim_vehicle_loop(scenario, camera, reference, start, pad, iterations: int) -> dict:
    """Part 2 of the module docstring for one K."""
    from pydrake.common.value import AbstractValue
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import (ConstantValueSource, ConstantVectorSource,
                                            LogVectorOutput)

    from vioquad_drake.control.pampc import Pampc
    from vioquad_drake.vehicle.sim_vehicle import SimVehicle
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(SimVehicle(scenario.vehicle, scenario.world, scenario.pad))
    config = dataclasses.replace(scenario.controller.pampc, iterations=iterations)
    controller = builder.AddSystem(Pampc(config, vehicle.params.tau_max, camera))
    builder.Connect(vehicle.GetOutputPort("true_state"), controller.GetInputPort("state_estimate"))
    for port, value in (("reference", reference), ("pad_estimate", pad)):
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(value)))
        builder.Connect(source.get_output_port(), controller.GetInputPort(port))
    builder.Connect(controller.GetOutputPort("control"), vehicle.GetInputPort("control"))
    armed = builder.AddSystem(ConstantVectorSource([1.0, 1.0, 0.0]))
    builder.Connect(armed.get_output_port(), vehicle.GetInputPort("vehicle_command"))
    log = LogVectorOutput(vehicle.GetOutputPort("true_state"), builder, 0.01)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    vehicle_context = vehicle.GetMyMutableContextFromRoot(context)
    vehicle.set_body_state(vehicle_context, np.asarray(start, dtype=float), yaw=0.0)
    vehicle.set_rotor_thrusts(vehicle_context, np.full(4, vehicle.params.hover_rotor_thrust))
    simulator.AdvanceTo(reference.t_end)
    states = log.FindLog(context)
    x_d, _ = reference.sample_many(states.sample_times())
    err = np.linalg.norm(states.data().T[:, 0:3] - x_d[:, 0:3], axis=1)
    steps = controller.diagnostics.values(controller, "step_s")
    return dict(iterations=iterations, tracking_rms_m=float(np.sqrt(np.mean(err ** 2))),
                max_error_m=float(np.max(err)),
                failures=len(controller.diagnostics.values(controller, "failures")),
                step_wall_ms=float(1e3 * np.median(steps)))


def run(results: dict, args):
    scenario, params, camera, plan, start, pad = _setup()
    if not plan.success:
        print(f"pampc_iterations skipped: no landing plan ({plan.message})")
        return
    rows = []
    for k in (1, 2, 3):
        warm = warm_loop(scenario, params.tau_max, camera, plan.reference, start, pad, k,
                         3 if args.quick else 8)
        rigid = sim_vehicle_loop(scenario, camera, plan.reference, start, pad, k)
        rows.append(dict(warm_rate_model=warm, sim_vehicle=rigid))
        print(f"K = {k}: rate model  rms {1e3 * warm['tracking_rms_m']:6.2f} mm  running cost "
              f"{warm['running_cost']:8.4f}  cost gap median {warm['cost_gap_median']:9.2e} "
              f"max {warm['cost_gap_max']:9.2e}  step {warm['step_cpu_ms']:6.2f} ms CPU  "
              f"failures {warm['failures']}")
        print(f"       SimVehicle  rms {1e3 * rigid['tracking_rms_m']:6.2f} mm  max "
              f"{1e3 * rigid['max_error_m']:6.2f} mm  step {rigid['step_wall_ms']:6.2f} ms wall  "
              f"failures {rigid['failures']}")
    results["pampc_iterations"] = rows
