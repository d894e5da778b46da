"""The running integrals of the specific force and the body rate, for an IMU that reports the
mean over each sample period (`sensors.imu.sampling: mean`).

Drake's `Accelerometer` and `Gyroscope` give the value at an instant. The discrete plant holds
its acceleration constant over each step of `vehicle.time_step`, so the plant's motion is
piecewise linear in velocity; an IMU sampling that at instants sees one step in
period / time_step (at 200 Hz over 2 ms steps, 2 in 5) and misses the rest. A gear's impact
spends its velocity change in a step or two: point samples then catch all of it, scaled by
period / time_step, or none (dropped onto the ground from 0.2 m, the integrated accelerometer
kept 1.73 of the 1.96 m/s it should have lost). A real IMU's anti-alias filter and its
integrating decimation keep such an impulse whole; so does the mean of this integral over
each sample period, which ImuNoise reports.

`ImuIntegrator` runs at the plant's step (the same period, offset 0: its update and the
plant's are simultaneous, so at t_n it reads the plant state x_n and the acceleration of the
step that starts there). Its state is the integrals up to its last update and the values
there; its output `integral` (6: [specific force (3), body rate (3)], body axes) is the
integral up to the context's time, the last values held since (`advance_integral`).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import IMU_SIZE

# [t of the last update, values there (6), integrals up to it (6)]
STATE_SIZE = 1 + 2 * IMU_SIZE


def advance_integral(integral, value, t_last: float, t: float) -> np.ndarray:
    """The integral at t of a signal held at `value` since t_last, from `integral` at t_last."""
    return np.asarray(integral, dtype=float) + np.asarray(value, dtype=float) * (t - t_last)


def interval_mean(integral, previous_integral, t: float, t_previous: float) -> np.ndarray:
    """The mean of a signal over [t_previous, t] from its running integral at both ends."""
    return (np.asarray(integral, dtype=float) - np.asarray(previous_integral, dtype=float)) / (
        t - t_previous)


class ImuIntegrator(LeafSystem):
    """Inputs `accel` (3), `gyro` (3): the true specific force and body rate (body axes) at the
    current state; output `integral` (6) of both since t = 0. `time_step`: the plant's."""

    def __init__(self, time_step: float):
        super().__init__()
        self._accel = self.DeclareVectorInputPort("accel", 3)
        self._gyro = self.DeclareVectorInputPort("gyro", 3)
        self.DeclareDiscreteState(BasicVector(np.zeros(STATE_SIZE)))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=time_step, offset_sec=0.0,
                                                update=self._update)
        self.DeclareVectorOutputPort("integral", IMU_SIZE, self._calc_integral,
                                     prerequisites_of_calc={self.xd_ticket(),
                                                            self.time_ticket()})

    def _update(self, context, discrete_state):
        x = context.get_discrete_state_vector().value()
        t = context.get_time()
        integral = advance_integral(x[1 + IMU_SIZE:], x[1:1 + IMU_SIZE], x[0], t)
        value = np.concatenate([self._accel.Eval(context), self._gyro.Eval(context)])
        discrete_state.get_mutable_vector(0).SetFromVector(np.concatenate([[t], value, integral]))

    def _calc_integral(self, context, output):
        x = context.get_discrete_state_vector().value()
        output.SetFromVector(advance_integral(x[1 + IMU_SIZE:], x[1:1 + IMU_SIZE], x[0],
                                              context.get_time()))
