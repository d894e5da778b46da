"""Figures a run writes: position and reference against time, and the control inputs."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vioquad_drake.core.port_types import MODES  # noqa: E402


def _shade_modes(ax, t_mode, modes, t_end):
    if not len(t_mode):
        return
    idx = modes[:, 0].astype(int)
    change = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate([[0], change])
    cmap = plt.get_cmap("tab20")
    for k, s in enumerate(starts):
        t0 = t_mode[s]
        t1 = t_mode[starts[k + 1]] if k + 1 < len(starts) else t_end
        ax.axvspan(t0, t1, color=cmap(idx[s] % 20), alpha=0.12, lw=0)


JUMP_M = 0.05     # a reference sample this far from the previous one starts a new piece


def reference_pieces(t_ref, ref, t_mode, modes) -> list:
    """Index arrays of the logged reference, one per reference flown: a new piece where the
    kind changes or the reference jumps (a plan replaced by one that starts elsewhere); nothing
    after the mission ended (landed or aborted), when no reference is flown."""
    if not len(t_ref):
        return []
    end = np.inf
    if len(t_mode):
        ended = np.flatnonzero(np.isin(modes[:, 0].astype(int),
                                       [MODES.index("landed"), MODES.index("aborted")]))
        if len(ended):
            end = t_mode[ended[0]]
    keep = np.flatnonzero(t_ref <= end)
    if not len(keep):
        return []
    kind, p = ref[keep, 0], ref[keep, 1:4]
    new = (np.diff(kind) != 0) | (np.linalg.norm(np.diff(p, axis=0), axis=1) > JUMP_M)
    return np.split(keep, np.flatnonzero(new) + 1)


def plot_flight(arrays: dict, path, title: str = ""):
    t, X = arrays["true_state"]
    t_ref, ref = arrays["reference"]
    t_mode, modes = arrays["mode"]
    t_u, U = arrays["control"]
    estimate = arrays.get("state_estimate")
    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True)
    pieces = reference_pieces(t_ref, ref, t_mode, modes)
    for i, name in enumerate("xyz"):
        ax = axes[i]
        _shade_modes(ax, t_mode, modes, t[-1] if len(t) else 0.0)
        for k, piece in enumerate(pieces):
            ax.plot(t_ref[piece], ref[piece, 1 + i], "k--", lw=1,
                    label="reference" if k == 0 else None)
        ax.plot(t, X[:, i], "r", lw=1.2, label="true")
        if estimate is not None and not np.shares_memory(estimate[1], X):
            t_e, E = estimate
            if not np.allclose(E[:, i], np.interp(t_e, t, X[:, i]), atol=1e-9):
                ax.plot(t_e, E[:, i], "b", lw=0.8, alpha=0.7, label="estimate")
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[3].plot(t_u, U[:, 0], "g", lw=1)
    axes[3].set_ylabel("tau (m/s^2)")
    axes[3].grid(alpha=0.3)
    for i, name in enumerate(("wx", "wy", "wz")):
        axes[4].plot(t_u, U[:, 1 + i], lw=1, label=name)
    axes[4].set_ylabel("rates (rad/s)")
    axes[4].legend(loc="upper right", fontsize=8)
    axes[4].grid(alpha=0.3)
    axes[4].set_xlabel("t (s)")
    if len(t_mode):
        names = [MODES[m] for m in dict.fromkeys(modes[:, 0].astype(int))]
        title = f"{title}   modes: {' > '.join(names)}"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
