"""groundtruth.tum beside vio_frames.tum (what evo reads), and the summary's aligned ATEs
recomputed here from the two files with alignments written out independently."""

import numpy as np
from scipy.optimize import minimize_scalar

from vioquad_drake.estimation.vio.trajectory_metrics import read_tum


def rms(e):
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


def kabsch(src, dst):
    """Least-squares rotation and translation of src onto dst (Kabsch, via the SVD)."""
    a, b = src - src.mean(0), dst - dst.mean(0)
    U, _, Vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T
    return R, dst.mean(0) - R @ src.mean(0)


def test_groundtruth_has_the_estimates_stamps_and_the_logged_truth(landing_start):
    run = landing_start
    t_est, p_est, _ = read_tum(run.out / "vio_frames.tum")
    t_gt, p_gt, q_gt = read_tum(run.out / "groundtruth.tum")
    assert len(t_est) > 30
    np.testing.assert_array_equal(t_gt, t_est)
    # the 100 Hz true state (another log sink): equal where a sample falls on a frame (every
    # 0.1 s); elsewhere its interpolation at the plant's step the frame saw (the plant is
    # discrete: between its steps it holds the state the last step made)
    t_log, X = run.log["true_state_t"], run.log["true_state"]
    on_sample = np.isin(np.round(t_gt * 1e6), np.round(t_log * 1e6))
    assert on_sample.sum() >= len(t_gt) // 4
    j = np.searchsorted(np.round(t_log * 1e6), np.round(t_gt[on_sample] * 1e6))
    np.testing.assert_allclose(p_gt[on_sample], X[j, 0:3], atol=1e-8)
    q_ref = X[j, 6:10]
    np.testing.assert_allclose(np.abs(np.sum(q_gt[on_sample] * q_ref, axis=1)), 1, atol=1e-8)
    h = run.scenario.vehicle.time_step
    t_step = np.ceil(t_gt / h - 1e-6) * h
    interp = np.column_stack([np.interp(t_step, t_log, X[:, i]) for i in range(3)])
    assert np.max(np.linalg.norm(p_gt - interp, axis=1)) < 1e-4


def test_aligned_ates_are_the_files_errors_after_alignment(landing_start):
    run = landing_start
    _, p_est, _ = read_tum(run.out / "vio_frames.tum")
    _, p_gt, _ = read_tum(run.out / "groundtruth.tum")
    R, t = kabsch(p_est, p_gt)
    se3 = rms(p_est @ R.T + t - p_gt)

    def posyaw_error(yaw):
        c, s = np.cos(yaw), np.sin(yaw)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        moved = p_est @ Rz.T
        return rms(moved + (p_gt - moved).mean(0) - p_gt)
    # over every heading (on a short, nearly vertical climb the best yaw can be far from 0):
    # a grid, then Brent's method around its best point
    grid = np.linspace(-np.pi, np.pi, 721)
    best = grid[np.argmin([posyaw_error(y) for y in grid])]
    posyaw = minimize_scalar(posyaw_error, bounds=(best - 0.01, best + 0.01), method="bounded",
                             options={"xatol": 1e-10}).fun
    s = run.summary
    assert abs(s["vio_ate_se3_rmse_m"] - se3) < 1e-7      # the files keep 9 decimals
    assert abs(s["vio_ate_posyaw_rmse_m"] - posyaw) < 1e-7
    assert se3 <= posyaw <= rms(p_est - p_gt) + 1e-12
