"""The PAMPC nonlinear program (4.20)-(4.21) as pure, vectorised functions.

Multiple shooting over N RK4 steps of the rate model (2.1): nodes x_0..x_N (10 each) and inputs
u_0..u_{N-1} (4 each). The cost is a weighted least-squares sum (weights: controller.pampc):

  sum_{i=0}^{N} e^{-i/N} [ 500 |r - r_d|^2 + 5 |v - v_d|^2 + 100 |q - s_i q_d|^2 + w_s |s(x)|^2 ]
  + sum_{i=0}^{N-1} e^{-i/N} (u - u_d)^T diag(1, 15, 15, 1) (u - u_d)

with s_i = +-1 aligning the reference quaternion's sign with the node's, and s(x) the pad centre
in normalised image coordinates of the down camera (4.19), measured from the principal point.
Its depth is guarded smoothly (the role of rpg_mpc's z + 0.1): a soft max of z and 0.1 m, so a
pad beside or behind the camera gives a bounded residual. The Jacobians (RK4 by the chain rule
through its four stages, the projection analytically) serve the Gauss-Newton RTI in `pampc_qp`
and the reference NLP in `pampc_reference_nlp`.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from vioquad_drake.core.port_types import CONTROL_SIZE, GRAVITY, MODEL_STATE_SIZE
from vioquad_drake.core.rate_model import rate_model_dynamics, rate_model_jacobians, rk4_step
from vioquad_drake.core.rotations import (aligned_reference_quaternions, continuous_quaternions,
                                          quat_to_rotation)

NX = MODEL_STATE_SIZE
NU = CONTROL_SIZE
# State indices that the perception residual depends on: position and quaternion.
PERCEPTION_STATE_INDICES = np.array([0, 1, 2, 6, 7, 8, 9])
DEPTH_FLOOR = 0.1      # m, the smallest depth the projection divides by (rpg_mpc's epsilon)
DEPTH_SOFTNESS = 0.05  # m, width of the smooth transition to the floor


@dataclasses.dataclass(frozen=True)
class PampcProblem:
    """Dimensions, weights, bounds and camera mount of (4.20)-(4.21)."""
    horizon: int
    dt: float
    state_weights: np.ndarray      # (10,) position x3, velocity x3, quaternion x4
    input_weights: np.ndarray      # (4,) tau, omega_x, omega_y, omega_z
    w_perception: float
    u_min: np.ndarray              # (4,)
    u_max: np.ndarray              # (4,)
    R_BC: np.ndarray               # (3, 3) down camera in the body
    p_BC: np.ndarray               # (3,)
    gravity: float = GRAVITY

    @classmethod
    def from_config(cls, config, tau_max: float, camera, perception: bool = True):
        """From scenario.PampcConfig, the vehicle's tau_max and the down CameraModel."""
        if not config.tau_min < tau_max:
            raise ValueError(f"controller.pampc.tau_min ({config.tau_min}) must be below the "
                             f"vehicle's tau_max ({tau_max})")
        w_q, w_v = config.w_quaternion, config.w_velocity
        return cls(
            horizon=int(config.horizon), dt=float(config.dt),
            state_weights=np.array([config.w_position] * 3 + [w_v] * 3 + [w_q] * 4),
            input_weights=np.array([config.w_tau, config.w_omega_xy, config.w_omega_xy,
                                    config.w_omega_z]),
            w_perception=float(config.w_perception) if perception else 0.0,
            u_min=np.array([config.tau_min, -config.omega_xy_max, -config.omega_xy_max,
                            -config.omega_z_max]),
            u_max=np.array([tau_max, config.omega_xy_max, config.omega_xy_max,
                            config.omega_z_max]),
            R_BC=np.array(camera.R_BC, dtype=float), p_BC=np.array(camera.p_BC, dtype=float))

    @property
    def stage_scale(self) -> np.ndarray:
        """exp(-i/N) for the nodes i = 0..N."""
        return np.exp(-np.arange(self.horizon + 1) / self.horizon)

    def clip_input(self, u) -> np.ndarray:
        return np.clip(u, self.u_min, self.u_max)


@dataclasses.dataclass
class HorizonData:
    """What the cost tracks over one horizon: x_d (N+1, 10), u_d (N, 4), the pad centre
    at each node (N+1, 3), the perception weight of each node (N+1,), before exp(-i/N)
    (zero where the term is off), an estimated disturbance acceleration in W held over
    the horizon (zero: the plain model (2.1)), and the image point the perception residual
    is measured from at each node (N+1, 2) (zero: the image centre; `perception_target`)."""
    x_ref: np.ndarray
    u_ref: np.ndarray
    pad_W: np.ndarray
    w_perception: np.ndarray
    accel_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    s_target: np.ndarray = None

    def __post_init__(self):
        self.w_perception = np.broadcast_to(
            np.asarray(self.w_perception, dtype=float), (len(self.x_ref),)).copy()
        self.s_target = (np.zeros((len(self.x_ref), 2)) if self.s_target is None
                         else np.asarray(self.s_target, dtype=float).reshape(-1, 2))


def horizon_data(problem: PampcProblem, reference, t: float, pad=None,
                 perception_on: bool = False, accel_W=None) -> HorizonData:
    """Samples the reference at t + i dt and predicts the pad with its estimated velocity.

    The perception weight fades out (linearly over the last DEPTH_FLOOR of depth) at nodes
    where the reference itself would put the camera at or below the pad: past the plan's end
    a landing reference keeps descending into the pad, and there the projection means nothing.
    """
    times = t + problem.dt * np.arange(problem.horizon + 1)
    x_ref, u_ref = reference.sample_many(times)
    x_ref = np.asarray(x_ref, dtype=float)
    if pad is not None and perception_on and problem.w_perception > 0.0:
        t_pad = pad.t_last if np.isfinite(pad.t_last) else t
        pad_W = pad.X_WA.translation()[None, :] + np.outer(times - t_pad, pad.v_W)
        depth = pad_in_camera(x_ref, pad_W, problem.R_BC, problem.p_BC)[:, 2]
        w = problem.w_perception * np.clip(depth / DEPTH_FLOOR, 0.0, 1.0)
        target = perception_target(x_ref[:, 2] - pad_W[:, 2], problem.R_BC, problem.p_BC)
    else:
        pad_W, w, target = np.zeros((problem.horizon + 1, 3)), 0.0, None
    return HorizonData(x_ref=x_ref, u_ref=np.asarray(u_ref[:-1], float), pad_W=pad_W,
                       w_perception=w, accel_W=np.zeros(3) if accel_W is None
                       else np.asarray(accel_W, dtype=float), s_target=target)


# ---- discretised dynamics ------------------------------------------------------------------

# (2.1) and its Jacobian [A | B] are polynomials in x and u whose terms are these features:
# one matrix product per RK4 stage then gives f and [A | B] at every node at once (a few
# numpy calls per stage instead of dozens: at N = 20 their overhead, not arithmetic, is the
# cost).
_QUAD_I = np.array([1, 0, 2, 0, 1, 2])      # q_x q_z, q_w q_y, q_y q_z, q_w q_x, q_x^2, q_y^2
_QUAD_J = np.array([3, 2, 3, 1, 1, 2])


def _model_features(x, u) -> np.ndarray:
    """[1, v, tau, q, tau q, omega, q_i q_j, tau q_i q_j, q omega^T] (M, 40) for x (M, 10)."""
    q = x[:, 6:10]
    tau = u[:, 0:1]
    quad = q[:, _QUAD_I] * q[:, _QUAD_J]
    return np.concatenate([np.ones_like(tau), x[:, 3:6], tau, q, tau * q, u[:, 1:4], quad,
                           tau * quad, (q[:, :, None] * u[:, None, 1:4]).reshape(-1, 12)],
                          axis=1)


@functools.cache
def _model_basis() -> np.ndarray:
    """The coefficients (40, 10 + 10 x 14) with features @ basis = [f(x, u) (gravity 0),
    [A | B] flattened], read off the analytic rate_model_dynamics and rate_model_jacobians at
    generic points (the coefficients are multiples of 1/4) and checked to reproduce them."""
    rng = np.random.default_rng(5)
    x, u = rng.normal(size=(120, NX)), rng.normal(size=(120, NU))
    A, B = rate_model_jacobians(x, u)
    target = np.concatenate([rate_model_dynamics(x, u, 0.0),
                             np.concatenate([A, B], axis=2).reshape(len(x), -1)], axis=1)
    features = _model_features(x, u)
    basis = np.round(4.0 * np.linalg.lstsq(features, target, rcond=None)[0]) / 4.0
    if not np.allclose(features @ basis, target, rtol=0.0, atol=1e-12):
        raise AssertionError("the rate model is not spanned by _model_features")
    return basis


def rk4_jacobians(x, u, dt: float, gravity: float = GRAVITY):
    """x+ = RK4(x, u) and its Jacobians Ad (..., 10, 10), Bd (..., 10, 4), by the chain rule
    through the four stages (exact for the discretisation, vectorised over leading axes):
    with D_j = dk_j/d[x, u] and J_j = [A | B] at stage j's point, D_1 = J_1 and
    D_j = J_j + c_j A_j D_{j-1} (c = dt/2, dt/2, dt)."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    x0 = np.broadcast_to(x, lead + (NX,)).reshape(-1, NX)
    u0 = np.broadcast_to(u, lead + (NU,)).reshape(-1, NU)
    basis = _model_basis()
    h2 = 0.5 * dt
    k_sum = np.zeros_like(x0)
    D_sum = np.zeros((len(x0), NX, NX + NU))
    point, D = x0, None
    for c, weight, c_next in ((0.0, 1.0, h2), (h2, 2.0, h2), (h2, 2.0, dt), (dt, 1.0, None)):
        values = _model_features(point, u0) @ basis
        k = values[:, :NX]
        k[:, 5] -= gravity
        J = values[:, NX:].reshape(-1, NX, NX + NU)
        D = J if D is None else J + c * (J[:, :, :NX] @ D)
        k_sum += weight * k
        D_sum += weight * D
        if c_next is not None:
            point = x0 + c_next * k
    x_next = x0 + dt / 6.0 * k_sum
    D_sum *= dt / 6.0
    D_sum[:, :, :NX] += np.eye(NX)
    return (x_next.reshape(lead + (NX,)), D_sum[:, :, :NX].reshape(lead + (NX, NX)),
            D_sum[:, :, NX:].reshape(lead + (NX, NU)))


def discrete_jacobian_masks():
    """The structural non-zeros of Ad and Bd: the union over random generic points."""
    rng = np.random.default_rng(7)
    x = rng.normal(size=(8, NX))
    x[:, 6:10] /= np.linalg.norm(x[:, 6:10], axis=1, keepdims=True)
    u = rng.normal(size=(8, NU)) + [GRAVITY, 0, 0, 0]
    _, Ad, Bd = rk4_jacobians(x, u, 0.1)
    return np.any(Ad != 0, axis=0), np.any(Bd != 0, axis=0)


def disturbance_increment(accel_W, dt: float) -> np.ndarray:
    """What a constant acceleration a adds to one RK4 step of (2.1): [dt^2/2 a, dt a, 0].
    Exact: a reaches only r and v, which feed nothing nonlinear, so RK4 integrates it exactly
    and the Jacobians do not change."""
    inc = np.zeros(NX)
    inc[0:3] = 0.5 * dt * dt * np.asarray(accel_W, dtype=float)
    inc[3:6] = dt * np.asarray(accel_W, dtype=float)
    return inc


def model_step(x, u, dt: float, gravity: float = GRAVITY, accel_W=None) -> np.ndarray:
    """One RK4 step of (2.1), plus a constant disturbance acceleration when given."""
    x_next = rk4_step(x, u, dt, gravity)
    return x_next if accel_W is None else x_next + disturbance_increment(accel_W, dt)


def update_disturbance(accel_W, x_before, u_applied, x_now, elapsed: float,
                       time_constant: float, max_accel: float) -> np.ndarray:
    """One step of a first-order disturbance observer (offset-free MPC): the velocity the
    model (with the current estimate a) predicts from the last estimate and the command sent
    since, against the new estimate; a moves towards the disturbance with `time_constant`."""
    predicted = model_step(x_before, u_applied, elapsed, accel_W=accel_W)
    innovation = (x_now[3:6] - predicted[3:6]) / elapsed       # (a_true - a), m/s^2
    a = accel_W + min(elapsed / time_constant, 1.0) * innovation
    norm = float(np.linalg.norm(a))
    return a if norm <= max_accel else a * (max_accel / norm)


def rollout(x0, u, dt: float, gravity: float = GRAVITY, accel_W=None) -> np.ndarray:
    """The single-shooting trajectory (N+1, 10) of inputs u (N, 4) from x0."""
    x = np.empty((len(u) + 1, NX))
    x[0] = x0
    for i, ui in enumerate(u):
        x[i + 1] = model_step(x[i], ui, dt, gravity, accel_W)
    return x


# ---- perception (4.19) ---------------------------------------------------------------------

def _rotate_transpose_jacobian(q, w):
    """d(R(q)^T w)/dq (..., 3, 4) for R of `quat_to_rotation`, columns w, x, y, z."""
    qw, qx, qy, qz = (q[..., k] for k in range(4))
    a, b, c = (w[..., k] for k in range(3))
    J = np.empty(q.shape[:-1] + (3, 4))
    J[..., 0, :] = np.stack([2 * qz * b - 2 * qy * c, 2 * qy * b + 2 * qz * c,
                             -4 * qy * a + 2 * qx * b - 2 * qw * c,
                             -4 * qz * a + 2 * qw * b + 2 * qx * c], axis=-1)
    J[..., 1, :] = np.stack([-2 * qz * a + 2 * qx * c, 2 * qy * a - 4 * qx * b + 2 * qw * c,
                             2 * qx * a + 2 * qz * c, -2 * qw * a - 4 * qz * b + 2 * qy * c],
                            axis=-1)
    J[..., 2, :] = np.stack([2 * qy * a - 2 * qx * b, 2 * qz * a - 2 * qw * b - 4 * qx * c,
                             2 * qw * a + 2 * qz * b - 4 * qy * c, 2 * qx * a + 2 * qy * b],
                            axis=-1)
    return J


def guarded_depth(z):
    """Smooth max(z, DEPTH_FLOOR): about z above ~0.2 m, DEPTH_FLOOR far behind the camera."""
    d = z - DEPTH_FLOOR
    root = np.sqrt(d * d + DEPTH_SOFTNESS ** 2)
    return DEPTH_FLOOR + 0.5 * (d + root), 0.5 * (1.0 + d / root)


def pad_in_camera(x, pad_W, R_BC, p_BC, R_WB=None):
    """p_C of the pad centre (..., 3) for states x (..., 10), (4.19)."""
    R = quat_to_rotation(x[..., 6:10]) if R_WB is None else R_WB
    p_B = np.einsum("...ji,...j->...i", R, pad_W - x[..., 0:3])
    return (p_B - p_BC) @ R_BC


def perception_target(height, R_BC, p_BC) -> np.ndarray:
    """(..., 2): s of the pad seen from the landing pose, level and right above the pad at
    `height` (..., the body's): the image point the perception residual is measured from.
    For a mount on the body's z axis it is the image centre, (4.19) as the thesis has it; for
    an offset one (the thesis's 0.108 m forward) the centre cannot be reached where the
    landing ends, and a cost toward it pulls the body off the pad by about the offset."""
    h = np.asarray(height, dtype=float)
    p_B = np.zeros(h.shape + (3,))
    p_B[..., 2] = -h
    p_C = (p_B - np.asarray(p_BC, dtype=float)) @ np.asarray(R_BC, dtype=float)
    return p_C[..., 0:2] / guarded_depth(p_C[..., 2])[0][..., None]


def perception_residual(x, pad_W, R_BC, p_BC, jacobian: bool = True, target=None):
    """s = [x_c, y_c] / d(z_c) (..., 2), less `target` (..., 2) if given, and ds/dx
    (..., 2, 10) (zero on the velocity)."""
    x = np.asarray(x, dtype=float)
    pad_W = np.asarray(pad_W, dtype=float)
    R = quat_to_rotation(x[..., 6:10])
    p_C = pad_in_camera(x, pad_W, R_BC, p_BC, R)
    d, dd = guarded_depth(p_C[..., 2])
    s = p_C[..., 0:2] / d[..., None]
    out = s if target is None else s - target
    if not jacobian:
        return out, None
    RT_BC = R_BC.T
    dpC_dr = -np.einsum("ij,...kj->...ik", RT_BC, R)               # -R_BC^T R^T
    dpC_dq = np.einsum("ij,...jk->...ik", RT_BC,
                       _rotate_transpose_jacobian(x[..., 6:10], pad_W - x[..., 0:3]))
    ds_dpC = np.zeros(x.shape[:-1] + (2, 3))
    ds_dpC[..., 0, 0] = ds_dpC[..., 1, 1] = 1.0 / d
    ds_dpC[..., :, 2] = -s * (dd / d)[..., None]
    J = np.zeros(x.shape[:-1] + (2, NX))
    J[..., 0:3] = ds_dpC @ dpC_dr
    J[..., 6:10] = ds_dpC @ dpC_dq
    return out, J


# ---- cost ----------------------------------------------------------------------------------

def stage_costs(problem: PampcProblem, x, u, data: HorizonData) -> np.ndarray:
    """Cost of each node i = 0..N (N+1,), inputs included for i < N."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    x_ref = data.x_ref.copy()
    x_ref[:, 6:10] = aligned_reference_quaternions(x[:, 6:10], x_ref[:, 6:10])
    e = x - x_ref
    c = np.sum(problem.state_weights * e * e, axis=1)
    if np.any(data.w_perception > 0.0):
        s, _ = perception_residual(x, data.pad_W, problem.R_BC, problem.p_BC, jacobian=False,
                                   target=data.s_target)
        c = c + data.w_perception * np.sum(s * s, axis=1)
    eu = u - data.u_ref
    c[:-1] += np.sum(problem.input_weights * eu * eu, axis=1)
    return problem.stage_scale * c


def total_cost(problem: PampcProblem, x, u, data: HorizonData) -> float:
    return float(np.sum(stage_costs(problem, x, u, data)))


def trajectory_cost(problem: PampcProblem, x0, u, data: HorizonData) -> float:
    """The cost of an input sequence on its own rollout from x0 (dynamically exact)."""
    return total_cost(problem, rollout(x0, u, problem.dt, problem.gravity, data.accel_W), u,
                      data)


# ---- warm start ----------------------------------------------------------------------------

def normalise_quaternions(x) -> np.ndarray:
    x = np.array(x, dtype=float)
    x[..., 6:10] /= np.linalg.norm(x[..., 6:10], axis=-1, keepdims=True)
    return x


def shift_solution(problem: PampcProblem, x, u, elapsed: float, accel_W=None):
    """The previous solution moved `elapsed` seconds on: nodes interpolated at the new times,
    the tail extended with the last input through the model."""
    N, dt = problem.horizon, problem.dt
    s = elapsed / dt + np.arange(N + 1)
    j = np.floor(s).astype(int)
    a = (s - j)[:, None]
    x_new = np.empty_like(x)
    inside = j < N
    ji = j[inside]
    x_new[inside] = (1 - a[inside]) * x[ji] + a[inside] * x[ji + 1]
    if np.any(~inside):
        tail = (s[~inside] - N) * dt
        x_new[~inside] = [model_step(x[N], u[N - 1], h, problem.gravity, accel_W)
                          for h in tail]
    su = s[:N]
    ju = np.minimum(np.floor(su).astype(int), N - 1)
    au = np.clip(su - ju, 0.0, 1.0)[:, None]
    u_new = (1 - au) * u[ju] + au * u[np.minimum(ju + 1, N - 1)]
    return normalise_quaternions(x_new), problem.clip_input(u_new)


def initial_guess(problem: PampcProblem, x0, data: HorizonData):
    """A cold start: the reference itself, from the measured state at node 0."""
    x = data.x_ref.copy()
    q = continuous_quaternions(x[:, 6:10])
    x[:, 6:10] = q if np.dot(q[0], x0[6:10]) >= 0.0 else -q
    x[0] = x0
    return normalise_quaternions(x), problem.clip_input(data.u_ref)
