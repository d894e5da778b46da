"""The world the vehicle flies in: ground, walls and obstacles, the landing pad, and the pad's
true state.

The pad frame A: origin at the pad's top-surface centre, z up, x along the pad's yaw. The pad
is the textured mesh of `scenario.pad.layout` (tools/make_landing_pad.py), scaled to
`pad.size`. A still pad lies on the ground (on a pedestal with collision if its z > 0); a
moving pad rides a platform `platform_height` tall, joint-driven (prismatic x and y with
Drake's implicit PD actuators) along the path of `pad_motion`, with collision geometry so
that the vehicle lands on it and rides it. The world's meshes are tools/make_world_textures.py's.
"""

import dataclasses

import numpy as np
from pydrake.geometry import (Box, GeometryInstance, IllustrationProperties, Mesh,
                              PerceptionProperties, RenderLabel)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import (FixedOffsetFrame, PdControllerGains, PrismaticJoint,
                                    SpatialInertia, UnitInertia)
from pydrake.systems.primitives import ConstantVectorSource

from vioquad_drake.core.pad_layout import load_pad_layout
from vioquad_drake.core.paths import add_project_packages, resolve
from vioquad_drake.vehicle.pad_motion import (PadPathSource, PadStateFromPlant, pad_top_height,
                                              path_offset)

PAD_FRICTION = CoulombFriction(static_friction=0.9, dynamic_friction=0.8)
PLATFORM_MASS = 20.0        # kg: heavy next to the 1.5 kg vehicle, so a landing barely moves it
PLATFORM_BANDWIDTH = 20.0   # rad/s of the platform's PD tracking
PLATFORM_COLOUR = np.array([0.35, 0.36, 0.4, 1.0])
WALLS = (-5.0, 9.0)         # the textured world's walls (tools/make_world_textures.py), x and y


def pad_pose(pad_config, t: float = 0.0) -> RigidTransform:
    """The pad's commanded pose X_WA at time t (the true one is the `true_pad_state` port)."""
    offset, _ = path_offset(pad_config.motion, t)
    p = np.array([pad_config.position[0] + offset[0], pad_config.position[1] + offset[1],
                  pad_top_height(pad_config)])
    return RigidTransform(RollPitchYaw(0.0, 0.0, pad_config.yaw), p)


def pad_state_vector(X_WA: RigidTransform, v_W=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The pad's 13-state [p, v, q, omega_A], as the vehicle's true_state."""
    q = X_WA.rotation().ToQuaternion()
    return np.concatenate([X_WA.translation(), v_W, [q.w(), q.x(), q.y(), q.z()], np.zeros(3)])


@dataclasses.dataclass
class WorldHandles:
    X_WA: RigidTransform                 # at t = 0
    plant: object = None
    pad_config: object = None
    layout: object = None                # PadLayout at the scenario's pad size
    platform: object = None              # the moving platform's body, or None
    platform_instance: object = None
    X_PA: RigidTransform = None          # pad frame on the platform body


def _register_pad_mesh(plant, body, X_BA, layout):
    """The textured pad, seen by the cameras and in Meshcat (its MTL gives the texture)."""
    mesh = Mesh(str(layout.mesh_path), layout.pad_size / (layout.mesh_size or layout.pad_size))
    instance = GeometryInstance(X_BA, mesh, "landing_pad")
    instance.set_illustration_properties(IllustrationProperties())
    perception = PerceptionProperties()
    perception.AddProperty("label", "id", RenderLabel(int(body.index()) + 1))
    instance.set_perception_properties(perception)
    plant.RegisterVisualGeometry(body, instance)


def add_world(plant, wc, pad) -> WorldHandles:
    """Adds the ground and surroundings (`wc`: WorldConfig) and the pad (`pad`: PadConfig) to an
    unfinalised plant."""
    parser = Parser(plant, "world")
    add_project_packages(parser)
    if wc.textured:
        parser.AddModels(url="package://vioquad_models/world/world.sdf")
    else:
        parser.AddModels(url="package://vioquad_models/ground.sdf")
    if wc.obstacles:
        parser.AddModels(url="package://vioquad_models/world/obstacles.sdf")

    layout = load_pad_layout(resolve(pad.layout), pad_size=pad.size)
    X_WA = pad_pose(pad)
    handles = WorldHandles(X_WA=X_WA, plant=plant, pad_config=pad, layout=layout)
    if pad.motion.kind == "still":
        _add_still_pad(plant, pad, layout, X_WA)
    else:
        _add_platform(plant, pad, layout, handles)
    return handles


def _add_still_pad(plant, pad, layout, X_WA):
    world = plant.world_body()
    _register_pad_mesh(plant, world, X_WA, layout)
    height = float(pad.position[2])
    if height > 0.005:   # a raised pad stands on a pedestal the vehicle can land on
        X_WS = X_WA @ RigidTransform([0.0, 0.0, -height / 2 - 0.0005])
        box = Box(pad.size, pad.size, height - 0.001)
        plant.RegisterVisualGeometry(world, X_WS, box, "pad_pedestal", PLATFORM_COLOUR)
        plant.RegisterCollisionGeometry(world, X_WA @ RigidTransform([0.0, 0.0, -height / 2]),
                                        Box(pad.size, pad.size, height), "pad_pedestal",
                                        PAD_FRICTION)


def check_pad_path(pad, walls=WALLS):
    """A moving pad's path must keep the platform inside the walls."""
    from vioquad_drake.config.loader import ScenarioError
    reach = pad.motion.extent + pad.size / np.sqrt(2.0)
    for axis, name in enumerate("xy"):
        c = float(pad.position[axis])
        if c - reach < walls[0] or c + reach > walls[1]:
            raise ScenarioError(
                f"key 'pad.motion.extent': a {pad.motion.kind} of {pad.motion.extent} m around "
                f"pad.position {list(pad.position)} takes the platform through the walls "
                f"({name} in [{walls[0]}, {walls[1]}] m)")


def _add_platform(plant, pad, layout, handles: WorldHandles):
    """A platform on two prismatic joints (world x, then y) with PD actuators."""
    check_pad_path(pad)
    h = pad.motion.platform_height
    instance = plant.AddModelInstance("pad_platform")
    carriage = plant.AddRigidBody("pad_carriage", instance, SpatialInertia(
        1.0, np.zeros(3), UnitInertia.SolidBox(0.1, 0.1, 0.1)))
    platform = plant.AddRigidBody("pad_platform", instance, SpatialInertia(
        PLATFORM_MASS, np.zeros(3), UnitInertia.SolidBox(pad.size, pad.size, h)))
    # The platform body's origin is at its centre, h/2 below the pad surface.
    rail = plant.AddFrame(FixedOffsetFrame("pad_rail", plant.world_frame(), RigidTransform(
        [0.0, 0.0, float(pad.position[2]) + h / 2])))
    joint_x = plant.AddJoint(PrismaticJoint("pad_x", rail, carriage.body_frame(), [1, 0, 0]))
    joint_y = plant.AddJoint(PrismaticJoint("pad_y", carriage.body_frame(),
                                            platform.body_frame(), [0, 1, 0]))
    x0 = pad_pose(pad).translation()
    joint_x.set_default_translation(x0[0])
    joint_y.set_default_translation(x0[1])
    for joint, mass in ((joint_x, PLATFORM_MASS + 1.0), (joint_y, PLATFORM_MASS)):
        actuator = plant.AddJointActuator(f"{joint.name()}_motor", joint)
        w = PLATFORM_BANDWIDTH
        actuator.set_controller_gains(PdControllerGains(p=mass * w * w, d=2.0 * mass * w))

    X_PA = RigidTransform(RollPitchYaw(0.0, 0.0, pad.yaw), [0.0, 0.0, h / 2])
    _register_pad_mesh(plant, platform, X_PA, layout)
    body_box = Box(pad.size, pad.size, h - 0.001)
    plant.RegisterVisualGeometry(platform, X_PA @ RigidTransform([0.0, 0.0, -h / 2 - 0.0005]),
                                 body_box, "platform_visual", PLATFORM_COLOUR)
    # Collision: the top at the pad surface, the bottom 1 cm clear of the ground.
    plant.RegisterCollisionGeometry(platform, X_PA @ RigidTransform([0.0, 0.0, -(h - 0.01) / 2]),
                                    Box(pad.size, pad.size, h - 0.01), "platform_collision",
                                    PAD_FRICTION)
    handles.platform, handles.platform_instance, handles.X_PA = platform, instance, X_PA


def add_true_pad_state(builder, world: WorldHandles):
    """The pad's true 13-state: a constant for a still pad; from the platform's body pose and
    velocity for a moving one (which also drives the platform along its path)."""
    if world.platform is None:
        source = builder.AddNamedSystem("true_pad_state", ConstantVectorSource(
            pad_state_vector(world.X_WA)))
        return source.get_output_port()
    plant = world.plant
    path = builder.AddNamedSystem("pad_path", PadPathSource(world.pad_config))
    builder.Connect(path.get_output_port(),
                    plant.get_desired_state_input_port(world.platform_instance))
    state = builder.AddNamedSystem("true_pad_state", PadStateFromPlant(
        plant, world.platform, world.X_PA))
    builder.Connect(plant.get_body_poses_output_port(), state.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    state.GetInputPort("body_spatial_velocities"))
    return state.get_output_port()
