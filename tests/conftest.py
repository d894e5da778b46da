import sys
from pathlib import Path

# Test helpers (closed_loop.py, ...) live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))


# ---- VIO (issue 7): the one rendered flight of the VIO tests ---------------------------------
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def vio_flight(tmp_path_factory):
    """diagrams/vio_flight.yaml flown once per session on GtsamVio (30 s, rendered stereo and
    the noisy IMU) and recorded as EuRoC: see tests/vio_flight_fixture.py. Set
    VIOQUAD_VIO_FLIGHT=DIR to keep (and reuse) the rendering in DIR between sessions."""
    from vio_flight_fixture import vio_flight_recording
    return vio_flight_recording(tmp_path_factory)
