"""`QuadrotorRateModel`: the 10-state rate model (2.1) as a continuous LeafSystem, the idealised
vehicle that the MPC's own model is checked against (dynamics in `core.rate_model`)."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vioquad_drake.core.port_types import CONTROL_SIZE, GRAVITY, MODEL_STATE_SIZE
from vioquad_drake.core.rate_model import rate_model_dynamics


class QuadrotorRateModel(LeafSystem):
    """The model (2.1) as a continuous LeafSystem: input `control` (4), output `state` (10)."""

    def __init__(self, gravity: float = GRAVITY, initial_state=None):
        super().__init__()
        self._gravity = gravity
        x0 = np.zeros(MODEL_STATE_SIZE)
        x0[6] = 1.0
        if initial_state is not None:
            x0 = np.asarray(initial_state, dtype=float)
        self.DeclareContinuousState(BasicVector(x0))
        self.DeclareVectorInputPort("control", CONTROL_SIZE)
        self.DeclareVectorOutputPort("state", MODEL_STATE_SIZE, self._calc_state,
                                     prerequisites_of_calc={self.xc_ticket()})

    def _calc_state(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        u = self.get_input_port(0).Eval(context)
        derivatives.get_mutable_vector().SetFromVector(
            rate_model_dynamics(x, u, self._gravity))
