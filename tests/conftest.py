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


# ---- parallel runs (pytest-xdist, `make test`) ----------------------------------------------
# `--dist loadgroup` keeps an xdist_group on one worker. Every test that uses one of the
# project's session fixtures (a rendered flight, the outputs' run) joins that fixture's group,
# and a module with module- or class-scoped fixtures stays together, so each is computed once
# per run rather than once per worker; other tests are scheduled one by one. Groups are
# started in the order of the items (`--no-loadscope-reorder`), and the expensive ones (a
# session fixture or a slow test) come first so that both workers end near the same time.
# The tests marked `realtime` (wall-clock behaviour against the peer) form one group, started
# last: they never run beside each other, and come after the rendered flights.


def _project_fixtures(item, scopes):
    defs = getattr(item, "_fixtureinfo", None)
    if defs is None:
        return {}
    found = {}
    for name, fixturedefs in defs.name2fixturedefs.items():
        fixturedef = fixturedefs[-1]
        module = getattr(fixturedef.func, "__module__", "") or ""
        if fixturedef.scope in scopes and module.split(".")[0] == "tests":
            found[name] = fixturedef
    return found


def xdist_group_of(item):
    """(group name or None, 0 for a group to start early, 1 in order, 2 last)."""
    if item.get_closest_marker("realtime"):
        return "realtime", 2
    session = _project_fixtures(item, ("session",))
    # the root fixtures: those that need no other session fixture (offline needs vio_flight)
    roots = sorted(name for name, fd in session.items() if not set(fd.argnames) & set(session))
    if roots:
        return "session:" + roots[0], 0
    early = 0 if item.get_closest_marker("slow") else 1
    if _project_fixtures(item, ("module", "class", "package")):
        return "module:" + item.nodeid.split("::")[0], early
    return None, early


def pytest_collection_modifyitems(config, items):
    order = {}
    for index, item in enumerate(items):
        group, early = xdist_group_of(item)
        if group and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(group))
        order[item.nodeid] = (early, index)
    items.sort(key=lambda item: order[item.nodeid])
