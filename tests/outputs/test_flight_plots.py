"""flight.png's references: one line per reference flown, none after the mission ended."""

import numpy as np

from vioquad_drake.core.port_types import MODES, kind_code
from vioquad_drake.outputs.flight_plots import plot_flight, reference_pieces


def descent_log():
    """Take-off to 1.5 m (0-2 s), a landing plan (2-5 s), a replan that starts 10 cm aside
    (5-8 s), touchdown and `landed` at 8 s; the last plan's reference, sampled on past its
    end, keeps descending through the ground (to -0.6 m at 10 s)."""
    t = np.round(np.arange(0, 10.0, 0.01), 6)
    kind = np.where(t < 2, kind_code("takeoff"), kind_code("landing")).astype(float)
    x = np.where(t < 5, 0.0, 0.1)
    z = np.where(t < 2, 0.75 * t, 1.5 - 0.21 * (t - 2))
    ref = np.zeros((len(t), 15))
    ref[:, 0], ref[:, 1], ref[:, 3] = kind, x, z
    t_mode = np.array([0.0, 0.5, 2.0, 8.0])
    modes = np.array([[MODES.index(m)] for m in ("idle", "takeoff", "landing", "landed")], float)
    return t, ref, t_mode, modes


def test_a_piece_per_reference_up_to_the_end_of_the_mission():
    t, ref, t_mode, modes = descent_log()
    pieces = reference_pieces(t, ref, t_mode, modes)
    assert [(t[p[0]], t[p[-1]]) for p in pieces] == [(0.0, 1.99), (2.0, 4.99), (5.0, 8.0)]
    assert ref[pieces[-1], 3].min() > 0.2                   # nothing below the ground
    # without an end of the mission the reference is drawn to the end of the log
    assert reference_pieces(t, ref, t_mode[:3], modes[:3])[-1][-1] == len(t) - 1


def test_flight_png_is_written(tmp_path):
    t, ref, t_mode, modes = descent_log()
    state = np.zeros((len(t), 13))
    state[:, 2], state[:, 6] = ref[:, 3], 1.0
    arrays = {"true_state": (t, state), "reference": (t, ref), "mode": (t_mode, modes),
              "control": (t, np.zeros((len(t), 4)))}
    plot_flight(arrays, tmp_path / "flight.png", title="descent")
    assert (tmp_path / "flight.png").stat().st_size > 10_000
