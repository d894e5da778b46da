"""Wind: the gust model's statistics and its force on the body."""

import numpy as np

from vioquad_drake.vehicle.wind_force import GustModel, WindForce


def test_gust_rms_and_mean():
    model = GustModel([1.0, -0.5, 0.0], gust_std=0.8, bandwidth_hz=0.5, seed=7)
    t = np.arange(0.0, 2000.0, 0.05)
    f = np.array([model.force(ti) for ti in t])
    np.testing.assert_allclose(f.mean(axis=0), [1.0, -0.5, 0.0], atol=0.08)
    np.testing.assert_allclose(f[:, :2].std(axis=0), 0.8, rtol=0.1)
    assert np.all(f[:, 2] == 0.0)


def test_gusts_are_seeded():
    a = GustModel([0, 0, 0], 1.0, 0.5, seed=1).force(12.3)
    b = GustModel([0, 0, 0], 1.0, 0.5, seed=1).force(12.3)
    c = GustModel([0, 0, 0], 1.0, 0.5, seed=2).force(12.3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_gusts_have_the_bandwidth_they_claim():
    """Most of the gust power sits below a few times the corner frequency."""
    model = GustModel([0, 0, 0], 1.0, bandwidth_hz=0.2, seed=3)
    dt = 0.05
    t = np.arange(0.0, 4000.0, dt)
    x = np.array([model.force(ti)[0] for ti in t])
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(len(x), dt)
    assert spectrum[freqs < 1.0].sum() / spectrum.sum() > 0.85


def test_wind_force_system_output():
    model = GustModel([2.0, 0.0, 0.0], 0.0, 0.5, seed=0)
    from pydrake.multibody.tree import BodyIndex
    system = WindForce(BodyIndex(1), model)
    context = system.CreateDefaultContext()
    (force,) = system.get_output_port().Eval(context)
    assert int(force.body_index) == 1
    np.testing.assert_allclose(force.F_Bq_W.translational(), [2.0, 0.0, 0.0])
    np.testing.assert_allclose(force.F_Bq_W.rotational(), 0.0)
