"""h_r read from a vehicle model alone: the height of the body origin above the ground when the
model rests on its lowest collision geometry."""

import pytest

from vioquad_drake.config.scenario import Scenario
from vioquad_drake.vehicle.rest_height import model_rest_height

SDF = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="probe">
    <link name="base_link">
      <inertial><mass>1.0</mass></inertial>
      <collision name="skid">
        <pose>0 0 -0.1 0 0 0</pose>
        <geometry><box><size>0.4 0.2 0.3</size></box></geometry>
      </collision>
      <collision name="ball">
        <pose>0.3 0 -0.05 0 0 0</pose>
        <geometry><sphere><radius>0.05</radius></sphere></geometry>
      </collision>
    </link>
  </model>
</sdf>
"""


def test_the_packaged_quadrotor_rests_on_its_feet():
    # Four foot spheres of radius 0.012 m centred 0.088 m below the body origin.
    assert model_rest_height(Scenario().vehicle.model) == pytest.approx(0.100, abs=1e-12)


def test_the_lowest_of_boxes_and_spheres_decides(tmp_path):
    # The box's bottom face at -0.1 - 0.15 = -0.25 m is below the sphere's bottom at -0.10 m.
    path = tmp_path / "probe.sdf"
    path.write_text(SDF)
    assert model_rest_height(path.as_uri()) == pytest.approx(0.25, abs=1e-12)
