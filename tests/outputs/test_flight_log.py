"""FlightLog and ReferenceSampler: what is logged is what flowed on the ports."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from vioquad_drake.core.port_types import kind_code
from vioquad_drake.core.references import line_reference
from vioquad_drake.outputs.flight_log import FlightLog, ReferenceSampler


def test_reference_sampler_and_log_round_trip(tmp_path):
    ref = line_reference(0.0, [0, 0, 0], [1, 0, 0], 0.5, "search")
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(ref)))
    sampler = builder.AddSystem(ReferenceSampler())
    builder.Connect(source.get_output_port(), sampler.get_input_port())
    const = builder.AddSystem(ConstantVectorSource([1.0, 2.0, 3.0, 4.0]))
    log = FlightLog.add_to(builder, {"reference": sampler.get_output_port(),
                                     "control": const.get_output_port()}, 0.1, None)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(1.0)
    arrays = log.save_npz(simulator.get_context(), tmp_path / "log.npz")
    t, data = arrays["reference"]
    np.testing.assert_allclose(t, np.arange(0, 1.01, 0.1), atol=1e-12)
    assert np.all(data[:, 0] == kind_code("search"))
    expected = ref.sample_many(t)
    np.testing.assert_allclose(data[:, 1:11], expected[0], atol=1e-12)
    np.testing.assert_allclose(data[:, 11:15], expected[1], atol=1e-12)
    saved = np.load(tmp_path / "log.npz")
    np.testing.assert_allclose(saved["control"], np.tile([1, 2, 3, 4], (len(t), 1)))
    assert list(saved["control_columns"]) == ["tau", "wx", "wy", "wz"]
    assert "landing" in list(saved["reference_kinds"])
