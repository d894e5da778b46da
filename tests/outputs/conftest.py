import pytest

from tests.mcap_run import landing_start_run


@pytest.fixture(scope="session")
def landing_start(tmp_path_factory):
    """The first seconds of the default scenario (VIO, PAMPC, the three cameras) beside the pad,
    with --mcap: see tests/mcap_run.py."""
    return landing_start_run(tmp_path_factory.mktemp("landing_start"))
