"""Wind as an external force on the vehicle body: a constant plus seeded gusts.

The gust on each horizontal axis is a sum of sinusoids whose amplitudes follow a first-order
(Dryden-like) spectrum with the given corner frequency, random phases from the seed, scaled
to the requested RMS. It is a pure function of time, so a run is reproducible and the system
has no state.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem


class GustModel:
    def __init__(self, constant, gust_std: float, bandwidth_hz: float, seed: int,
                 components: int = 24):
        rng = np.random.default_rng(seed)
        self.constant = np.asarray(constant, dtype=float)
        self.freqs = np.geomspace(0.02, 8.0 * bandwidth_hz, components)
        # First-order spectrum: |H(f)|^2 = 1 / (1 + (f / fc)^2), bins of width df.
        df = np.gradient(self.freqs)
        power = df / (1.0 + (self.freqs / bandwidth_hz) ** 2)
        amps = np.sqrt(2.0 * power / power.sum()) * gust_std   # RMS of the sum = gust_std
        self.amplitudes = np.stack([amps, amps])               # x and y axes
        self.phases = rng.uniform(0.0, 2 * np.pi, size=(2, components))

    def force(self, t: float) -> np.ndarray:
        f = self.constant.copy()
        arg = 2 * np.pi * self.freqs * t + self.phases
        f[0:2] += np.sum(self.amplitudes * np.sin(arg), axis=1)
        return f


class WindForce(LeafSystem):
    """Output `spatial_forces`: the wind force applied at the body origin."""

    def __init__(self, body_index, gust_model: GustModel):
        super().__init__()
        self._body_index = body_index
        self._gusts = gust_model
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.p_BoBq_B = np.zeros(3)
        force.F_Bq_W = SpatialForce(np.zeros(3), self._gusts.force(context.get_time()))
        output.set_value([force])
