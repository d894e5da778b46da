import pytest


@pytest.fixture(scope="module")
def scenario():
    """The default scenario (the thesis's values)."""
    from vioquad_drake.config.scenario import Scenario
    return Scenario()


@pytest.fixture(scope="module")
def camera(scenario):
    """The default down camera's model."""
    from vioquad_drake.core.camera_model import CameraModel
    return CameraModel.from_camera_config(scenario.sensors.down_camera)


# ---- VIO: the one rendered flight of the VIO tests ------------------------------------------


@pytest.fixture(scope="session")
def vio_flight(tmp_path_factory):
    """diagrams/vio_flight.yaml flown once per session on GtsamVio (30 s, rendered stereo and
    the noisy IMU) and recorded as EuRoC: see tests/vio_flight_fixture.py. Set
    VIOQUAD_VIO_FLIGHT=DIR to keep (and reuse) the rendering in DIR between sessions."""
    from tests.vio_flight_fixture import vio_flight_recording
    return vio_flight_recording(tmp_path_factory)


@pytest.fixture(scope="session")
def offline(vio_flight, tmp_path_factory):
    """`vioquad vio` over the recorded flight, replaying the online run's set-up."""
    import json

    from vioquad_drake.cli import main
    from vioquad_drake.estimation.vio.trajectory_metrics import read_tum

    from tests.vio_flight_fixture import replay_args
    tmp = tmp_path_factory.mktemp("vio_offline")
    out, report = tmp / "traj.txt", tmp / "report.json"
    assert main(["vio", str(vio_flight.euroc), "--out", str(out), "--json", str(report),
                 "--quiet", *replay_args(vio_flight)]) == 0
    return read_tum(out), json.loads(report.read_text())
