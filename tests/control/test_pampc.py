"""`Pampc` as a LeafSystem, in closed loop with QuadrotorRateModel (2.1)."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from vioquad_drake.control.pampc import Pampc, perception_active
from vioquad_drake.core.port_types import (GRAVITY, KIND_HOLD, KIND_LANDING, KIND_TAKEOFF,
                                           PadEstimate)
from vioquad_drake.core.references import HoverReference

from tests.pampc_harness import (CAMERA, LANDING_START, TAU_MAX, default_landing_reference,
                                 fly_rate_model, model_state, pad_estimate, pampc_config,
                                 pixel_distances)

TOLERANCE = 1e-6      # OSQP's bound tolerance is cleared by the final clip


def in_bounds(controller, controls) -> bool:
    pb = controller.problem
    return bool(np.all(np.isfinite(controls))
                and np.all(controls >= pb.u_min - TOLERANCE)
                and np.all(controls <= pb.u_max + TOLERANCE))


def failures(controller):
    """(t, reason) of the steps that did not solve, from the controller's diagnostics."""
    return controller.diagnostics.values(controller, "failures")


def mpc(**overrides):
    return Pampc(pampc_config(**overrides), TAU_MAX, CAMERA, perception=False)


def test_hover_holds():
    controller = mpc()
    x0 = model_state([1.0, -2.0, 1.5], yaw=0.7)
    t, x, u = fly_rate_model(controller, HoverReference([1.0, -2.0, 1.5], 0.7), x0, 3.0)
    assert np.max(np.linalg.norm(x[:, 0:3] - [1.0, -2.0, 1.5], axis=1)) < 1e-3
    np.testing.assert_allclose(u[-1], [GRAVITY, 0.0, 0.0, 0.0], atol=1e-3)
    assert in_bounds(controller, u) and not failures(controller)


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_one_metre_step_settles_without_overshoot_beyond_ten_percent():
    controller = mpc()
    t, x, u = fly_rate_model(controller, HoverReference([1.0, 0.0, 1.0]),
                             model_state([0.0, 0.0, 1.0]), 5.0)
    overshoot = np.max(x[:, 0]) - 1.0
    assert overshoot < 0.10
    settled = t > 3.0
    assert np.all(np.abs(x[settled, 0] - 1.0) < 0.02)
    # The cost trades some height for the lateral move (thrust is cheap): it comes back.
    assert np.max(np.abs(x[:, 1])) < 1e-6 and np.max(np.abs(x[:, 2] - 1.0)) < 0.15
    assert np.all(np.abs(x[settled, 2] - 1.0) < 0.02)
    assert in_bounds(controller, u) and not failures(controller)


def test_landing_plan_is_tracked_within_one_centimetre_rms():
    reference = default_landing_reference()
    controller = mpc()
    t, x, u = fly_rate_model(controller, reference, model_state(LANDING_START),
                             reference.duration)
    x_d, _ = reference.sample_many(t)
    rms = np.sqrt(np.mean(np.sum((x[:, 0:3] - x_d[:, 0:3]) ** 2, axis=1)))
    assert rms < 0.01
    assert in_bounds(controller, u)


@pytest.mark.parametrize("bias", [(0.2, 0.2), (-0.2, 0.2)])
@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_perception_term_keeps_the_pad_nearer_the_image_centre(bias):
    """The same plan and the same disturbance (a persistent body-rate bias in the actuation,
    rad/s on x and y): the pad's mean pixel distance to the principal point along the flown
    path shrinks by at least 20 % with the perception weight."""
    reference = default_landing_reference()
    disturbance = [0.0, bias[0], bias[1], 0.0]
    means = {}
    for perception in (False, True):
        controller = Pampc(pampc_config(), TAU_MAX, CAMERA, perception=perception)
        _, x, u = fly_rate_model(controller, reference, model_state(LANDING_START),
                                 reference.duration, pad=pad_estimate(),
                                 control_bias=disturbance)
        distances = pixel_distances(x)
        assert np.all(np.isfinite(distances))      # the pad stays in front of the camera
        means[perception] = float(np.mean(distances))
        assert in_bounds(controller, u)
    assert means[True] <= 0.8 * means[False], means


@pytest.mark.slow      # by CPU time: make test-fast leaves it out
def test_disturbance_observer_removes_the_steady_height_error_of_a_thrust_loss():
    """0.5 m/s^2 of thrust lost in the actuation (a thrust-map error): the plain MPC settles
    below the reference (nothing in it integrates); with the observer the error vanishes."""
    steady = {}
    for tc in (0.0, 0.3):
        controller = Pampc(pampc_config(), TAU_MAX, CAMERA, perception=False,
                           disturbance_time_constant=tc)
        t, x, u = fly_rate_model(controller, HoverReference([0.0, 0.0, 1.0]),
                                 model_state([0.0, 0.0, 1.0]), 6.0,
                                 control_bias=[-0.5, 0.0, 0.0, 0.0])
        steady[tc] = float(np.mean(x[t > 4.0, 2]) - 1.0)
        assert in_bounds(controller, u)
    assert steady[0.0] < -0.005
    assert abs(steady[0.3]) < 0.1 * abs(steady[0.0])


def test_disturbance_observer_holds_zero_through_a_take_off():
    """Resting on the ground, the commands do not move the vehicle: on a take-off reference
    that must not be learnt as wind; on any other it is (as it should, in the air)."""
    learnt = {}
    for kind in (KIND_TAKEOFF, KIND_HOLD):
        controller = Pampc(pampc_config(), TAU_MAX, CAMERA, perception=False,
                           disturbance_time_constant=0.3)
        run = FixedInputs(controller, thirteen([0.0, 0.0, 0.1]),
                          HoverReference([0.0, 0.0, 1.0], kind=kind))
        run.advance(1.0)
        learnt[kind] = np.linalg.norm(controller.disturbance_estimate(run.context))
    assert learnt[KIND_TAKEOFF] == 0.0
    assert learnt[KIND_HOLD] > 0.5


def test_commands_stay_inside_the_bounds_when_the_reference_is_out_of_reach():
    controller = mpc()
    _, x, u = fly_rate_model(controller, HoverReference([30.0, -30.0, 20.0], 2.5),
                             model_state([0.0, 0.0, 1.0]), 2.0)
    assert in_bounds(controller, u)
    pb = controller.problem
    assert np.isclose(np.max(u[:, 0]), pb.u_max[0], atol=1e-3)     # it did saturate
    assert np.max(np.abs(u[:, 1:3])) > 0.9 * pb.u_max[1]


def perception_gate_cases():
    landing = default_landing_reference()
    seen = pad_estimate(t_last=1.0)
    lost = PadEstimate(X_WA=seen.X_WA, t_last=1.0, visible=False, valid=True)
    never = PadEstimate()
    hold = HoverReference([0, 0, 1], kind=KIND_HOLD)
    return landing, seen, lost, never, hold


def test_perception_term_only_on_a_landing_reference_with_the_pad_seen():
    landing, seen, lost, never, hold = perception_gate_cases()
    assert landing.kind == KIND_LANDING
    assert perception_active(landing, seen, 1.2, 0.5)
    assert not perception_active(hold, seen, 1.2, 0.5)
    assert not perception_active(landing, never, 1.2, 0.5)
    assert not perception_active(landing, None, 1.2, 0.5)
    assert perception_active(landing, lost, 1.3, 0.5)          # one frame missed
    assert not perception_active(landing, lost, 2.0, 0.5)      # lost for 1 s


class FixedInputs:
    """A lone Pampc under a Simulator with inputs fixed in its context."""

    def __init__(self, controller, state, reference):
        self.controller = controller
        self.simulator = Simulator(controller)
        self.context = self.simulator.get_mutable_context()
        self.set_state(state)
        controller.GetInputPort("reference").FixValue(self.context,
                                                      AbstractValue.Make(reference))

    def set_state(self, state):
        self.controller.GetInputPort("state_estimate").FixValue(self.context, np.asarray(state))

    def advance(self, t):
        self.simulator.AdvanceTo(t)
        return self.controller.GetOutputPort("control").Eval(self.context).copy()


def thirteen(position, velocity=(0.0, 0.0, 0.0)):
    return np.concatenate([model_state(position, 0.0, velocity), np.zeros(3)])


def test_nan_estimate_holds_the_shifted_plan_then_hovers():
    # The estimate is held, not flown: an observer would learn the commands' missing effect.
    controller = mpc(disturbance_time_constant=0.0)
    run = FixedInputs(controller, thirteen([0.0, 0.0, 1.0], [0.5, 0.0, 0.0]),
                      HoverReference([0.0, 0.0, 1.0]))
    run.advance(0.5)
    pb = controller.problem
    run.set_state(np.full(13, np.nan))
    period = 1.0 / pampc_config().rate_hz
    held = [run.advance(0.5 + period * (k + 1)) for k in range(5)]
    for u in held:
        assert np.all(np.isfinite(u)) and np.all(u >= pb.u_min) and np.all(u <= pb.u_max)
    # Braking from 0.5 m/s: the shifted plan still pitches back, not a hover command.
    assert not np.allclose(held[0], [GRAVITY, 0, 0, 0])
    later = run.advance(1.0)
    np.testing.assert_allclose(later, [GRAVITY, 0.0, 0.0, 0.0])
    assert all(reason == "non-finite state estimate" for _, reason in failures(controller))
    # A good estimate again: the controller recovers from a cold start.
    failed = len(failures(controller))
    run.set_state(thirteen([0.0, 0.0, 1.0]))
    u = run.advance(1.5)
    assert len(failures(controller)) == failed
    np.testing.assert_allclose(u, [GRAVITY, 0.0, 0.0, 0.0], atol=0.05)


class BrokenReference(HoverReference):
    """A plan gone bad mid-flight: every sample NaN once asked at or after `t_break`."""

    def __init__(self, position, t_break):
        super().__init__(position)
        self.t_break = t_break

    def sample_many(self, times):
        x, u = super().sample_many(times)
        if np.min(times) >= self.t_break:
            x[:] = np.nan
        return x, u


def test_failing_qp_keeps_outputs_finite_and_in_bounds_then_levels_the_vehicle():
    controller = mpc()
    tilted = thirteen([0.0, 0.0, 1.0])
    tilted[6:10] = [np.cos(0.15), np.sin(0.15), 0.0, 0.0]    # rolled 0.3 rad
    run = FixedInputs(controller, tilted, BrokenReference([0.0, 0.0, 1.0], t_break=0.25))
    run.advance(0.24)
    pb = controller.problem
    outputs = [run.advance(0.24 + 0.02 * (k + 1)) for k in range(15)]
    for u in outputs:
        assert np.all(np.isfinite(u)) and np.all(u >= pb.u_min) and np.all(u <= pb.u_max)
    assert failures(controller) and all(r == "non-finite QP data" for _, r in failures(controller))
    # While held: the shifted previous plan (rolling back), not yet the hover fallback.
    assert outputs[0][1] < -0.1 and outputs[0][0] != pytest.approx(GRAVITY / np.cos(0.3))
    # After the held steps: thrust for hover at this tilt and a roll rate back to level.
    final = outputs[-1]
    assert final[0] == pytest.approx(GRAVITY / np.cos(0.3), rel=1e-6)
    assert final[1] < -0.1 and abs(final[2]) < 1e-9 and final[3] == 0.0
