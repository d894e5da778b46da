"""The moving landing pad: its commanded path (pure functions) and the systems around the
platform (the path as the plant's PD desired state; the pad's true 13-state from the plant).

Paths are centred on `pad.position`, keep the pad's yaw (the platform translates) and start
from rest (a plant's joints start at rest):
- `line`: back and forth along `heading`, +-`extent`, at `speed` between the ends, reversing
  with a constant `turn_accel` (a pure triangle wave would need infinite acceleration). It
  starts at rest at the -heading end (position - extent (cos heading, sin heading)). If the
  line is too short to reach `speed`, the peak speed is sqrt(2 turn_accel extent).
- `circle`: radius `extent`, counter-clockwise, starting at rest at angle `heading` (at
  position + extent (cos heading, sin heading)) and speeding up at `turn_accel` to `speed`.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.port_types import STATE_SIZE


def line_coordinate(t: float, extent: float, speed: float, accel: float):
    """(s, s_dot) of the back-and-forth profile at time t; s(0) = -extent at rest."""
    if extent <= 0.0 or speed <= 0.0:
        return 0.0, 0.0
    v = min(speed, math.sqrt(2.0 * accel * extent))
    d = v * v / (2.0 * accel)                  # braking distance at each end
    cruise = (extent - d) / v                  # time from the centre to the braking point
    turn = 2.0 * v / accel
    period = 4.0 * cruise + 2.0 * turn
    # The cycle below starts at the centre moving +; shift it to start at rest at -extent.
    tau = math.fmod(t + 3.0 * cruise + turn + v / accel, period)
    if tau < 0:
        tau += period
    if tau < cruise:
        return v * tau, v
    tau -= cruise
    if tau < turn:
        return (extent - d) + v * tau - 0.5 * accel * tau * tau, v - accel * tau
    tau -= turn
    if tau < 2.0 * cruise:
        return (extent - d) - v * tau, -v
    tau -= 2.0 * cruise
    if tau < turn:
        return -(extent - d) - v * tau + 0.5 * accel * tau * tau, -v + accel * tau
    tau -= turn
    return -(extent - d) + v * tau, v


def path_offset(motion, t: float):
    """(offset_xy, velocity_xy) of the pad from `pad.position` at time t."""
    if motion.kind == "still":
        return np.zeros(2), np.zeros(2)
    if motion.kind == "line":
        s, s_dot = line_coordinate(t, motion.extent, motion.speed, motion.turn_accel)
        d = np.array([math.cos(motion.heading), math.sin(motion.heading)])
        return s * d, s_dot * d
    if motion.kind == "circle":
        if motion.extent <= 0.0:
            return np.zeros(2), np.zeros(2)
        ramp = motion.speed / motion.turn_accel
        if t < ramp:
            arc, speed = 0.5 * motion.turn_accel * t * t, motion.turn_accel * t
        else:
            arc, speed = motion.speed * (t - 0.5 * ramp), motion.speed
        a = motion.heading + arc / motion.extent
        return (motion.extent * np.array([math.cos(a), math.sin(a)]),
                speed * np.array([-math.sin(a), math.cos(a)]))
    raise ValueError(f"key 'pad.motion.kind': unknown {motion.kind!r}")


def pad_top_height(pad) -> float:
    """z of frame A: on the platform's top for a moving pad."""
    return float(pad.position[2]) + (pad.motion.platform_height if pad.motion.kind != "still"
                                     else 0.0)


class PadPathSource(LeafSystem):
    """The platform's desired joint state [x, y, vx, vy] (world x and y of its centre)."""

    def __init__(self, pad):
        super().__init__()
        self._pad = pad
        self.DeclareVectorOutputPort("desired_state", 4, self._calc)

    def _calc(self, context, output):
        offset, velocity = path_offset(self._pad.motion, context.get_time())
        centre = np.asarray(self._pad.position[:2], dtype=float)
        output.SetFromVector(np.concatenate([centre + offset, velocity]))


class PadStateFromPlant(LeafSystem):
    """The pad's true 13-state [p, v, q_WA, omega_A] from the platform body's pose and velocity."""

    def __init__(self, plant, platform_body, X_PA: RigidTransform):
        super().__init__()
        self._index = int(platform_body.index())
        self._X_PA = X_PA
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self.DeclareVectorOutputPort("true_pad_state", STATE_SIZE, self._calc)

    def _calc(self, context, output):
        X_WP = self._poses.Eval(context)[self._index]
        V_WP = self._velocities.Eval(context)[self._index]
        X_WA = X_WP @ self._X_PA
        p_PA_W = X_WP.rotation() @ self._X_PA.translation()
        v_W = V_WP.translational() + np.cross(V_WP.rotational(), p_PA_W)
        omega_A = X_WA.rotation().inverse() @ V_WP.rotational()
        q = X_WA.rotation().ToQuaternion()
        output.SetFromVector(np.concatenate([X_WA.translation(), v_W,
                                             [q.w(), q.x(), q.y(), q.z()], omega_A]))
