"""`FallbackEstimator`: attitude and height from the raw IMU, baro and rangefinder, running all
the time and never reading the VIO, so that the state-source switch has something independent
to fall back on when the VIO (or its gyro bias) is the fault.

Ports:
- in `imu` (6: specific force f_B, m/s^2, and omega_B, rad/s), `barometer` (2: [altitude in W,
  valid]) and `rangefinder` (2: [range along body -z, valid]); the last two only when the
  constructor says the vehicle has them. Their values are held between samples: a sample is
  new when it differs from the one before (sensor noise makes every real sample differ).
- out `attitude` (7: q_WB (w, x, y, z), omega_B minus the gyro bias; q = 0 until initialised),
  `vertical` (3: [z, v_z, valid]; valid while a baro or range sample was fused within 1 s) and
  `fallback_status` (7: [initialised, vertical valid, baro fused within 1 s, range fused within
  1 s, gyro bias (3)]).

Initialisation: the IMU still over a block of `rest.duration_s` (the VIO's rest test,
core/rest_test.py); then roll, pitch and the gyro bias from the block's means (`mahony`),
yaw and height the given initial ones, the baro bias and the rangefinder's offset from the
block's samples (`vertical_filter`). Then one Mahony step and one vertical Kalman step per IMU
sample (the update runs at the IMU rate).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.port_types import GRAVITY, IMU_SIZE
from vioquad_drake.core.rest_test import BlockMoments, RestTest, still
from vioquad_drake.core.rotations import quat_to_rotation
from vioquad_drake.estimation.fallback.mahony import MahonyGains, mahony_initial, mahony_step
from vioquad_drake.estimation.fallback.vertical_filter import (VerticalMemory, VerticalParams,
                                                               vertical_acceleration,
                                                               vertical_start, vertical_step,
                                                               vertical_valid)

ATTITUDE_SIZE, VERTICAL_SIZE, STATUS_SIZE = 7, 3, 7
FRESH_S = 1.0


# The rest test to initialise on: the VIO's (core/rest_test.py).
RestParams = RestTest


@dataclasses.dataclass(frozen=True)
class FallbackParams:
    mahony: MahonyGains = MahonyGains()
    vertical: VerticalParams = VerticalParams()
    rest: RestParams = RestParams()


@dataclasses.dataclass
class RestBlock:
    """One block of samples for the rest test (a block, not a sliding window: a fixed-size
    state; a block that is not still is dropped and a new one begun), with the barometer's and
    rangefinder's samples over it."""
    moments: BlockMoments = dataclasses.field(default_factory=BlockMoments)
    baro: list = dataclasses.field(default_factory=list)
    ranges: list = dataclasses.field(default_factory=list)

    @property
    def n(self) -> int:
        return self.moments.samples


def new_block(dt: float, rest: RestParams) -> RestBlock:
    return RestBlock(BlockMoments(per_block=max(1, int(round(rest.block_s / dt)))))


def block_at_rest(block: RestBlock, dt: float, rest: RestParams) -> bool:
    if block.n < 2 or block.n * dt < rest.duration_s - 1e-9:
        return False
    return still(block.moments.stats(), rest)          # no camera here


@dataclasses.dataclass
class FallbackMemory:
    initialised: bool = False
    q: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(4))
    gyro_bias: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    omega: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    vertical: VerticalMemory | None = None
    block: RestBlock = dataclasses.field(default_factory=RestBlock)
    last_baro: float = math.nan       # the newest sample seen, to tell a new one from a held one
    last_range: float = math.nan
    t_initialised: float = math.nan

    def __deepcopy__(self, memo):
        # fallback_step copies on write (dataclasses.replace, then new values assigned; the
        # rest block and the vertical memory replaced before they change): Drake's copy of
        # the state at each of its 400 Hz updates need not recurse.
        return dataclasses.replace(self)


def _new_sample(sample, last: float):
    """The sample's value if it is valid, finite and new; else None."""
    if sample is None or sample[1] < 0.5 or not np.isfinite(sample[0]) or sample[0] == last:
        return None
    return float(sample[0])


def fallback_step(mem: FallbackMemory, t: float, imu, baro, range_sample, dt: float,
                  initial_yaw: float, initial_height: float,
                  params: FallbackParams = FallbackParams()) -> FallbackMemory:
    """One IMU sample; `baro`, `range_sample`: the held [value, valid] or None (no sensor)."""
    mem = dataclasses.replace(mem)
    imu = np.asarray(imu, dtype=float)
    accel, gyro = imu[0:3], imu[3:6]
    new_baro, new_range = _new_sample(baro, mem.last_baro), _new_sample(range_sample, mem.last_range)
    mem.last_baro = new_baro if new_baro is not None else mem.last_baro
    mem.last_range = new_range if new_range is not None else mem.last_range
    if not np.all(np.isfinite(imu)):
        return mem                                  # hold everything
    if not mem.initialised:
        block = new_block(dt, params.rest) if mem.block.n == 0 else mem.block
        block = mem.block = dataclasses.replace(block, moments=dataclasses.replace(block.moments),
                                                baro=list(block.baro), ranges=list(block.ranges))
        block.moments.add(accel, gyro)
        if new_baro is not None:
            block.baro.append(new_baro)
        if new_range is not None:
            block.ranges.append(new_range)
        if block.n * dt >= params.rest.duration_s - 1e-9:
            if block_at_rest(block, dt, params.rest):
                _initialise(mem, t, initial_yaw, initial_height, params)
            else:
                mem.block = new_block(dt, params.rest)
        return mem
    g = params.mahony
    mem.q, mem.gyro_bias = mahony_step(mem.q, mem.gyro_bias, gyro, accel, dt, g.kp, g.ki,
                                       g.accel_band, g.bias_max, g.bias_rate_max)
    mem.omega = gyro - mem.gyro_bias
    R = quat_to_rotation(mem.q)
    mem.vertical = vertical_step(mem.vertical, dt, vertical_acceleration(R, accel), R,
                                 new_baro, new_range, params.vertical)
    return mem


def _initialise(mem, t, yaw, height, params):
    stats = mem.block.moments.stats()
    a_mean, g_mean = stats.accel_mean, stats.gyro_mean
    mem.q, mem.gyro_bias = mahony_initial(a_mean, g_mean, yaw, params.mahony.bias_max)
    mem.omega = np.zeros(3)
    cos_tilt = float(quat_to_rotation(mem.q)[2, 2])
    # The vertical accelerometer error at rest: |f| - g along gravity (the VIO's too).
    mem.vertical = vertical_start(height, mem.block.baro, mem.block.ranges, cos_tilt,
                                  float(np.linalg.norm(a_mean) - GRAVITY), params.vertical)
    mem.initialised, mem.t_initialised = True, float(t)
    mem.block = RestBlock()


def usable_attitude(attitude):
    """`attitude` (the output's 7) when the filter is initialised and it is finite, else None."""
    attitude = np.asarray(attitude, dtype=float)
    return attitude if np.all(np.isfinite(attitude)) and np.linalg.norm(attitude[0:4]) > 0.5 \
        else None


def usable_vertical(vertical):
    """[z, v_z] of `vertical` (the output's 3) when it is valid and finite, else None."""
    vertical = np.asarray(vertical, dtype=float)
    return vertical[0:2] if np.all(np.isfinite(vertical)) and vertical[2] > 0.5 else None


def attitude_output(mem: FallbackMemory) -> np.ndarray:
    if not mem.initialised:
        return np.zeros(ATTITUDE_SIZE)
    return np.concatenate([mem.q, mem.omega])


def vertical_output(mem: FallbackMemory, initial_height: float,
                    params: FallbackParams = FallbackParams()) -> np.ndarray:
    if not mem.initialised:
        return np.array([initial_height, 0.0, 0.0])
    v = mem.vertical
    return np.array([v.x[0], v.x[1], float(vertical_valid(v, FRESH_S, params.vertical))])


def status_output(mem: FallbackMemory, params: FallbackParams = FallbackParams()) -> np.ndarray:
    if not mem.initialised:
        return np.zeros(STATUS_SIZE)
    v = mem.vertical
    return np.concatenate([[1.0, float(vertical_valid(v, FRESH_S, params.vertical)),
                            float(v.t - v.t_baro <= FRESH_S), float(v.t - v.t_range <= FRESH_S)],
                           mem.gyro_bias])


class FallbackEstimator(LeafSystem):
    """See the module docstring. `rate_hz`: the IMU's rate (the update runs at it);
    `initial_yaw`, `initial_height`: the body's at rest at initialisation (W's z: the ground
    below take-off is 0)."""

    def __init__(self, rate_hz: float = 200.0, initial_yaw: float = 0.0,
                 initial_height: float = 0.0, with_barometer: bool = False,
                 with_rangefinder: bool = False, params: FallbackParams = FallbackParams()):
        super().__init__()
        self._dt = 1.0 / rate_hz
        self._yaw, self._height = float(initial_yaw), float(initial_height)
        self._params = params
        self._imu_in = self.DeclareVectorInputPort("imu", IMU_SIZE)
        self._baro_in = self.DeclareVectorInputPort("barometer", 2) if with_barometer else None
        self._range_in = (self.DeclareVectorInputPort("rangefinder", 2)
                          if with_rangefinder else None)
        self._memory = self.DeclareAbstractState(AbstractValue.Make(FallbackMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=self._dt, offset_sec=0.0,
                                                    update=self._update)
        ticket = {self.abstract_state_ticket(self._memory)}
        self.DeclareVectorOutputPort("attitude", ATTITUDE_SIZE, lambda c, out: out.SetFromVector(
            attitude_output(self._mem(c))), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("vertical", VERTICAL_SIZE, lambda c, out: out.SetFromVector(
            vertical_output(self._mem(c), self._height, params)), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "fallback_status", STATUS_SIZE,
            lambda c, out: out.SetFromVector(status_output(self._mem(c), params)),
            prerequisites_of_calc=ticket)

    def _mem(self, context) -> FallbackMemory:
        return context.get_abstract_state(self._memory).get_value()

    def memory(self, context) -> FallbackMemory:
        """The filter's memory (for tests and logs)."""
        return self._mem(context)

    def _update(self, context, state):
        def held(port):
            return None if port is None else port.Eval(context)
        mem = fallback_step(self._mem(context), context.get_time(), self._imu_in.Eval(context),
                            held(self._baro_in), held(self._range_in), self._dt, self._yaw,
                            self._height, self._params)
        state.get_mutable_abstract_state(self._memory).set_value(mem)
