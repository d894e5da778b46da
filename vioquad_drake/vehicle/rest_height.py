"""`model_rest_height`: h_r of a vehicle model, the height of its body origin when it rests on
its gear (the lowest collision point below the origin), read from the model alone, without
building the simulated vehicle."""


def model_rest_height(model_url: str) -> float:
    """h_r of the model at `model_url` (package:// or file://, as `vehicle.model` gives it)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from vioquad_drake.core.paths import add_project_packages
    from vioquad_drake.vehicle.sim_vehicle import lowest_collision_point
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    add_project_packages(parser)
    (model,) = parser.AddModels(url=model_url)
    body = plant.GetBodyByName("base_link", model)
    plant.Finalize()
    return -lowest_collision_point(plant, scene_graph, body)


def model_mass(model_url: str) -> float:
    """Mass of the body `base_link` of the model at `model_url`, kg (tau_max = rotors x their
    thrust limit / mass), without building the simulated vehicle."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from vioquad_drake.core.paths import add_project_packages
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_project_packages(parser)
    (model,) = parser.AddModels(url=model_url)
    return float(plant.GetBodyByName("base_link", model).default_mass())
