"""What the MAVLink side shares: pymavlink for MAVLink 2, connections, the telemetry
snapshot, command handles and the receive thread's sleep (the link itself is mavlink_link.py)."""

import collections
import dataclasses
import os

import numpy as np

os.environ["MAVLINK20"] = "1"          # ODOMETRY needs MAVLink 2; read when mavutil is imported
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
if mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    raise ImportError("pymavlink was imported for MAVLink 1 before vioquad_drake.hardware; set "
                      "MAVLINK20=1 in the environment before importing pymavlink")

MAV_RESULT_NAMES = {mavlink.MAV_RESULT_ACCEPTED: "accepted",
                    mavlink.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily_rejected",
                    mavlink.MAV_RESULT_DENIED: "denied",
                    mavlink.MAV_RESULT_UNSUPPORTED: "unsupported",
                    mavlink.MAV_RESULT_FAILED: "failed",
                    mavlink.MAV_RESULT_IN_PROGRESS: "in_progress"}
TYPE_MASK_BODY_RATES = 128        # ATTITUDE_IGNORE: body rates + thrust only
STREAM_GAP_S = 0.5                # PX4 wants >= 2 Hz: a longer gap starts a new stream
# The project peer's lockstep protocol (tools/fake_px4.py --lockstep) announces itself with
# this NAMED_VALUE_INT; PX4 never offers lockstep to an offboard client, so nothing else does.
LOCKSTEP_ANNOUNCE = "VQLOCKSTEP"


def open_connection(url: str, source_system: int, source_component: int):
    """pymavlink connection from a URL: `udpin:host:port`, `udpout:host:port`, `/dev/tty,baud`."""
    kwargs = dict(source_system=source_system, source_component=source_component,
                  autoreconnect=False)
    if "," in url and not url.startswith(("udp", "tcp")):
        device, baud = url.rsplit(",", 1)
        try:
            import serial  # noqa: F401
        except ImportError:
            from vioquad_drake.core.errors import MissingDependencyError
            raise MissingDependencyError(f"key 'vehicle.mavlink.url': the serial link {url} "
                                         "needs pyserial (pip install -e '.[hardware]')") from None
        conn = mavutil.mavlink_connection(device, baud=int(baud), **kwargs)
    else:
        conn = mavutil.mavlink_connection(url, **kwargs)
    conn.mav.robust_parsing = True     # garbage becomes BAD_DATA, never an exception
    return conn


def local_port(conn) -> int | None:
    sock = getattr(conn, "port", None)
    try:
        return int(sock.getsockname()[1])
    except (AttributeError, OSError, TypeError):
        return None


@dataclasses.dataclass
class CommandHandle:
    """One COMMAND_LONG and its fate: pending -> accepted | rejected | no_ack."""
    command: int
    params: tuple
    name: str
    state: str = "pending"
    result: int | None = None
    sends: int = 0
    t_first: float = float("nan")
    t_done: float = float("nan")
    deadline: float = 0.0

    @property
    def done(self) -> bool:
        return self.state in ("accepted", "rejected", "no_ack")


@dataclasses.dataclass
class Telemetry:
    """The newest autopilot data, MAVLink frames (NED/FRD), times on our flight clock."""
    heartbeat_time: float = -np.inf
    armed: bool = False
    custom_mode: int = 0
    mode: str = "unknown"
    landed_state: int = 0
    battery_v: float = float("nan")
    # Short histories, so that lockstep can take the newest sample not after the diagram's time.
    attitude: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=16))   # (t, q_NF, rates_FRD)
    local_position: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=16))   # (t, p_N, v_N)
    odometry: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=16))   # (t, p_N, v_N, q_NF, rates)
    actuators: tuple | None = None         # (t, normalised outputs)
    imu: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=64))   # (t, accel_FRD, gyro_FRD)
    truth: collections.deque = dataclasses.field(
        default_factory=lambda: collections.deque(maxlen=64))   # (t, 13-state ENU/FLU)


def receive_wait(now: float, next_heartbeat: float, next_timesync: float, link_deadline: float,
                 timesync_on: bool) -> float:
    """How long the receive thread may sleep in select(), s: until the next thing it must do,
    at most 20 ms. TIMESYNC counts only when it is sent (not in lockstep): a deadline left in
    the past would spin the loop, which then holds the GIL against the simulator's callbacks."""
    due = min(next_heartbeat, next_timesync if timesync_on else next_heartbeat, link_deadline)
    return float(np.clip(due - now, 0.0, 0.02))
