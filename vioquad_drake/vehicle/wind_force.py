"""The air's force on the vehicle from its airspeed: rotor drag and body drag.

Rotor drag (Martin & Salaun 2010; PX4's Gazebo motor model): each rotor i feels
-c omega_i v_perp,i at its hub, v_perp,i the airspeed of the hub in the rotor plane and
omega_i = sqrt(T_i / k_T) its speed from its thrust. Body drag, quadratic, at the CoM in the
body axes: -k_j |v| v_j. Airspeed = vehicle velocity - wind velocity. In still air at rest
the force is exactly zero.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from vioquad_drake.core.rotations import cross, quat_to_rotation, skew


def rotor_speeds(thrusts, thrust_coefficient: float) -> np.ndarray:
    """omega = sqrt(T / k_T), rad/s (a rotor without thrust does not turn)."""
    return np.sqrt(np.maximum(np.asarray(thrusts, dtype=float), 0.0) / thrust_coefficient)


def rotor_drag(R_WB, airspeed_W, omega, drag_coefficient: float) -> np.ndarray:
    """Forces (n, 3) in W: -c omega_i (v_i - (v_i . z_B) z_B), airspeed_W (n, 3) at the hubs."""
    z = R_WB[:, 2]
    v = np.atleast_2d(airspeed_W)
    perp = v - np.outer(v @ z, z)
    return -drag_coefficient * np.asarray(omega)[:, None] * perp


def body_drag(R_WB, airspeed_W, coefficients) -> np.ndarray:
    """Force (3) in W: -k_j |v| v_j in the body axes."""
    v_B = R_WB.T @ np.asarray(airspeed_W, dtype=float)
    return R_WB @ (-np.asarray(coefficients) * np.linalg.norm(v_B) * v_B)


def aerodynamic_forces(plant_state, thrusts, wind_W, rotor_positions_B, thrust_coefficient,
                       rotor_drag_coefficient, body_drag_coefficients):
    """(rotor forces (4, 3) in W at the hubs, body force (3) in W at the CoM, the hubs'
    offsets from the CoM (4, 3) in W)."""
    q, v, w = plant_state[0:4], plant_state[10:13], plant_state[7:10]
    R = quat_to_rotation(q / np.linalg.norm(q))
    air = v - wind_W
    hubs_W = rotor_positions_B @ R.T                       # hub offsets from the CoM, in W
    air_hubs = air + hubs_W @ skew(w).T                  # w x h per hub (np.cross is slow)
    omega = rotor_speeds(thrusts, thrust_coefficient)
    return (rotor_drag(R, air_hubs, omega, rotor_drag_coefficient),
            body_drag(R, air, body_drag_coefficients), hubs_W)


class WindForce(LeafSystem):
    """Inputs `plant_state` (13, Drake's floating body: q, p, omega_W, v_W), `rotor_thrusts`
    (4, N), `wind_velocity` (3, W); output `spatial_forces`: the rotor drag at the hubs and
    the body drag, as one wrench at the body origin (the CoM)."""

    def __init__(self, body_index, rotor_poses_B, thrust_coefficient: float, aero_config):
        super().__init__()
        self._body_index = body_index
        self._hubs = np.array([X.translation() for X in rotor_poses_B])
        self._k_T = float(thrust_coefficient)
        self._c = float(aero_config.rotor_drag_coefficient)
        self._k = np.asarray(aero_config.body_drag, dtype=float)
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
        rotors, body, hubs_W = aerodynamic_forces(
            self._state.Eval(context), self._thrusts.Eval(context), self._wind.Eval(context),
            self._hubs, self._k_T, self._c, self._k)
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(cross(hubs_W, rotors).sum(axis=0), rotors.sum(axis=0) + body)
        output.set_value([force])
