"""The types that components exchange over ports (docs/DESIGN.md, "Vectors").

State layouts, the `Reference` interface every planner output implements, and the abstract
values `PadEstimate`, `PadRelative` and `VehicleStatus`. Nothing here depends on a Context.
"""

from __future__ import annotations

import abc
import dataclasses
import itertools
from typing import Tuple

import numpy as np
from pydrake.math import RigidTransform

from vioquad_drake.core.rotations import quat_to_rotation

GRAVITY = 9.81
GRAVITY_W = np.array([0.0, 0.0, -GRAVITY])

STATE_SIZE = 13          # [r_W, v_W, q_WB (w, x, y, z), omega_B]
MODEL_STATE_SIZE = 10    # [r_W, v_W, q_WB], the rate model (2.1)
CONTROL_SIZE = 4         # [tau (m/s^2), omega_B (rad/s)]
IMU_SIZE = 6             # [specific force a_B, omega_B]
IMU_SAMPLING = ("mean", "point")   # what an IMU sample is (sensors.imu.sampling)
VEHICLE_COMMAND_SIZE = 3  # [arm, offboard, land]
# vehicle_command's land: nothing, the autopilot's own landing (PX4: LAND, or its precision
# landing with vehicle.mavlink.land_mode precland), or its precision landing whatever land_mode.
LAND_NONE, LAND_AUTOPILOT, LAND_PRECISION = 0.0, 1.0, 2.0

# Slices into the 13-state.
POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
RATE = slice(10, 13)

# Reference kinds. Pampc applies its perception term only on `landing`.
KIND_TAKEOFF = "takeoff"
KIND_SEARCH = "search"
KIND_LANDING = "landing"
KIND_HOLD = "hold"
REFERENCE_KINDS = (KIND_TAKEOFF, KIND_SEARCH, KIND_LANDING, KIND_HOLD)
GOTO = "goto"   # a plan request (not a reference kind): fly to a point and hold there


def hover_control() -> np.ndarray:
    return np.array([GRAVITY, 0.0, 0.0, 0.0])


def identity_model_state(position=(0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.zeros(MODEL_STATE_SIZE)
    x[0:3] = position
    x[6] = 1.0
    return x


_REFERENCE_UIDS = itertools.count(1)


class Reference(abc.ABC):
    """A desired trajectory in absolute time.

    `sample(t)` gives the model state x_d = [r, v, q_WB] (10) and the feedforward input
    u_d = [tau, omega_B] (4). Past `t0 + duration` a landing reference keeps descending at
    v_land plus the pad's velocity; any other kind holds its final state.
    """

    t0: float
    duration: float
    kind: str

    def __init__(self, t0: float, duration: float, kind: str):
        if kind not in REFERENCE_KINDS:
            raise ValueError(f"reference kind {kind!r} is not one of {REFERENCE_KINDS}")
        if not duration >= 0:
            raise ValueError(f"reference duration must be >= 0, got {duration}")
        self.t0 = float(t0)
        self.duration = float(duration)
        self.kind = kind
        # Ports deep-copy abstract values: `uid` tells copies of one plan from a new plan.
        self.uid = next(_REFERENCE_UIDS)

    def __deepcopy__(self, memo):
        # Immutable once published (a planner attaches its certificate before): Drake's
        # abstract-state copies, one per update of every system holding it, share it.
        return self

    @property
    def t_end(self) -> float:
        return self.t0 + self.duration

    @abc.abstractmethod
    def sample_many(self, times) -> Tuple[np.ndarray, np.ndarray]:
        """Vectorised `sample`: (n,) times -> x_d (n, 10), u_d (n, 4)."""

    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray]:
        x, u = self.sample_many(np.array([float(t)]))
        return x[0], u[0]

    def acceleration_many(self, times) -> np.ndarray:
        """Desired acceleration (n, 3), from the thrust direction of the sample."""
        x, u = self.sample_many(times)
        return GRAVITY_W + quat_to_rotation(x[:, 6:10])[:, :, 2] * u[:, :1]


@dataclasses.dataclass
class PadEstimate:
    """The landing pad A in W, from the pad estimator."""
    X_WA: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    v_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    covariance: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(6))
    t_last: float = -np.inf       # capture time of the newest detection used
    visible: bool = False         # a detection in the newest processed frame
    valid: bool = False           # at least one detection ever: X_WA means something

    def position_at(self, t: float) -> np.ndarray:
        """The pad centre predicted to time t with the constant-velocity model."""
        dt = 0.0 if not np.isfinite(self.t_last) else t - self.t_last
        return self.X_WA.translation() + self.v_W * dt

    def yaw(self) -> float:
        R = self.X_WA.rotation().matrix()
        return float(np.arctan2(R[1, 0], R[0, 0]))


@dataclasses.dataclass
class PadRelative:
    """The pad in the down camera's frame, independent of any state estimate."""
    X_CA: RigidTransform = dataclasses.field(default_factory=RigidTransform)
    capture_time: float = -np.inf
    visible: bool = False


@dataclasses.dataclass
class VehicleStatus:
    armed: bool = False
    mode: str = "manual"
    landed: bool = True
    link_ok: bool = True
    battery_v: float = float("nan")
    # The autopilot's own estimate is good enough for it to land on (PX4: ESTIMATOR_STATUS,
    # hardware/mavlink_link.py estimate_healthy); always False without an autopilot.
    estimate_ok: bool = False


@dataclasses.dataclass
class VioStatus:
    """`vio_status` of GtsamVio. Fly on the VIO only while `initialised and healthy`."""
    initialised: bool = False
    healthy: bool = False
    tracked_features: int = 0
    keyframes: int = 0
    last_update_ms: float = 0.0       # wall time of the newest stereo frame (front + back end)
    resets: int = 0                   # smoother resets after a degenerate system
    landmarks: int = 0                # smart factors (>= 2 views) in the window
    t_initialised: float | None = None
    # vision-IMU consistency (estimation/vio/consistency.py): the newest window's chi-square,
    # bias jumps detected, whether the bias walk is loosened now, and why it is unhealthy
    consistency_chi2: float = 0.0
    bias_jumps: int = 0
    bias_adapting: bool = False
    health_reason: str = ""
    # The smoother's marginals at the newest keyframe, of the body B of `state_estimate`
    # (None: unknown): pose 6x6 in B's tangent space [rotation, translation] (GTSAM's Pose3
    # order, right perturbation), velocity 3x3 in W.
    pose_covariance: object = None
    velocity_covariance: object = None

    def __deepcopy__(self, memo):      # copied at every update: the arrays only, no recursion
        return dataclasses.replace(self, **{
            k: None if getattr(self, k) is None else np.array(getattr(self, k))
            for k in ("pose_covariance", "velocity_covariance")})


# GtsamVio's `vio_health` vector (VioStatus's numbers, for log.npz)
VIO_HEALTH_COLUMNS = ["initialised", "healthy", "consistency_chi2", "bias_jumps",
                      "bias_adapting", "landmarks", "tracked_features"]


@dataclasses.dataclass
class PlanRequest:
    """`request` into FovMinSnapPlanner: it plans once each time `seq` changes."""
    seq: int = 0                      # 0: nothing requested yet
    kind: str = KIND_HOLD             # "search", "landing", "hold", "takeoff" or "goto"
    time: float = 0.0                 # when the request was made
    duration: float | None = None     # landing: overrides the time allocation
    reverse: bool = False             # search: fly the lawnmower backwards (repeat passes)
    # "takeoff" / "goto": fly to target (x, y, z, yaw) and stop there, at about `speed`.
    # "landing" with a target lands there instead of on the pad estimate, without FOV rows
    # (landing in place when the mission aborts).
    target: tuple | None = None
    speed: float = 0.5


@dataclasses.dataclass
class PlanStatus:
    """`plan_status` of FovMinSnapPlanner: the outcome of the newest request."""
    seq: int = 0
    success: bool = False
    feasible: bool = False
    message: str = "no request yet"
    solve_ms: float = 0.0             # build + solve of the plan
    max_fov_violation_px: float = 0.0  # pad centre outside the image along the plan
    t: float = 0.0                    # when it was planned
    kind: str = KIND_HOLD
    duration: float = 0.0
    t_dur: float = 0.0                # landing: the thesis's unfloored time allocation
    refused_family: str = ""          # a refused landing plan: the constraint family that failed
    current_plan_valid: bool = False  # a refused regeneration: the plan being flown still keeps
                                      # the pad in view with the newest pad estimate


# Mission modes, logged as their index. Both the scripted mission and LandingSupervisor use
# these names; a new mode is appended, never inserted, so that old logs keep their meaning.
MODES = ("idle", "takeoff", "hover", "waypoints", "search", "plan_landing", "landing",
         "regain_view", "recenter", "abort_land", "fallback_pad_relative", "fallback_descend",
         "landed", "aborted", "slow_down", "autopilot_land", "px4_precland")


def mode_code(name: str) -> int:
    return MODES.index(name)


def kind_code(kind: str) -> int:
    return REFERENCE_KINDS.index(kind)
