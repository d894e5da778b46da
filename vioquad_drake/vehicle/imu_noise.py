"""The IMU's noise: white noise by density and bias random walks, sampled at the IMU rate,
over Drake's (noise-free) `Accelerometer` and `Gyroscope`.

The continuous-time model of Kalibr / EuRoC, discretised at dt = 1 / rate:
    y_k = x(t_k) + b_k + sigma_w / sqrt(dt) n_k,       b_k = b_{k-1} + sigma_b sqrt(dt) m_k,
with n_k, m_k standard normal. The normal samples come from a Drake `RandomSource` (input
`noise`, 12), so the diagram's `SetRandomContext(context, RandomGenerator(seed))` (called by
`vioquad sim` with the scenario seed) makes the noise reproducible. A scenario's
`faults.imu_bias_step` adds a constant to the bias from its time on.
With `vibration.enabled` the rotors' vibration, after the IMU's anti-alias filter and aliased
by its sampling (vehicle/imu_vibration.py), is added to the measurement (not to `imu_bias`):
input `rotor_thrusts` (4, N; declared always, read only then), the rotor angles in the state.
With `sampling: mean` (the default) the true part of a sample is the mean over the sample
period before it, from ImuIntegrator's running integral (input `integral`, read only then; the
first sample, with no period before it, is the instantaneous value); with `point`, the
instantaneous value of `accel` and `gyro` (vehicle/imu_integrator.py says why the mean).
Layout of `imu` and `imu_bias`: [accel (3, m/s^2), gyro (3, rad/s)], body axes.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import GRAVITY, IMU_SAMPLING, IMU_SIZE
from vioquad_drake.vehicle.imu_integrator import interval_mean
from vioquad_drake.vehicle.imu_vibration import (NUM_ROTORS, advance_phases, rotor_speeds,
                                                 vibration_model, vibration_sample)

NOISE_SIZE = 12      # white (accel 3, gyro 3), then walk (accel 3, gyro 3)
# imu (6), bias incl. step (6), sample time (1), rotor angles (4), rotor speeds (4), the true
# signal's integral at the sample (6: `sampling: mean`)
INTEGRAL = slice(13 + 2 * NUM_ROTORS, 19 + 2 * NUM_ROTORS)
STATE_SIZE = 19 + 2 * NUM_ROTORS


def white_noise_std(density: float, rate_hz: float) -> float:
    """Standard deviation of one sample of white noise of the given density."""
    return density * math.sqrt(rate_hz)


def walk_step_std(random_walk: float, rate_hz: float) -> float:
    """Standard deviation of one sample period's bias increment."""
    return random_walk / math.sqrt(rate_hz)


def bias_step(step_config, t: float) -> np.ndarray:
    """The fault's bias offset [accel, gyro] at time t (zeros before it or when off)."""
    if step_config is None or step_config.time < 0 or t < step_config.time:
        return np.zeros(IMU_SIZE)
    return np.concatenate([step_config.accel, step_config.gyro]).astype(float)


def noise_scales(config) -> tuple:
    """(white std (6), walk step std (6)) per sample for an `ImuConfig`."""
    white = np.repeat([white_noise_std(config.accel_noise_density, config.rate_hz),
                       white_noise_std(config.gyro_noise_density, config.rate_hz)], 3)
    if config.bias_walk:
        walk = np.repeat([walk_step_std(config.accel_random_walk, config.rate_hz),
                          walk_step_std(config.gyro_random_walk, config.rate_hz)], 3)
    else:
        walk = np.zeros(IMU_SIZE)
    return white, walk


def noisy_sample(true_imu, walk_bias, noise, white_std, walk_std, offset):
    """One sample: (measurement (6), new walk bias (6))."""
    noise = np.asarray(noise, dtype=float)
    new_bias = np.asarray(walk_bias, dtype=float) + walk_std * noise[IMU_SIZE:]
    return np.asarray(true_imu) + new_bias + offset + white_std * noise[:IMU_SIZE], new_bias


class ImuNoise(LeafSystem):
    """Inputs `accel` (3), `gyro` (3) (true specific force and rate, body axes), `integral` (6:
    their integrals, ImuIntegrator's; read only with `sampling: mean`), `noise` (12),
    `rotor_thrusts` (4, N: read only with vibration on); outputs `imu` (6), `imu_bias` (6: the
    bias in the current sample, fault step included) and `imu_time` (1: the current sample's
    time, -1 before the first). Vibration needs the vehicle's `thrust_coefficient`,
    N/(rad/s)^2, and `hover_thrust` per rotor, N."""

    def __init__(self, config, bias_step_config=None, *, thrust_coefficient=None,
                 hover_thrust=None):
        super().__init__()
        if config.sampling not in IMU_SAMPLING:
            raise ValueError(f"ImuNoise: sampling must be one of {IMU_SAMPLING}, got "
                             f"{config.sampling!r}")
        self._mean = config.sampling == "mean"
        self._white, self._walk = noise_scales(config)
        self._step = bias_step_config
        self._vibration = None
        if config.vibration.enabled:
            if thrust_coefficient is None or hover_thrust is None:
                raise ValueError("ImuNoise: vibration needs thrust_coefficient and hover_thrust")
            self._vibration = vibration_model(config.vibration, thrust_coefficient, hover_thrust)
        self._accel = self.DeclareVectorInputPort("accel", 3)
        self._gyro = self.DeclareVectorInputPort("gyro", 3)
        self._integral = self.DeclareVectorInputPort("integral", IMU_SIZE)
        self._noise = self.DeclareVectorInputPort("noise", NOISE_SIZE)
        self._thrusts = self.DeclareVectorInputPort("rotor_thrusts", NUM_ROTORS)
        b0 = np.concatenate([config.accel_bias_initial, config.gyro_bias_initial]).astype(float)
        # Before the first sample: at rest, level, with the initial bias; rotors at angle 0.
        initial = np.concatenate([np.array([0.0, 0.0, GRAVITY, 0.0, 0.0, 0.0]) + b0, b0, [-1.0],
                                  np.zeros(2 * NUM_ROTORS), np.zeros(IMU_SIZE)])
        self.DeclareDiscreteState(BasicVector(initial))
        # An unrestricted update, like the cameras' image holds: it runs before the plant's
        # step at the same instant, so every sensor sample at t sees the plant state of t.
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=1.0 / config.rate_hz,
                                                    offset_sec=0.0, update=self._update)
        self.DeclareVectorOutputPort("imu", IMU_SIZE, self._calc_imu,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("imu_bias", IMU_SIZE, self._calc_bias,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("imu_time", 1, self._calc_time,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, state):
        t = context.get_time()
        x = context.get_discrete_state_vector().CopyToVector()
        offset = bias_step(self._step, t)
        walk_bias = x[6:12] - bias_step(self._step, x[12])   # the state holds walk + step
        integral = self._integral.Eval(context) if self._mean else x[INTEGRAL]
        if self._mean and x[12] >= 0.0:
            true_imu = interval_mean(integral, x[INTEGRAL], t, x[12])
        else:      # `point`, or the first sample: no period before it
            true_imu = np.concatenate([self._accel.Eval(context), self._gyro.Eval(context)])
        y, walk_bias = noisy_sample(true_imu, walk_bias, self._noise.Eval(context),
                                    self._white, self._walk, offset)
        rotors = x[13:13 + 2 * NUM_ROTORS]
        if self._vibration is not None:
            rotors, vibration = self._vibrate(context, t, x)
            y = y + vibration
        state.get_mutable_discrete_state().get_mutable_vector(0).SetFromVector(
            np.concatenate([y, walk_bias + offset, [t], rotors, integral]))

    def _vibrate(self, context, t, x):
        """(rotor angles and speeds (8), vibration (6)) at this sample."""
        model = self._vibration
        thrusts = self._thrusts.Eval(context)
        omega = rotor_speeds(thrusts, model.thrust_coefficient, model.factors)
        if x[12] < 0.0:      # the first sample: the rotors' angles start here
            theta = x[13:13 + NUM_ROTORS]
        else:
            theta = advance_phases(x[13:13 + NUM_ROTORS],
                                   x[13 + NUM_ROTORS:13 + 2 * NUM_ROTORS], omega, t - x[12])
        return (np.concatenate([theta, omega]),
                vibration_sample(model, theta, omega, thrusts))

    def _calc_imu(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[0:6])

    def _calc_bias(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[6:12])

    def _calc_time(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[12:13])
