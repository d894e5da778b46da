"""The sampled FOV method of the landing QP (for comparison with the certified default): cones
at sample times with budgets calibrated by the exact projection, constraint generation, and
the exact check along the plan deciding. Nothing holds between the samples by construction:
the exact check at CHECK_RATE_HZ is what a plan is accepted on.

Each round: camera offsets R_WB p_BC from the previous iterate's attitude, the 1-norm tilt and
position rows of `fov_constraints` at `fov_samples` times in the level camera's axes at the
planned yaw, the split of each sample's budget between tilt and position in proportion to what
the previous iterate used, and a thrust range; OSQP gets only the rows that can bind; then the
exact projection along the whole plan. Where the pad leaves the alpha box a sample is added
there and the round repeats (at most MAX_RESOLVES more). The per-sample budget is min(alpha)
(`fov_calibrate: false`) or the previous iterate's cone usage minus its exact excess.
"""

from __future__ import annotations

import numpy as np

from vioquad_drake.planning import fov_constraints as fov

MAX_RESOLVES = 4           # tightening re-solves
MAX_GENERATION_ROUNDS = 6  # constraint-generation re-solves per QP
INITIAL_SLACK = 0.02       # tangent units: rows the guide meets by less than this start active
GENERATION_TOL = 2e-3      # tangent units: a violation that adds its row
BUDGET_FLOOR = 0.03        # rad: smallest tilt or position budget of a sample
BUDGET_MARGIN = 0.005      # rad: held back from alpha for the solver's tolerance
TIGHTEN_MARGIN = 0.01      # rad: extra tightening beyond the measured excess
IMPROVE_ROUNDS = 1


def level_offset(camera, yaw) -> np.ndarray:
    """R_WB p_BC for a level body at `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ camera.p_BC


def terminal_zone(prob, yaw_end, depth) -> np.ndarray:
    """True where the body-over-pad end (a camera offset from the body) forces the pad out of
    the alpha cone at that camera depth: no position cone can hold there."""
    e1, e2 = fov.level_camera_axes([yaw_end], prob.camera.R_BC)
    off = level_offset(prob.camera, yaw_end)
    offset_1 = abs(e1[0] @ off) + abs(e2[0] @ off)
    alpha = min(prob.config.alpha_x, prob.config.alpha_y)
    with np.errstate(divide="ignore"):
        return np.arctan(offset_1 / np.maximum(depth, 1e-9)) > alpha - 2 * BUDGET_FLOOR


def excess(prob, C, check_times, yaw_end, check=None):
    """Largest-excursion data of the exact check outside the terminal zone (`check`: the
    result of prob.check(C, check_times) when the caller already has it)."""
    checked, pos, R = check if check is not None else prob.check(C, check_times)
    cam_depth = pos[:, 2] + (R @ prob.camera.p_BC)[:, 2] - prob.pads(check_times)[:, 2]
    return np.where(~terminal_zone(prob, yaw_end, cam_depth), checked.box_excess, -np.inf)


def sampled_plan(prob, C, check_times, solve, alpha_min, yaw_end, thrust):
    """The sampled method's loop; returns (C or None, message).

    Each round: camera offsets, split and per-sample budget alpha_s from the previous iterate,
    the QP by constraint generation, the exact check along the plan. The budget is alpha_min
    (strict: the rigorous inner approximation) less what earlier failures cut, or, calibrated,
    what the exact projection of the previous iterate allows: the 1-norm cone's usage there
    minus the exact excess (more than alpha_min where the cone is conservative, less where the
    plan failed). Either way, only a plan whose exact check passes is reported as in view."""
    cfg, L, g = prob.config, prob.layout, prob.gravity
    calibrate = bool(cfg.fov_calibrate)
    exc = excess(prob, C, check_times, yaw_end)
    if np.max(exc) <= 0:
        return C, "FOV constraints inactive: the unconstrained plan keeps the pad in the alpha box"
    times = prob.t0 + prob.T * np.arange(1, cfg.fov_samples + 1) / cfg.fov_samples
    cut = np.zeros(len(times))                 # strict mode: tightening where it failed
    alpha_cap = max(cfg.alpha_x, cfg.alpha_y) - BUDGET_MARGIN
    best, message = None, ""
    for it in range(MAX_RESOLVES + 1):
        pos, acc, yaw = prob.pos_acc_yaw(C, times)
        R = prob.attitude(acc, yaw)
        offsets = R @ prob.camera.p_BC
        pads = prob.pads(times)
        e1, e2 = fov.level_camera_axes(yaw, prob.camera.R_BC)
        theta, phi = fov.demands(e1, e2, acc, pos + offsets, pads, g)
        if calibrate:
            exact = fov.check_plan(prob.camera, times, pads, pos, R, cfg.alpha_x,
                                   cfg.alpha_y).box_excess
            used = np.minimum(theta + phi, np.pi / 2)
            alpha = np.clip(used - np.minimum(exact, np.pi / 2) - BUDGET_MARGIN,
                            2 * BUDGET_FLOOR, alpha_cap)
        else:
            alpha = np.maximum(alpha_min - BUDGET_MARGIN - cut, 2 * BUDGET_FLOOR)
        beta, gamma = fov.split_budget(theta, phi, alpha, BUDGET_FLOOR)
        keep = ~terminal_zone(prob, yaw_end, pos[:, 2] + offsets[:, 2] - pads[:, 2])
        cand = fov.GuaranteedRows(L, times, e1, e2, offsets, pads, np.tan(beta), np.tan(gamma),
                                  thrust, g, keep)
        C_new, status = generate(cand, C, solve)
        if C_new is None:
            if best is None:
                return None, f"sampled FOV QP infeasible ({status})"
            message += f"; round {it + 1} infeasible ({status}), kept the previous iterate"
            break
        C = best = C_new
        exc = excess(prob, C, check_times, yaw_end)
        worst = float(np.max(exc))
        if worst <= 0:
            if it + 1 >= IMPROVE_ROUNDS:
                return C, f"sampled: pad in the alpha box after {it + 1} constrained round(s)"
            continue
        message = f"sampled: pad leaves the alpha box by {worst:.4f} rad after {it + 1} round(s)"
        # Where it fails: a sample at each local worst time (and, strict, smaller budgets nearby).
        bad = np.flatnonzero(exc > 0)
        new_t, new_cut = [], []
        for run in np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1):
            k = run[np.argmax(exc[run])]
            t_bad, amount = check_times[k], exc[k] + TIGHTEN_MARGIN
            near = np.abs(times - t_bad) <= prob.T / cfg.fov_samples
            cut[near] += amount
            if np.min(np.abs(times - t_bad)) > 1e-6:
                new_t.append(t_bad)
                new_cut.append(amount)
        times = np.concatenate([times, new_t])
        cut = np.concatenate([cut, new_cut])
    return best, message


def generate(cand, C_guide, solve):
    """Solve over all candidate rows by constraint generation: start from the rows the guide
    violates or nearly meets, add every row a solution violates, re-solve. When no candidate
    is violated the solution is the optimum of the full dense QP. (C or None, status)."""
    mask = cand.residuals(C_guide) > -INITIAL_SLACK
    status = ""
    for _ in range(MAX_GENERATION_ROUNDS):
        C, status = solve(cand.rows(mask))
        if C is None:
            return None, status
        violated = (cand.residuals(C) > GENERATION_TOL) & ~mask
        if not np.any(violated):
            return C, status
        mask |= violated
    return C, status + " (rows still being added at the round limit)"
