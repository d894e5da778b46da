"""Drake's floating-body state <-> the project's 13-state, in one place.

Drake: [q_WB (w, x, y, z), p_W, omega_W (in W), v_W].  Ours: [r_W, v_W, q_WB, omega_B].
"""

import numpy as np

from vioquad_drake.core.rotations import quat_to_rotation


def drake_to_state(x_drake) -> np.ndarray:
    x_drake = np.asarray(x_drake, dtype=float)
    q = x_drake[0:4] / np.linalg.norm(x_drake[0:4])   # the plant does not renormalise
    R_WB = quat_to_rotation(q)
    out = np.empty(13)
    out[0:3] = x_drake[4:7]
    out[3:6] = x_drake[10:13]
    out[6:10] = q
    out[10:13] = R_WB.T @ x_drake[7:10]
    return out


def state_to_drake(state) -> np.ndarray:
    state = np.asarray(state, dtype=float)
    q = state[6:10] / np.linalg.norm(state[6:10])
    out = np.empty(13)
    out[0:4] = q
    out[4:7] = state[0:3]
    out[7:10] = quat_to_rotation(q) @ state[10:13]
    out[10:13] = state[3:6]
    return out
