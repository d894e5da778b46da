"""MeshcatOverlay: references and trails appear in Meshcat, and in a recording from their time."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from vioquad_drake.core.references import line_reference
from vioquad_drake.outputs.meshcat_overlay import MeshcatOverlay


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="127.0.0.1"))


def test_overlay_draws_reference_and_trail(meshcat):
    meshcat.Delete()
    ref = line_reference(0.0, [0, 0, 0.1], [0, 0, 1.5], 0.5, "takeoff")
    builder = DiagramBuilder()
    state = np.concatenate([[1, 2, 3], np.zeros(3), [1, 0, 0, 0], np.zeros(3)])
    x = builder.AddSystem(ConstantVectorSource(state))
    r = builder.AddSystem(ConstantValueSource(AbstractValue.Make(ref)))
    overlay = builder.AddSystem(MeshcatOverlay(meshcat, 0.1, chunk_seconds=0.5))
    builder.Connect(x.get_output_port(), overlay.GetInputPort("true_state"))
    builder.Connect(r.get_output_port(), overlay.GetInputPort("reference"))
    simulator = Simulator(builder.Build())
    meshcat.StartRecording(frames_per_second=10.0)
    simulator.AdvanceTo(1.6)
    overlay.finish(1.6)
    meshcat.StopRecording()
    assert meshcat.HasPath("/overlay/reference/000_takeoff")
    assert meshcat.HasPath("/overlay/trail_true/0000")
    assert meshcat.HasPath("/overlay/trail_true/0002")
    # One reference object only, although the same reference arrived at every publish.
    assert not meshcat.HasPath("/overlay/reference/001_takeoff")
    packed = meshcat.get_mutable_recording()
    assert packed is not None
