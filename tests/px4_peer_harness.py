"""Shared set-up of the MAVLink tests: the interface's link and tools/fake_px4.py's peer, both
on 127.0.0.1 with ports the kernel picks (udpin on port 0), the peer in a thread."""

import contextlib
import time
from pathlib import Path

from vioquad_drake._data.tools.fake_px4 import FakePx4
from vioquad_drake._data.tools.px4_commander import Px4Params
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.core.paths import DIAGRAMS_DIR
from vioquad_drake.hardware.mavlink_link import MavlinkLink, local_port, mavlink

LOOPBACK_ANY_PORT = "udpin:127.0.0.1:0"


def hover_scenario(*overrides):
    return load_scenario(DIAGRAMS_DIR / "hardware_hover.yaml",
                         [f"vehicle.mavlink.url={LOOPBACK_ANY_PORT}", *overrides])


@contextlib.contextmanager
def link_and_peer(scenario=None, peer_kwargs=None, lockstep=False, wait=True):
    """(link, peer), both running; both stopped on exit whatever happened."""
    scenario = scenario or hover_scenario()
    link = MavlinkLink(scenario.vehicle.mavlink, lockstep=lockstep).start()
    peer = None
    try:
        port = local_port(link.conn)
        peer = FakePx4(scenario, url=f"udpout:127.0.0.1:{port}", lockstep=lockstep,
                       **(peer_kwargs or {})).start()
        if wait:
            assert link.wait_link(5.0), "no heartbeat from the peer"
        yield link, peer
    finally:
        if peer is not None:
            peer.stop()
        link.close()


def stream_setpoints(link, seconds, thrust=0.0, rates=(0.0, 0.0, 0.0), rate_hz=50.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.send_setpoint(link.now(), thrust, rates)
        time.sleep(1.0 / rate_hz)


def wait_for(predicate, timeout, period=0.01):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def wait_command(handle, timeout=3.0):
    assert wait_for(lambda: handle.done, timeout), f"{handle.name} never resolved: {handle}"
    return handle


def set_mode(link, main, sub=0, name="mode"):
    return link.command(mavlink.MAV_CMD_DO_SET_MODE,
                        (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub), name=name)


def arm(link, value=1.0, force=False):
    return link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                        (value, 21196.0 if force else 0.0), name="arm" if value else "disarm")


__all__ = ["FakePx4", "Px4Params", "hover_scenario", "link_and_peer", "stream_setpoints",
           "wait_for", "wait_command", "set_mode", "arm", "Path"]


def vehicle_on_link(scenario, link, latch, command=(0.0, 0.0, 0.0), state_estimate=None):
    """A MavlinkVehicle on `link` fed constant inputs (hover thrust, `command`, optionally a
    `state_estimate`), in a real-time Simulator started now (`vehicle.epoch` = the link's
    clock). Returns (simulator, vehicle)."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from vioquad_drake.core.port_types import GRAVITY
    from vioquad_drake.hardware.mavlink_vehicle import MavlinkVehicle
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(MavlinkVehicle(scenario.vehicle.mavlink, link, latch))
    inputs = [("control", [GRAVITY, 0.0, 0.0, 0.0]), ("vehicle_command", list(command))]
    if state_estimate is not None:
        inputs.append(("state_estimate", np.asarray(state_estimate, float)))
    for port, value in inputs:
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), vehicle.GetInputPort(port))
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    vehicle.epoch = link.now()
    return simulator, vehicle
