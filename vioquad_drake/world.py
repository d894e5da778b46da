"""The world the vehicle flies in: ground, landing pad, and the pad's true state.

The pad frame A: origin at the pad's top-surface centre, z up, x along the pad's yaw.
"""

import dataclasses

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.paths import add_project_packages


def pad_pose(pad_config) -> RigidTransform:
    return RigidTransform(RollPitchYaw(0.0, 0.0, pad_config.yaw),
                          np.asarray(pad_config.position, dtype=float))


def pad_state_vector(X_WA: RigidTransform, v_W=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The pad's 13-state [p, v, q, omega_A], as the vehicle's true_state."""
    q = X_WA.rotation().ToQuaternion()
    return np.concatenate([X_WA.translation(), v_W, [q.w(), q.x(), q.y(), q.z()], np.zeros(3)])


@dataclasses.dataclass
class WorldHandles:
    X_WA: RigidTransform


def add_world(plant, scenario) -> WorldHandles:
    """Adds the ground and the pad to an unfinalised plant."""
    parser = Parser(plant, "world")
    add_project_packages(parser)
    parser.AddModels(url="package://vioquad_models/ground.sdf")
    X_WA = pad_pose(scenario.pad)
    size = scenario.pad.size
    # A flat pad lying on the ground, 1 mm proud of it so that it is never z-fought.
    plant.RegisterVisualGeometry(
        plant.world_body(), X_WA @ RigidTransform([0.0, 0.0, -0.001 + 0.001]),
        Box(size, size, 0.002), "landing_pad", np.array([0.9, 0.9, 0.9, 1.0]))
    plant.RegisterVisualGeometry(
        plant.world_body(), X_WA @ RigidTransform([size / 4, 0.0, 0.0015]),
        Box(size / 2, size / 10, 0.001), "landing_pad_heading", np.array([0.8, 0.1, 0.1, 1.0]))
    return WorldHandles(X_WA=X_WA)


def add_true_pad_state(builder, world: WorldHandles):
    """A source of the pad's true 13-state (still pad)."""
    source = builder.AddNamedSystem("true_pad_state", ConstantVectorSource(
        pad_state_vector(world.X_WA)))
    return source.get_output_port()
