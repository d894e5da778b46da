"""The air's force on the vehicle from its airspeed: rotor drag and body drag.

Rotor drag (Martin & Salaun 2010; PX4's Gazebo motor model): each rotor i feels
-c omega_i v_perp,i at its hub, v_perp,i the airspeed of the hub in the rotor plane and
omega_i = sqrt(T_i / k_T) its speed from its thrust. Body drag, quadratic, at the CoM in the
body axes: -k_j |v| v_j. Airspeed = vehicle velocity - wind velocity. In still air at rest
the force is exactly zero.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.rotations import quat_rotation_rows


def rotor_speeds(thrusts, thrust_coefficient: float) -> np.ndarray:
    """omega = sqrt(T / k_T), rad/s (a rotor without thrust does not turn)."""
    return np.sqrt(np.maximum(np.asarray(thrusts, dtype=float), 0.0) / thrust_coefficient)


def rotor_drag(R_WB, airspeed_W, omega, drag_coefficient: float) -> np.ndarray:
    """Forces (n, 3) in W: -c omega_i (v_i - (v_i . z_B) z_B), airspeed_W (n, 3) at the hubs."""
    z = R_WB[:, 2]
    v = np.atleast_2d(airspeed_W)
    perp = v - np.outer(v @ z, z)
    return -drag_coefficient * np.asarray(omega)[:, None] * perp


def drag_wrench(plant_state, thrusts, wind_W, hubs_B, thrust_coefficient: float,
                rotor_drag_coefficient: float, body_drag_coefficients) -> tuple:
    """(moment (3), force (3)) in W about the CoM: the rotor drag `rotor_drag` gives at each
    hub (airspeed v - wind + omega x h there) summed with its moments h x f, plus the body
    drag -k_j |v| v_j in the body axes. `plant_state` is Drake's 13 (q, p, omega_W, v_W).
    Plain floats: the plant evaluates it at every step, where numpy's per-call cost was most
    of its time."""
    qw, qx, qy, qz, _, _, _, wx, wy, wz, vx, vy, vz = plant_state
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    R = quat_rotation_rows(qw / n, qx / n, qy / n, qz / n)
    ax, ay, az = vx - wind_W[0], vy - wind_W[1], vz - wind_W[2]
    zx, zy, zz = R[0][2], R[1][2], R[2][2]                  # the rotor axis z_B in W
    # body drag, in B then back to W
    speed = math.sqrt(ax * ax + ay * ay + az * az)
    b = [-body_drag_coefficients[j] * speed * (R[0][j] * ax + R[1][j] * ay + R[2][j] * az)
         for j in range(3)]
    fx, fy, fz = (R[i][0] * b[0] + R[i][1] * b[1] + R[i][2] * b[2] for i in range(3))
    mx = my = mz = 0.0
    for (hx_b, hy_b, hz_b), thrust in zip(hubs_B, thrusts):
        hx = R[0][0] * hx_b + R[0][1] * hy_b + R[0][2] * hz_b
        hy = R[1][0] * hx_b + R[1][1] * hy_b + R[1][2] * hz_b
        hz = R[2][0] * hx_b + R[2][1] * hy_b + R[2][2] * hz_b
        px, py, pz = ax + wy * hz - wz * hy, ay + wz * hx - wx * hz, az + wx * hy - wy * hx
        along = px * zx + py * zy + pz * zz
        k = -rotor_drag_coefficient * math.sqrt(max(thrust, 0.0) / thrust_coefficient)
        rx, ry, rz = k * (px - along * zx), k * (py - along * zy), k * (pz - along * zz)
        fx, fy, fz = fx + rx, fy + ry, fz + rz
        mx, my, mz = mx + hy * rz - hz * ry, my + hz * rx - hx * rz, mz + hx * ry - hy * rx
    return [mx, my, mz], [fx, fy, fz]


class WindForce(LeafSystem):
    """Inputs `plant_state` (13, Drake's floating body: q, p, omega_W, v_W), `rotor_thrusts`
    (4, N), `wind_velocity` (3, W); output `spatial_forces`: the rotor drag at the hubs and
    the body drag, as one wrench at the body origin (the CoM)."""

    def __init__(self, body_index, rotor_poses_B, thrust_coefficient: float, aero_config):
        super().__init__()
        self._body_index = body_index
        self._hubs = [tuple(X.translation().tolist()) for X in rotor_poses_B]
        self._k_T = float(thrust_coefficient)
        self._c = float(aero_config.rotor_drag_coefficient)
        self._k = [float(k) for k in aero_config.body_drag]
        self._state = self.DeclareVectorInputPort("plant_state", 13)
        self._thrusts = self.DeclareVectorInputPort("rotor_thrusts", len(self._hubs))
        self._wind = self.DeclareVectorInputPort("wind_velocity", 3)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        """One wrench at the CoM: the rotor forces' sum and their moments about it (h_i x f_i),
        plus the body drag; the same as a force at each hub for the rigid body, and one
        pybind object instead of five at the plant's rate."""
        moment, force_W = drag_wrench(
            self._state.Eval(context).tolist(), self._thrusts.Eval(context).tolist(),
            self._wind.Eval(context).tolist(), self._hubs, self._k_T, self._c, self._k)
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(np.array(moment), np.array(force_W))
        output.set_value([force])
